"""The recipe of a ``warehouse-marl train-marl`` run (IPPO or MAPPO): :class:`MarlConfig`, read from a JSON file.

A recipe file is one JSON object whose keys are :class:`MarlConfig`'s fields; a key left out takes the
default. The shipped recipes are ``baselines/ippo/recipe.json`` and ``baselines/mappo/recipe.json``. The
training seed is not part of the recipe: ``--seed`` picks it, so one recipe gives the runs of every seed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from warehouse_marl.envs.multiagent import REWARD_TYPES
from warehouse_marl.rl.marl_policy import CRITICS


@dataclass(frozen=True)
class MarlConfig:
    """One IPPO or MAPPO recipe.

    Attributes:
        algo: ``"ippo"`` (each AMR's critic sees its own observation) or ``"mappo"`` (a centralised critic sees
            the global state); :mod:`~warehouse_marl.rl.marl_policy`.
        scenarios: Scenario ids trained on together (one network for all; every env of the vector runs one of
            them in turn). All batch (the paper track) or all lifelong.
        reward: The AEC env's reward: ``"makespan"`` (every AMR pays the time that passes until the last
            delivery) or ``"flow_time"`` (the tasks' waiting; the only one for lifelong scenarios).
        decisions: Decisions to train on (every AMR's, all envs together).
        num_envs: AEC envs stepped together in the process (a multiple of the scenarios' count).
        n_steps: Decisions per PPO rollout (the rollout buffer's size).
        batch_size: PPO minibatch size.
        n_epochs: PPO epochs per rollout.
        learning_rate: Adam's step size.
        gamma: Discount per decision (1: the undiscounted team cost).
        gae_lambda: GAE's lambda.
        clip_range: PPO's clipping of the probability ratio.
        ent_coef: Entropy bonus.
        vf_coef: Weight of the value loss.
        max_grad_norm: Gradient clipping.
        hidden: Width of the actor's and the critic's layers.
        eval_every: Decisions between dev-seed evaluations (each one a point of the learning curve and a
            checkpoint).
        eval_seeds: Dev seeds per scenario in each evaluation (the first ones of the dev set; the shipped model
            is the evaluation with the least mean ratio to STD).
        stats_decisions: Decisions of uniformly random dispatching (on training seeds of their own) whose
            candidate rows and states set the network's input standardisation.
        torch_threads: Torch CPU threads.
        shards: 0: one vector of ``num_envs`` envs in the training process samples every rollout (the shipped
            runs). ``K >= 1``: every rollout is ``K`` independent shards of ``num_envs / K`` envs, each seeded
            from the run's seed and the rollout's index alone, so that the same run gives the same samples in
            this process, over ``--workers`` processes or as Ray tasks (``--backend ray``).
    """

    algo: str = "ippo"
    scenarios: tuple[str, ...] = ("S1A2-v0", "S2A3-v0", "S2A4-v0")
    reward: str = "makespan"
    decisions: int = 300_000
    num_envs: int = 12
    n_steps: int = 2048
    batch_size: int = 256
    n_epochs: int = 4
    learning_rate: float = 3e-4
    gamma: float = 1.0
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    hidden: int = 64
    eval_every: int = 20_480
    eval_seeds: int = 30
    stats_decisions: int = 2000
    torch_threads: int = 1
    shards: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        if self.algo not in CRITICS:
            raise ValueError(f"algo must be one of {sorted(CRITICS)}, got {self.algo!r}")
        if not self.scenarios or not all(isinstance(s, str) for s in self.scenarios):
            raise ValueError(f"scenarios must be a non-empty list of scenario ids, got {list(self.scenarios)!r}")
        if self.reward not in REWARD_TYPES:
            raise ValueError(f"reward must be one of {list(REWARD_TYPES)}, got {self.reward!r}")
        for name in ("decisions", "num_envs", "n_steps", "batch_size", "n_epochs", "hidden", "eval_every",
                     "eval_seeds", "stats_decisions", "torch_threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if isinstance(self.shards, bool) or not isinstance(self.shards, int) or self.shards < 0:
            raise ValueError(f"shards must be an integer >= 0, got {self.shards!r}")
        if self.shards and self.num_envs % self.shards:
            raise ValueError(f"num_envs ({self.num_envs}) must be a multiple of shards ({self.shards})")
        if self.num_envs % len(self.scenarios):
            raise ValueError(f"num_envs ({self.num_envs}) must be a multiple of the {len(self.scenarios)} scenarios")
        for name, low, high in (("learning_rate", 0, math.inf), ("gamma", 0, 1), ("gae_lambda", 0, 1),
                                ("clip_range", 0, math.inf), ("max_grad_norm", 0, math.inf)):
            value = getattr(self, name)
            if not _is_real(value) or not (low < value <= high):
                raise ValueError(f"{name} must be a number in ({low}, {high}], got {value!r}")
        for name in ("ent_coef", "vf_coef"):
            value = getattr(self, name)
            if not _is_real(value) or not 0 <= value < math.inf:
                raise ValueError(f"{name} must be a number >= 0, got {value!r}")

    def to_dict(self) -> dict:
        """The recipe as JSON-ready values."""
        return {**dataclasses.asdict(self), "scenarios": list(self.scenarios)}

    @classmethod
    def from_dict(cls, data: dict, source: str = "the recipe") -> MarlConfig:
        """The recipe of ``data``; ``source`` names it in errors.

        Raises:
            ValueError: Not an object, an unknown key, a value of the wrong type or out of range (one line
                naming ``source`` and the key).
        """
        if not isinstance(data, dict):
            raise ValueError(f"{source}: a recipe is a JSON object, got {type(data).__name__}")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise ValueError(f"{source}: unknown key {unknown[0]!r} (known: {', '.join(fields)})")
        for key, value in data.items():
            default = fields[key].default
            if isinstance(default, tuple):
                ok = isinstance(value, list)
            elif isinstance(default, float):
                ok = _is_real(value)
            else:
                ok = isinstance(value, type(default)) and not isinstance(value, bool)
            if not ok:
                raise ValueError(f"{source}: {key} must be {_kind(default)}, got {json.dumps(value)}")
        try:
            return cls(**data)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None

    @classmethod
    def load(cls, path: str | os.PathLike) -> MarlConfig:
        """The recipe in the JSON file ``path``.

        Raises:
            FileNotFoundError: No such file.
            ValueError: Not JSON, or a recipe :meth:`from_dict` refuses (the message names the file).
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such recipe file")
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: not a JSON recipe ({exc})") from None
        return cls.from_dict(data, str(path))


def _is_real(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _kind(default) -> str:
    if isinstance(default, tuple):
        return "a list"
    if isinstance(default, float):
        return "a number"
    return {int: "an integer", str: "a string"}[type(default)]


__all__ = ["MarlConfig"]
