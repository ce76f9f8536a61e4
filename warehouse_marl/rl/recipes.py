"""The training runs' configuration, :class:`TrainConfig`, and its two recipes.

- ``paper``: the paper's setup as far as it is stated: the Table 1 network, the
  global 110 x 110 view, paper-mode episodes, epsilon linear from 1 to 0 over
  1,000,000 steps (or the whole run if shorter), no aids. Out of reach on 2
  CPU cores (``benchmarks/train_speed.py``: about 16 env steps per second on one core).
- ``cpu`` (ours, the shipped models): the compact network, the egocentric view
  (the same 110 x 110 input re-centred on the dispatching AMR), ``des``
  episodes (real dispatch requests of the simulator under STD), demonstrations
  of the space-time planner (the best conflict-free path, which knows the
  active AMRs' routes) kept in the replay buffer, the planner's action as a
  label on every agent transition too (DAgger-style), a DQfD large-margin loss
  on the labels, a traffic penalty of 0.15 per step within 4 ft of an active
  AMR (which the planner optimises too), 3-step returns, and epsilon from 1 to
  0 over the first 20% of training.

Every aid is a field of the config, saved in the run's ``config.json``;
:meth:`TrainConfig.aids` names the departures from the paper.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from warehouse_marl.core.config import TRAINING_NEAR_PENALTY
from warehouse_marl.rl.qrdqn import DQNConfig


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        scenario: Scenario whose map and fleet the episodes come from.
        recipe: ``"cpu"`` or ``"paper"`` (module docstring); sets the defaults below.
        timesteps: Environment steps to train.
        view: ``"global"`` or ``"egocentric"``.
        mode: Episode generator, ``"paper"`` or ``"des"``.
        demo_transitions: Expert transitions stored as demonstrations before training (0: none).
        expert: The demonstrator: ``"planner"`` (the best conflict-free path
            in space-time, :meth:`DispatchEnv.planner_action`), ``"safe"``
            (shortest path that never steps into a conflict) or ``"shortest"``.
        label_transitions: Label every agent transition with the expert's
            action in its state (``info["expert_action"]``, DAgger-style;
            ours), so the large-margin loss also applies to the states the
            agent itself visits, not only to the demonstrations'.
        near_penalty: Reward subtracted for each step that ends within 4 ft
            of an active AMR (ours; 0 = the paper's rewards; the env's
            ``near_penalty``). The planner expert optimises the same return.
        route_horizon: Steps of the active AMRs' routes shown in an extra
            observation channel (ours; 0 = the paper's frames only; the env's
            ``route_horizon``).
        distance_channel: Show the grid steps to the nearest candidate pickup
            in an extra observation channel (ours; the env's ``distance_channel``).
        eval_every: Env steps between held-out evaluations (0: only at the end).
        eval_seeds: Dev seeds whose live requests each evaluation answers.
        checkpoint_every: Env steps between checkpoints.
        seed: Seeds the env, the model and the demonstrations.
        threads: Torch CPU threads (1 is fastest on a shared 2-core machine).
        shaping: Potential-based reward shaping (ours; 0 = off): each step adds
            ``gamma * phi(s') - phi(s)`` with ``phi = -shaping * (grid steps to
            the nearest candidate pickup)`` and ``phi = 0`` once the episode
            ends, which leaves the optimal policy unchanged (Ng et al. 1999).
        dqn: The network and learning settings.
    """

    scenario: str = "S2A3"
    recipe: Literal["cpu", "paper"] = "cpu"
    timesteps: int = 100_000
    view: Literal["global", "egocentric"] = "egocentric"
    mode: Literal["paper", "des"] = "des"
    demo_transitions: int = 20_000
    expert: Literal["planner", "safe", "shortest"] = "safe"
    label_transitions: bool = False
    near_penalty: float = 0.0
    route_horizon: int = 0
    distance_channel: bool = False
    eval_every: int = 10_000
    eval_seeds: int = 10
    checkpoint_every: int = 10_000
    seed: int = 0
    threads: int = 1
    shaping: float = 0.0
    dqn: DQNConfig = field(default_factory=DQNConfig)

    def __post_init__(self) -> None:
        if self.recipe not in ("cpu", "paper"):
            raise ValueError(f"TrainConfig.recipe must be 'cpu' or 'paper', got {self.recipe!r}")
        if self.view not in ("global", "egocentric"):
            raise ValueError(f"TrainConfig.view must be 'global' or 'egocentric', got {self.view!r}")
        if self.mode not in ("paper", "des"):
            raise ValueError(f"TrainConfig.mode must be 'paper' or 'des', got {self.mode!r}")
        if self.expert not in ("planner", "safe", "shortest"):
            raise ValueError(f"TrainConfig.expert must be 'planner', 'safe' or 'shortest', got {self.expert!r}")
        if not isinstance(self.distance_channel, bool):
            raise ValueError(f"TrainConfig.distance_channel must be a bool, got {self.distance_channel!r}")
        if not isinstance(self.label_transitions, bool):
            raise ValueError(f"TrainConfig.label_transitions must be a bool, got {self.label_transitions!r}")
        if not 0 <= self.near_penalty <= 10:
            raise ValueError(f"TrainConfig.near_penalty must be in [0, 10], got {self.near_penalty!r}")
        for name, lo in (("timesteps", 1), ("demo_transitions", 0), ("route_horizon", 0), ("eval_every", 0),
                         ("eval_seeds", 1), ("checkpoint_every", 1), ("threads", 1)):
            value = getattr(self, name)
            if not isinstance(value, int) or value < lo:
                raise ValueError(f"TrainConfig.{name} must be an integer >= {lo}, got {value!r}")
        if self.route_horizon > 31:
            raise ValueError(f"TrainConfig.route_horizon must be at most 31, got {self.route_horizon!r}")
        if not 0 <= self.shaping <= 10:
            raise ValueError(f"TrainConfig.shaping must be in [0, 10], got {self.shaping!r}")

    @classmethod
    def for_recipe(cls, recipe: str, **changes) -> TrainConfig:
        """The recipe's defaults with ``changes`` applied (``dqn`` changes as a dict of DQNConfig fields)."""
        dqn_changes = dict(changes.pop("dqn", {}) or {})
        timesteps = changes.get("timesteps", cls.timesteps)
        if recipe == "paper":
            base = dict(view="global", mode="paper", demo_transitions=0)
            dqn = DQNConfig(arch="paper", exploration_fraction=min(1.0, 1_000_000 / timesteps))
        elif recipe == "cpu":
            base = dict(view="egocentric", mode="des", demo_transitions=20_000, expert="planner",
                        label_transitions=True, near_penalty=TRAINING_NEAR_PENALTY)
            dqn = DQNConfig(arch="compact", n_step=3, margin_loss_weight=1.0, demo_priority_bonus=1.0,
                            exploration_fraction=0.2, buffer_size=min(200_000, timesteps + 50_000))
        else:
            raise ValueError(f"recipe must be 'cpu' or 'paper', got {recipe!r}")
        base.update(changes)
        return cls(recipe=recipe, dqn=dqn.replace(**dqn_changes), **base)

    def to_dict(self) -> dict:
        """JSON-ready."""
        data = dataclasses.asdict(self)
        data["dqn"] = self.dqn.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        """The config :meth:`to_dict` wrote (a run's ``config.json`` ``train``), older runs' included."""
        data = dict(data)
        data.setdefault("route_horizon", 0)  # runs from before the route and distance channels
        data.setdefault("distance_channel", False)
        if "traffic_penalty" in data:  # its name until 0.1.0; the env's near_penalty is the same number
            data["near_penalty"] = data.pop("traffic_penalty")
        data["dqn"] = DQNConfig.from_dict(data["dqn"])
        return cls(**data)

    def aids(self) -> list[str]:
        """The departures from the paper's recipe, named."""
        aids = []
        if self.dqn.arch != "paper":
            aids.append(f"{self.dqn.arch} network instead of Table 1")
        if self.view != "global":
            aids.append(f"{self.view} view")
        if self.mode != "paper":
            aids.append(f"{self.mode} episodes")
        if self.demo_transitions:
            aids.append(f"{self.demo_transitions} {self.expert}-expert demonstrations")
        if self.label_transitions:
            aids.append(f"{self.expert}-expert labels on every agent transition (DAgger-style)")
        if self.route_horizon:
            aids.append(f"route channel: the active AMRs' next {self.route_horizon} cells as an extra input")
        if self.distance_channel:
            aids.append("distance channel: grid steps to the nearest pickup as an extra input")
        if self.near_penalty:
            aids.append(f"traffic penalty {self.near_penalty} per step within 4 ft of an active AMR")
        if self.dqn.margin_loss_weight:
            aids.append(f"DQfD margin loss (weight {self.dqn.margin_loss_weight})")
        if self.dqn.n_step > 1:
            aids.append(f"{self.dqn.n_step}-step returns")
        if self.shaping:
            aids.append(f"potential-based shaping ({self.shaping} per grid step to the nearest pickup)")
        return aids
