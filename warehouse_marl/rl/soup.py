"""Averaging the weights of fine-tuned runs into one model (a "model soup"; ours): ``warehouse-marl soup``.

Runs fine-tuned from the same starting weights tend to stay in one basin of
the loss, where the uniform mean of their weights is often a better model
than any one of them (Wortsman et al. 2022, "Model soups"). The soup is an
ordinary model folder (``model.pt`` + ``config.json``): it needs no other code
to load and costs one network per decision, where an ensemble of the same
runs would cost one per run.

An ingredient is a run folder (its ``model.pt``) or a weights file in one
(``best.pt``, ``checkpoint.pt``: the last weights of the run). Every
ingredient must have the architecture and the observation of the first; their
records (file, sha256, the steps its weights had trained, the run's commands
and warm starts) go into the soup's ``config.json`` as ``soup``. Averaging
weights that did not start from the same ones is allowed but rarely useful.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Sequence

from warehouse_marl._version import __version__
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.rl.greedy import GreedyDQN
from warehouse_marl.rl.held_out import evaluate_on_requests, rounded_rates
from warehouse_marl.rl.weights import read_weights, save_weights

# Everything a model folder's config.json must share with the others' for their weights to be averaged.
SHARED_FIELDS = ("map", "map_sha256", "view", "route_horizon", "distance_channel", "num_frames", "frame_shape",
                 "max_steps")
SHARED_DQN_FIELDS = ("arch", "net_arch", "n_quantiles", "dueling")
# The soup's config.json keeps these of the first ingredient's (what loading and describing the model need).
KEPT_FIELDS = ("dqn", "scenario", *SHARED_FIELDS, "aids")


def ingredient_record(source: str | Path) -> dict:
    """What a soup records of one ingredient: its weights file, their sha256 and steps, and its run's history.

    Args:
        source: A run folder (its ``model.pt``) or a weights file inside one.

    Returns:
        ``{"weights", "sha256", "timesteps", "scenario", "commands", "run_wall_s", "init_from"}``:
        ``timesteps`` is the number of env steps the run had taken when these weights were saved (``None`` if
        unknown), ``run_wall_s`` the run's wall time (up to its last checkpoint if it was stopped).

    Raises:
        ValueError: No weights file there, or no readable ``config.json`` beside it.
    """
    source = Path(source)
    weights = source / "model.pt" if source.is_dir() else source
    if not weights.is_file():
        raise ValueError(f"{source}: no weights file (give a run folder with a model.pt, or a .pt file in one)")
    try:
        config = json.loads((weights.parent / "config.json").read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{weights.parent / 'config.json'}: cannot read the run's config ({exc})") from None
    try:  # a run stopped before its end has no final fields in config.json, but its state.json is current
        state = json.loads((weights.parent / "state.json").read_text())
    except (OSError, ValueError):
        state = {}
    if weights.name == "model.pt":
        steps = (config.get("model_eval") or {}).get("timesteps")
    elif weights.name == "best.pt":
        steps = (config.get("best_eval") or state.get("best") or {}).get("timesteps")
    else:
        steps = state.get("timesteps") if weights.name == "checkpoint.pt" else None
    wall = config.get("wall_s", state.get("wall_s"))
    return {"weights": str(weights), "sha256": hashlib.sha256(weights.read_bytes()).hexdigest(), "timesteps": steps,
            "scenario": config.get("scenario"), "commands": config.get("commands"),
            "run_wall_s": None if wall is None else round(wall, 1), "init_from": config.get("init_from"),
            "config": config}


def average_weights(paths: Sequence[str | Path]) -> dict:
    """The element-wise mean of weights files (``torch.load(weights_only=True)``), in the first file's dtypes.

    Raises:
        ValueError: Fewer than two files, one that is not a weights file (a text file, a truncated one), or
            one whose tensor names or shapes differ from the first's.
    """
    if len(paths) < 2:
        raise ValueError(f"a soup needs at least two weights files, got {len(paths)}")
    states = [read_weights(p) for p in paths]
    first = states[0]
    for path, state in zip(paths[1:], states[1:]):
        if state.keys() != first.keys():
            raise ValueError(f"{path}: its tensors {sorted(set(state) ^ set(first))} are not in both it and {paths[0]}")
        for name, tensor in state.items():
            if tensor.shape != first[name].shape:
                raise ValueError(f"{path}: {name} has shape {tuple(tensor.shape)}, {paths[0]} has "
                                 f"{tuple(first[name].shape)}")
    return {name: (sum(s[name].double() for s in states) / len(states)).to(first[name].dtype) for name in first}


def make_soup(sources: Sequence[str | Path], out: str | Path, *, eval_seeds: int = 10,
              command: str | None = None) -> dict:
    """Average the ingredients' weights into a model folder ``out`` and evaluate it like ``train`` does.

    Args:
        sources: Run folders or weights files in them (module docstring); at least two, no file twice.
        out: The soup's folder; it must not hold a ``model.pt`` yet. ``model.pt`` and ``config.json`` are
            written there only once every check has passed.
        eval_seeds: The soup is scored on the live requests of the first ``eval_seeds`` dev seeds of the first
            ingredient's scenario (the seeds ``train`` evaluates on), recorded as ``model_eval``.
        command: The command line to record in ``config.json``.

    Returns:
        The evaluation (``requests``, ``success``, ``conflict``, ``timeout``, ``mean_steps``, ``passes``).

    Raises:
        ValueError: Fewer than two ingredients, one given twice, a missing or unloadable one, one whose
            architecture or observation differs from the first's, or ``out`` already holding a model.
    """

    out = Path(out)
    if len(sources) < 2:
        raise ValueError(f"a soup needs at least two ingredients, got {len(sources)}")
    if (out / "model.pt").exists():
        raise ValueError(f"{out} already holds a model.pt; give a new --out")
    records = [ingredient_record(s) for s in sources]
    seen = {}
    for record in records:
        if record["sha256"] in seen:
            raise ValueError(f"{record['weights']} has the same weights as {seen[record['sha256']]}")
        seen[record["sha256"]] = record["weights"]
    first = records[0]
    for record in records[1:]:
        for name in SHARED_FIELDS:
            if record["config"].get(name) != first["config"].get(name):
                raise ValueError(f"{record['weights']}: {name} is {record['config'].get(name)!r} where "
                                 f"{first['weights']} has {first['config'].get(name)!r}")
        for name in SHARED_DQN_FIELDS:
            mine, theirs = record["config"]["dqn"].get(name), first["config"]["dqn"].get(name)
            if mine != theirs:
                raise ValueError(f"{record['weights']}: dqn.{name} is {mine!r} where {first['weights']} has {theirs!r}")
    state = average_weights([r["weights"] for r in records])

    model = GreedyDQN.load(Path(first["weights"]).parent, first["weights"])  # its architecture and env settings
    model.policy.quantile_net.load_state_dict(state)
    scenario = first["config"]["scenario"]
    result = rounded_rates(evaluate_on_requests(model, scenario, seeds_for(scenario, "dev", eval_seeds)))
    meta = {name: first["config"][name] for name in KEPT_FIELDS if name in first["config"]}
    soup_aid = f"uniform weight average of {len(records)} weights files of fine-tuned runs (a model soup)"
    meta["aids"] = [*meta.get("aids", []), soup_aid]
    meta.update(package_version=__version__, commands=[command or ""],
                soup=[{k: v for k, v in r.items() if k != "config"} for r in records],
                eval_seeds=eval_seeds, model_eval=result)
    out.mkdir(parents=True, exist_ok=True)
    save_weights(model.policy, out / "model.pt")
    (out / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    return result
