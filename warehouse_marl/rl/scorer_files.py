"""A trained scorer's folder, ``model.pt`` and ``config.json``, loaded with numpy alone: :func:`load_scorer`.

``model.pt`` is a ``torch.save`` file of the scorer's tensors (a ``state_dict``; an ensemble's stacked on a
leading member axis); :func:`~warehouse_marl.rl.pt_reader.read_pt_arrays` reads it without torch, refusing
anything but named tensors. ``config.json`` names the architecture and the features the scorer was trained on.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from warehouse_marl.envs.candidates import CONTEXT_FEATURES, CandidateEncoder
from warehouse_marl.rl.pt_reader import read_pt_arrays
from warehouse_marl.rl.scorer import ARCH, SCORER_TENSORS, NumpyScorer


def load_scorer(folder: str | os.PathLike) -> tuple[NumpyScorer, dict]:
    """A shipped scorer: ``model.pt`` (read without torch) and ``config.json`` in ``folder``.

    Returns:
        The forward pass and the config's contents.

    Raises:
        FileNotFoundError: ``model.pt`` or ``config.json`` is missing (the message names the file).
        ValueError: A corrupt file, a config of another architecture or feature set, or tensors that do
            not fit (one line naming the file).
    """
    folder = Path(folder)
    config_path, weights_path = folder / "config.json", folder / "model.pt"
    for path in (config_path, weights_path):
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such file (a distilled model is a folder with model.pt and "
                                    "config.json; train one with 'warehouse-marl train-dispatcher')")
    try:
        config = json.loads(config_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{config_path}: not a JSON config ({exc})") from None
    if not isinstance(config, dict) or config.get("arch") != ARCH:
        found = config.get("arch") if isinstance(config, dict) else type(config).__name__
        raise ValueError(f"{config_path}: arch is {found!r}, this package reads {ARCH!r}")
    if tuple(config.get("context_features", ())) != CONTEXT_FEATURES:
        raise ValueError(f"{config_path}: context_features differ from this package's encoder (warehouse_marl.envs."
                         "candidates); the model was trained on other features")
    try:
        encoder = CandidateEncoder(config.get("candidate_features", ()))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{config_path}: candidate_features: {exc}") from None
    state = read_pt_arrays(weights_path)
    extra = sorted(set(state) - set(SCORER_TENSORS))
    if extra:
        raise ValueError(f"{weights_path}: unexpected tensors {extra}")
    try:
        scorer = NumpyScorer(state, num_inputs=encoder.num_features + encoder.num_context)
    except ValueError as exc:
        raise ValueError(f"{weights_path}: {exc}") from None
    return scorer, config


__all__ = ["load_scorer"]
