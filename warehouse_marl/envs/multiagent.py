"""What the two multi-agent envs share: the AEC env (:mod:`.aec`) and the Parallel env (:mod:`.parallel`).

:class:`WarehouseBase` holds the scenario and the validated options, builds the observation and action spaces,
starts seeded replications, encodes observations (:mod:`.aec_obs`) in the chosen format, prices the time that
passes (the reward's cost), replaces an invalid action by STD, and keeps the flat ``infos`` conventions the
libraries rely on (numeric values only, every key present from the reset; the action mask in
``infos[agent]["action_mask"]`` only with ``obs_format="box"``, where the observation has none: a second copy
breaks wrappers that check infos against the observation's spec, TorchRL's among them). It is not an env by
itself.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from warehouse_marl.core import DispatchRequest, Replication, Simulation, open_replication, route_table
from warehouse_marl.core.config import is_integral
from warehouse_marl.core.measures import LifelongMeasures
from warehouse_marl.core.scenarios import Scenario, custom_scenario, get_scenario
from warehouse_marl.core.seeds import TRAINING_SEED_BASE
from warehouse_marl.envs.aec_obs import FeatureEncoder, ImageEncoder
from warehouse_marl.render.rgb import MapCanvas, render_simulation

OBS_TYPES = ("features", "image")
"""``"features"``: a float32 vector of named blocks; ``"image"``: (C, H, W) uint8 planes (:mod:`.aec_obs`)."""
OBS_FORMATS = ("dict", "box", "rllib")
"""How an observation is packed: ``{"observation", "action_mask"}``; the Box alone (the mask only in ``infos``,
for Box-only wrappers such as SuperSuit's); ``{"observations", "action_mask"}`` (RLlib's action-masking keys)."""
REWARD_TYPES = ("flow_time", "makespan")
RENDER_MODES = ("rgb_array", "human")

METRICS = ("makespan", "mft", "distance", "traffic", "contacts", "delivered", "truncated", "fallbacks")
"""The replication's measures in ``infos[agent]["metrics_<name>"]``: -1 until the episode ends (floats)."""

LIFELONG_METRICS = tuple(LifelongMeasures.__dataclass_fields__)
"""A lifelong scenario's measures, also in ``infos[agent]["metrics_<name>"]`` after :data:`METRICS`
(:class:`~warehouse_marl.core.measures.LifelongMeasures`; -1 until the episode ends)."""


_NO_METRICS = {f"metrics_{name}": -1.0 for name in METRICS}  # before the end (copied into each agent's infos)
_NO_LIFELONG_METRICS = {**_NO_METRICS, **{f"metrics_{name}": -1.0 for name in LIFELONG_METRICS}}


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def resolve_scenario(scenario, map_path, num_amrs) -> Scenario:
    """The scenario a multi-agent env runs: a registered id or name, a ``Scenario``, or a map file and fleet size."""
    if map_path is not None:
        if scenario is not None:
            raise ValueError("give either scenario or map_path (with num_amrs), not both")
        if not is_integral(num_amrs):
            raise ValueError(f"num_amrs must be an integer fleet size when map_path is given, got {num_amrs!r}")
        return custom_scenario(map_path, int(num_amrs))
    if num_amrs is not None:
        raise ValueError("num_amrs is only used with map_path (a registered scenario fixes its fleet)")
    if scenario is None:
        scenario = "S2A4"
    if isinstance(scenario, Scenario):
        return scenario
    if not isinstance(scenario, str):
        raise ValueError(f"scenario must be a scenario id or name, or a Scenario, got {scenario!r}")
    return get_scenario(scenario)


class WarehouseBase:
    """The shared part of the multi-agent envs (module docstring), and their one constructor; the envs'
    docstrings document the arguments.

    Attributes:
        num_actions: Actions per agent: ``max_tasks`` plus the env's ``EXTRA_ACTIONS`` (AEC: none; Parallel:
            one, the last action, "wait").
        lifelong: Whether the scenario is lifelong (tasks keep arriving until ``SimConfig.horizon``).
        num_slots: Task slots that can hold a task: the scenario's ``num_tasks`` (batch: slot ``k`` is task
            ``k``) or ``max_visible`` (lifelong: slot ``k`` is the ``k``-th oldest visible unassigned task).
        mask_in_infos: Whether ``infos[agent]`` carries ``"action_mask"`` (``obs_format="box"`` only).
    """

    EXTRA_ACTIONS = 0
    """Actions beyond the ``max_tasks`` task slots (a subclass sets it)."""

    def __init__(
        self,
        scenario: str | Scenario | None = None,
        render_mode: str | None = None,
        obs_type: str = "features",
        reward: str = "flow_time",
        *,
        map_path: str | Path | None = None,
        num_amrs: int | None = None,
        max_steps: int | None = None,
        max_tasks: int | None = None,
        reward_scale: float | None = None,
        invalid_action_penalty: float = 1.0,
        render_scale: int = 4,
        obs_format: str = "dict",
    ) -> None:
        self.scenario = resolve_scenario(scenario, map_path, num_amrs)
        if max_steps is not None:
            if not is_integral(max_steps) or max_steps < 1:
                raise ValueError(f"max_steps must be a positive integer or None, got {max_steps!r}")
            config = dataclasses.replace(self.scenario.config, max_steps=int(max_steps))
            self.scenario = dataclasses.replace(self.scenario, config=config)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
        if not is_integral(render_scale) or not 1 <= render_scale <= 32:
            raise ValueError(f"render_scale must be an integer in [1, 32], got {render_scale!r}")
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
        if obs_format not in OBS_FORMATS:
            raise ValueError(f"obs_format must be one of {OBS_FORMATS}, got {obs_format!r}")
        if reward not in REWARD_TYPES:
            raise ValueError(f"reward must be one of {REWARD_TYPES}, got {reward!r}")
        config = self.scenario.config
        self.lifelong = config.lifelong
        self.num_tasks = config.num_tasks
        if self.lifelong:
            if config.max_visible is None:
                raise ValueError(f"lifelong scenario {self.scenario.id!r} has max_visible=None: the multi-agent envs "
                                 "need a fixed number of task slots (set SimConfig.max_visible)")
            if reward == "makespan":
                raise ValueError(f"reward='makespan' does not apply to lifelong scenario {self.scenario.id!r} (it "
                                 f"ends at the horizon, {config.horizon}, whatever the dispatching); use 'flow_time'")
        self.num_slots = config.max_visible if self.lifelong else self.num_tasks
        what = "max_visible" if self.lifelong else "num_tasks"
        if max_tasks is None:
            max_tasks = self.num_slots
        if not is_integral(max_tasks) or max_tasks < self.num_slots:
            raise ValueError(
                f"max_tasks must be an integer >= the scenario's {what} ({self.num_slots}), got {max_tasks!r}"
            )
        if reward_scale is None:
            if self.lifelong:
                reward_scale = 1.0 / config.horizon
            else:
                reward_scale = 0.01 / self.num_tasks if reward == "flow_time" else 0.01
        if not _is_number(reward_scale) or not math.isfinite(reward_scale) or reward_scale <= 0:
            raise ValueError(f"reward_scale must be a positive finite number or None, got {reward_scale!r}")
        penalty = invalid_action_penalty
        if not _is_number(penalty) or not math.isfinite(penalty) or penalty < 0:
            raise ValueError(f"invalid_action_penalty must be a finite number >= 0, got {penalty!r}")

        self.render_mode = render_mode
        self.render_scale = int(render_scale)
        self.obs_type = obs_type
        self.obs_format = obs_format
        self.reward_type = reward
        self.max_tasks = int(max_tasks)
        self.num_actions = self.max_tasks + self.EXTRA_ACTIONS
        self.mask_in_infos = obs_format == "box"
        self.reward_scale = float(reward_scale)
        self.invalid_action_penalty = float(penalty)
        self.num_amrs = config.num_amrs
        self.map = self.scenario.load_map()
        self.routes = route_table(self.map)
        self.possible_agents = [f"amr_{i}" for i in range(self.num_amrs)]
        self.agents: list[str] = []  # until the first reset
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self._features = FeatureEncoder(self.map, config, self.routes, self.max_tasks)
        self._images = ImageEncoder(self.map, self.num_amrs)
        self._encoder = self._features if obs_type == "features" else self._images
        self.observation_spaces = {agent: self._observation_space() for agent in self.possible_agents}
        self.action_spaces = {agent: gymnasium.spaces.Discrete(self.num_actions) for agent in self.possible_agents}
        self._rng: np.random.Generator | None = None
        self._canvas = self._viewer = None
        self._run: Replication | None = None  # what advances the replication (see ``sim``)
        self._slot_tasks = np.zeros(0, np.int64)  # lifelong: the task in each slot at this turn or epoch
        self.replication_seed: int | None = None  # the seed of the current replication
        self._fallbacks = 0

    def _observation_space(self) -> gymnasium.spaces.Space:
        if self.obs_type == "features":
            box = gymnasium.spaces.Box(0.0, self._features.highs(), (self._features.size,), np.float32)
        else:
            box = gymnasium.spaces.Box(0, 255, self._images.shape, np.uint8)
        if self.obs_format == "box":
            return box
        mask = gymnasium.spaces.Box(0, 1, (self.num_actions,), np.int8)
        key = "observations" if self.obs_format == "rllib" else "observation"
        return gymnasium.spaces.Dict({key: box, "action_mask": mask})

    # ----------------------------------------------------------------- spaces and shared API
    def observation_space(self, agent: str) -> gymnasium.spaces.Space:
        """The observation space of ``agent`` (the same object on every call)."""
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        """The action space of ``agent`` (the same object on every call)."""
        return self.action_spaces[self._check_agent(agent)]

    @property
    def sim(self) -> Simulation | None:
        """The replication as a :class:`~warehouse_marl.core.Simulation` (``None`` before the first reset); read it,
        do not dispatch on it (act through ``step``).

        Where the compiled engine runs (:class:`~warehouse_marl.core.compiled.CompiledRun`: numba installed, not
        ``WAREHOUSE_MARL_JIT=0``, the paper's maps) the env advances the kernel's arrays, and this is a snapshot
        built when first read after a step; otherwise it is the live simulation. Both hold the same state.
        """
        return None if self._run is None else self._run.simulation()

    @property
    def request(self) -> DispatchRequest | None:
        """The pending :class:`~warehouse_marl.core.DispatchRequest` (``None`` once the replication ended).

        Lets any ``warehouse_marl`` policy drive the env (``policy(env.unwrapped.request)``).
        """
        return None if self._run is None else self._run.request

    def feature_names(self) -> list[str]:
        """Name of every entry of the ``"features"`` vector, e.g. ``"amr1_held"``, ``"task7_age"``.

        AMR blocks are named by position (``amr0`` is the observing AMR), task blocks by slot;
        :meth:`feature_slices` gives each block's slice.
        """
        return self._features.names()

    def feature_slices(self) -> dict[str, slice]:
        """Where each block of the ``"features"`` vector sits: ``"global"``, ``"amr<k>"``, ``"task<k>"``."""
        return self._features.slices()

    def state(self) -> np.ndarray:
        """The global state for centralised critics: ``amr_0``'s ``"features"`` vector (every AMR's block, in
        AMR order, and every task slot's), whatever ``obs_type``; the same for every agent."""
        if self._run is None:
            raise RuntimeError("state() needs reset() first")
        return self._features.encode(self._run, 0, self._slot_tasks if self.lifelong else None)

    def final_metrics(self) -> dict[str, Any]:
        """The replication's metrics as plain numbers (final once the episode ended)."""
        metrics = self._run.metrics()
        return {
            **metrics.summary(),
            "contacts": int(metrics.contacts),
            "delivered": int(metrics.delivered),
            "truncated": bool(metrics.truncated),
            "fallbacks": int(self._fallbacks),
        }

    def render(self) -> np.ndarray | None:
        """An ``(H, W, 3) uint8`` frame (``"rgb_array"``), a window update (``"human"``), or ``None`` with a warning."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self.sim is None:
            raise RuntimeError("render() needs reset() first")
        if self._canvas is None:
            self._canvas = MapCanvas(self.map, self.render_scale)
        frame = render_simulation(self.sim, self._canvas)
        if self.render_mode == "human":
            if self._viewer is None:
                from warehouse_marl.render.viewer import Viewer  # pygame: the render extra, only for a window

                self._viewer = Viewer(f"warehouse_marl {self.scenario.id}", self.metadata["render_fps"])
            self._viewer.show(frame)
            return None
        return frame

    def close(self) -> None:
        """Close the ``"human"`` window, if open."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # ----------------------------------------------------------------- helpers for the envs
    def _check_agent(self, agent: str) -> str:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    def _start_replication(self, seed: int | None) -> Simulation:
        """A new seeded replication (module docstring of each env: seeds and the training range)."""
        if seed is not None:
            if not is_integral(seed) or seed < 0:
                raise ValueError(f"seed must be an integer >= 0 or None, got {seed!r}")
            seed = int(seed)
            self._rng = np.random.default_rng(seed)
        else:
            if self._rng is None:
                self._rng = np.random.default_rng()
            seed = int(self._rng.integers(TRAINING_SEED_BASE, 2**63 - 1))
        self.replication_seed = seed
        sim = Simulation(self.map, self.scenario.config, seed)
        if sim.requesting_amr is None:  # cannot happen with num_tasks >= 1 and max_steps >= 1
            raise RuntimeError(f"replication {seed} ended before its first dispatch request")
        self._features.begin(sim)
        self._fallbacks = 0
        run = self._run = open_replication(sim)
        return run

    def _refresh_slots(self) -> None:
        """A new turn or epoch: a lifelong scenario's slots take the visible unassigned tasks now, oldest first
        (none once the episode ended). They stay put until the next turn or epoch (what the agents saw)."""
        if self.lifelong:
            run = self._run
            if run.done:
                self._slot_tasks = np.zeros(0, np.int64)
            else:
                self._slot_tasks = run.simulation().unassigned()[: self.num_slots].astype(np.int64)

    def _task_mask(self) -> np.ndarray:
        """``(num_actions,) int8``: 1 for each slot holding an unassigned task (all 0 once the episode ended)."""
        mask = np.zeros(self.num_actions, np.int8)
        if not self._run.done:
            if self.lifelong:
                mask[: len(self._slot_tasks)] = 1
            else:
                mask[: self.num_tasks] = self._run.assigned < 0
        return mask

    def _pack(self, i: int, mask: np.ndarray) -> Any:
        """AMR ``i``'s observation now, packed as ``obs_format`` says."""
        if self.lifelong:
            obs = self._encoder.encode(self._run, i, self._slot_tasks)
        else:
            obs = self._encoder.encode(self._run, i)
        if self.obs_format == "box":
            return obs
        return {"observations" if self.obs_format == "rllib" else "observation": obs, "action_mask": mask}

    @staticmethod
    def _slot(action) -> int | None:
        """The slot an action names (a Python or NumPy integer, or a one-element integer array), else ``None``."""
        if isinstance(action, (int, np.integer)) and not isinstance(action, (bool, np.bool_)):
            return int(action)
        if isinstance(action, np.ndarray) and action.size == 1 and action.dtype.kind in "iu":
            return int(action.reshape(()))
        return None

    def _slot_task(self, action) -> int | None:
        """The task ``action`` names (assigned or not), or ``None`` if it names no task slot holding one."""
        slot = self._slot(action)
        if slot is None or slot < 0:
            return None
        if self.lifelong:
            return int(self._slot_tasks[slot]) if slot < len(self._slot_tasks) else None
        return slot if slot < self.num_tasks else None

    def _decode(self, action) -> tuple[int, bool]:
        """``(task, invalid)``: the slot's task if ``action`` names an unassigned task, else STD's choice."""
        task = self._slot_task(action)
        if task is not None and self._run.assigned[task] < 0:
            return task, False
        return self._run.std_choice(), True

    def _cost_now(self) -> int:
        """The cost accrued from t = 0 to now: flow time so far, or elapsed time.

        Lifelong: the flow time so far of every task revealed, ``sum(min(delivery, now) - arrival)``.
        """
        sim = self._run
        t = sim.time
        if self.reward_type == "makespan":
            return t
        if self.lifelong:
            sim = sim.simulation()
            k = sim.revealed
            delivery = sim.delivery_time[:k]
            return int(np.where(delivery >= 0, delivery, t).sum() - sim.release[:k].sum())
        done = sim.num_delivered  # delivery times are -1 until then: their sum is the delivered ones' minus the rest
        return int(sim.delivery_time.sum()) + (self.num_tasks - done) * (t + 1)

    def _ended_truncated(self) -> bool:
        """Whether the replication that just ended was truncated: the ``max_steps`` cap, or (lifelong) the
        horizon with tasks still to deliver; not when every task it could reveal was delivered."""
        run = self._run
        if run.truncated:
            return True
        return self.lifelong and run.num_delivered < len(run.simulation().tasks)

    def _metrics_info(self, final: bool) -> dict[str, float]:
        """The flat ``metrics_<name>`` entries of ``infos``: the final measures, or -1.0 before the end."""
        if not final:
            return _NO_LIFELONG_METRICS if self.lifelong else _NO_METRICS
        return {f"metrics_{name}": float(value) for name, value in self.final_metrics().items()}

    def _agent_info(self, i: int, t: int, metrics: dict[str, float], mask, **extra) -> dict[str, Any]:
        """AMR ``i``'s infos at time ``t``: the keys both envs have, then ``extra`` (the env's own), the metrics,
        and ``mask()`` as ``"action_mask"`` where the observation has no mask (``obs_format="box"``)."""
        info = {"time": t, "elapsed": t - self._decision_time[i], "task": self._last_task[i],
                "decisions": self._decisions[i], "invalid_action": self._invalid[i], **extra, **metrics}
        if self.mask_in_infos:
            info["action_mask"] = mask()
        return info


__all__ = ["LIFELONG_METRICS", "METRICS", "OBS_FORMATS", "OBS_TYPES", "RENDER_MODES", "REWARD_TYPES", "WarehouseBase", "resolve_scenario"]
