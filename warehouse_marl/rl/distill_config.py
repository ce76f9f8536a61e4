"""The configuration of a distillation run (``warehouse-marl train-dispatcher``): :class:`DistillConfig`.

The run itself is :func:`warehouse_marl.rl.distill.train_dispatcher`; ``config.json`` and the checkpoint record
the config as :meth:`DistillConfig.to_dict` writes it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from warehouse_marl.envs.candidates import CANDIDATE_FEATURES, CandidateEncoder

LOSSES = ("soft", "regression")
"""The fit's losses (:func:`~warehouse_marl.rl.distill_fit.fit`)."""

SEED_STRIDE = 10_000
"""Round ``r`` labels training seeds ``r * SEED_STRIDE + k`` (:func:`~warehouse_marl.core.seeds.training_seeds`):
never the same twice."""


@dataclass(frozen=True)
class DistillConfig:
    """A distillation run.

    Attributes:
        scenarios: Scenario ids trained on together (one scorer for all).
        rounds: DAgger rounds (round 0 labels the teacher's replications, later ones the learner's).
        seeds_per_round: Training seeds per scenario per round.
        beta: Probability of dispatching the teacher's choice in rounds after the first.
        epochs: Passes over all the labels so far, per round.
        batch_size: Requests per gradient step (grouped by candidate count, no padding).
        learning_rate: Adam's step size.
        weight_decay: Adam's L2 weight decay.
        hidden: Width of the scorer's layers.
        temperature: Makespan steps per unit of the soft targets' logits (smaller: closer to the teacher's argmin).
        tie_weight: Weight of the teacher's tie-breaker (flow time / num_tasks, i.e. MFT) next to the makespan.
        loss: ``"soft"``: cross-entropy to the soft targets; ``"regression"``: squared error to the
            candidates' centred values (:func:`~warehouse_marl.rl.distill_fit.fit`).
        teacher_jitter: The teacher's ``Rollout(jitter=...)``: 0, each candidate valued by its exact STD
            continuation; ``J > 0``, by its mean over ``teacher_samples`` continuations with every AMR held 0 to
            ``J`` steps at the request's time (labels that do not hinge on one exact future).
        teacher_samples: The teacher's ``Rollout(samples=...)``: continuations per candidate with jitter.
        features: The candidate features the scorer sees, by name (default: all of
            :data:`~warehouse_marl.envs.candidates.CANDIDATE_FEATURES`).
        eval_seeds: Dev seeds per scenario for the learning curve and the choice of the best round.
        refit_members: After the last round, fit this many fresh scorers to every round's labels and ship
            their ensemble (the mean of their scores) instead of the best round (0: the best round ships).
        refit_epochs: Passes over all the labels per refit member, the step size following a one-cycle
            schedule that peaks at ``learning_rate``.
        refit_clip: The refit's regression targets clip each candidate's value at the request's best plus
            this many makespan steps: how much worse than that a poor candidate is does not matter to the
            choice, and its squared error would dominate the fit.
        seed: Seed of the scorer's initialisation, the batches and DAgger's draws.
        workers: Processes labelling and evaluating (1: in this process).
        threads: Torch CPU threads for the fit.
    """

    scenarios: tuple[str, ...] = ("S1A2-v0", "S2A3-v0", "S2A4-v0")
    rounds: int = 12
    seeds_per_round: int = 300
    beta: float = 0.0
    epochs: int = 8
    batch_size: int = 64
    learning_rate: float = 1e-3
    weight_decay: float = 1e-5
    hidden: int = 128
    temperature: float = 2.0
    tie_weight: float = 0.1
    loss: str = "regression"
    teacher_jitter: int = 2
    teacher_samples: int = 8
    features: tuple[str, ...] = CANDIDATE_FEATURES
    eval_seeds: int = 30
    refit_members: int = 4
    refit_epochs: int = 12
    refit_clip: float = 30.0
    seed: int = 0
    workers: int = 2
    threads: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        object.__setattr__(self, "features", tuple(self.features))
        try:
            CandidateEncoder(self.features)
        except ValueError as exc:
            raise ValueError(f"DistillConfig.features: {exc}") from None
        if not self.scenarios:
            raise ValueError("DistillConfig.scenarios must name at least one scenario")
        for name in ("rounds", "seeds_per_round", "epochs", "batch_size", "hidden", "eval_seeds", "refit_epochs",
                     "workers", "threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"DistillConfig.{name} must be an integer >= 1, got {value!r}")
        for name, low in (("teacher_jitter", 0), ("teacher_samples", 1), ("refit_members", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"DistillConfig.{name} must be an integer >= {low}, got {value!r}")
        if self.teacher_samples > 1 and not self.teacher_jitter:
            raise ValueError("DistillConfig.teacher_samples > 1 needs teacher_jitter > 0")
        if self.seeds_per_round >= SEED_STRIDE:
            raise ValueError(f"DistillConfig.seeds_per_round must be < {SEED_STRIDE}, got {self.seeds_per_round}")
        if not 0 <= self.beta <= 1:
            raise ValueError(f"DistillConfig.beta must be in [0, 1], got {self.beta!r}")
        for name in ("learning_rate", "temperature", "refit_clip"):
            if not getattr(self, name) > 0:
                raise ValueError(f"DistillConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("weight_decay", "tie_weight"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"DistillConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"DistillConfig.loss must be one of {LOSSES}, got {self.loss!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"DistillConfig.seed must be an integer >= 0, got {self.seed!r}")

    def to_dict(self) -> dict:
        """The config as JSON-ready values."""
        out = dataclasses.asdict(self)
        out["scenarios"] = list(self.scenarios)
        out["features"] = list(self.features)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> DistillConfig:
        """The config of :meth:`to_dict`.

        Unknown keys are an error naming them, and so is a config without ``features`` (one written before
        the config recorded them): which features a run's scorer saw is not guessed. A config without
        ``refit_members`` reads back with no refit, as such a run had; other missing fields take their
        defaults.

        Raises:
            ValueError: Unknown keys, no ``features``, or a value :class:`DistillConfig` rejects.
        """
        unknown = set(data) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown DistillConfig fields {sorted(unknown)}")
        if "features" not in data:
            raise ValueError("DistillConfig.features: missing; the config does not say which candidate features "
                             "the run's scorer saw (a config from before it recorded them)")
        return cls(**{"refit_members": 0, **data})


__all__ = ["LOSSES", "SEED_STRIDE", "DistillConfig"]
