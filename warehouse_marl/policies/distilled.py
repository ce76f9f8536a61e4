"""The rollout distilled into a network: ``make_policy("distilled")`` (ours).

A learned dispatcher that decides without look-ahead: no fork, no planner, no search at decision time.
When an AMR asks, every unassigned task becomes a row of features
(:class:`~warehouse_marl.envs.candidates.CandidateEncoder`: the AEC env's information, every AMR's cell,
state, route and timers, rearranged per task, e.g. when and where each other AMR will be free, how far
that is from the task's pickup, and which traffic holds the task's plan would run into against the other AMRs'
known plans), a permutation-equivariant network scores every row (the shipped model averages the scores of an
ensemble of four such networks; :class:`~warehouse_marl.rl.scorer.NumpyScorer`, a numpy forward pass), and
the best-scored task is dispatched. The networks were trained by imitating the ``rollout`` dispatcher's
per-candidate values with DAgger, then refitted to all its labels (``warehouse-marl train-dispatcher``,
:mod:`warehouse_marl.rl.distill`); the model card is ``baselines/distilled/README.md``.

The model is a weights file (``model.pt``, a ``state_dict`` of tensors written by ``torch.save``) and a
``config.json``, in ``baselines/distilled/``, shipped inside the wheel. One model serves every map and fleet
(its features do not depend on the map's identity). Loading and deciding are numpy alone, without torch:
:func:`~warehouse_marl.rl.scorer_files.load_scorer` reads the tensors out of ``model.pt``
(:func:`~warehouse_marl.rl.pt_reader.read_pt_arrays`, which builds nothing but named tensors).
"""

from __future__ import annotations

import os
from pathlib import Path

from warehouse_marl.envs.candidates import CandidateEncoder
from warehouse_marl.policies.models import shipped_models_dir
from warehouse_marl.rl.distill_data import ScorerPolicy
from warehouse_marl.rl.scorer_files import load_scorer


def models_dir() -> Path:
    """The shipped model's folder (inside the installed package, or the checkout's ``baselines/distilled``)."""
    return shipped_models_dir("distilled")


class DistilledDispatch(ScorerPolicy):
    """The ``distilled`` dispatcher: the task the shipped scorer ranks highest.

    Args:
        model_dir: A folder with ``model.pt`` and ``config.json`` (``warehouse-marl train-dispatcher --out``);
            default: the shipped model (:func:`models_dir`).
        name: The policy's name in results.

    Attributes:
        config: The model's ``config.json``.
        decisions: Requests answered this replication.

    Raises:
        FileNotFoundError: ``model.pt`` or ``config.json`` is missing.
        ValueError: A corrupt weights file or a config of another architecture or feature set.
    """

    def __init__(self, model_dir: str | os.PathLike | None = None, name: str = "distilled"):
        scorer, self.config = load_scorer(Path(model_dir) if model_dir is not None else models_dir())
        super().__init__(scorer, CandidateEncoder(self.config["candidate_features"]), name=name)


class RewardTrainedDispatch:
    """The shipped IPPO or MAPPO networks as a dispatcher: ``make_policy("ippo")``, ``make_policy("mappo")``.

    The candidate scorer and decision rule of ``distilled``, learnt from the env's reward alone by
    ``warehouse-marl train-marl`` (no teacher, no look-ahead): one network per track,
    ``baselines/<algo>/paper/`` for batch requests and ``baselines/<algo>/lifelong/`` for lifelong ones
    (the model cards: ``baselines/ippo/README.md``, ``baselines/mappo/README.md``).

    Args:
        algo: ``"ippo"`` or ``"mappo"`` (the folder under ``baselines/``).

    Attributes:
        paper, lifelong: The two tracks' :class:`DistilledDispatch` (``lifelong`` is ``None`` where its model is
            not shipped; a lifelong request is then refused).
    """

    def __init__(self, algo: str):
        if algo not in ("ippo", "mappo"):
            raise ValueError(f"algo must be 'ippo' or 'mappo', got {algo!r}")
        self.name = algo
        folder = shipped_models_dir(algo)
        self.paper = DistilledDispatch(folder / "paper", name=algo)
        lifelong = folder / "lifelong"
        self.lifelong = DistilledDispatch(lifelong, name=algo) if (lifelong / "model.pt").is_file() else None

    @property
    def decisions(self) -> int:
        """Requests answered this replication."""
        return self.paper.decisions + (self.lifelong.decisions if self.lifelong else 0)

    def reset(self, rng) -> None:
        """Start a replication (the policy is deterministic)."""
        for policy in (self.paper, self.lifelong):
            if policy is not None:
                policy.reset(rng)

    def __call__(self, request) -> int:
        if not request.config.lifelong:
            return self.paper(request)
        if self.lifelong is None:
            raise ValueError(f"{self.name} has no lifelong model (baselines/{self.name}/lifelong/model.pt)")
        return self.lifelong(request)


__all__ = ["DistilledDispatch", "RewardTrainedDispatch", "models_dir"]
