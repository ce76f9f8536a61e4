"""The multi-agent face of the benchmark: a PettingZoo AEC env, one agent per AMR.

Each AMR is an agent that acts only when it is idle and asks for a dispatch; the
env is a thin layer over :class:`warehouse_marl.core.Simulation`, which does all
of the simulating. ``env(...)`` is the env wrapped in PettingZoo's
``OrderEnforcingWrapper`` (clear errors for calls out of order), ``raw_env``
the bare class. Importing this module registers
``warehouse_marl/Warehouse-<scenario id>`` (e.g. ``warehouse_marl/Warehouse-S2A4-v0``)
in PettingZoo's registry for every registered scenario
(:mod:`warehouse_marl.envs.registration`); the observations are built by :mod:`warehouse_marl.envs.aec_obs`::

    import pettingzoo
    import warehouse_marl.envs  # registers the envs

    env = pettingzoo.make("aec", "warehouse_marl/Warehouse-S2A4-v0")
    env.reset(seed=7)
    for agent in env.agent_iter():
        obs, reward, terminated, truncated, info = env.last()
        action = None if terminated or truncated else env.action_space(agent).sample(obs["action_mask"])
        env.step(action)
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pettingzoo
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from warehouse_marl.core import DispatchRequest, Simulation, route_table, std_task
from warehouse_marl.core.scenarios import Scenario, custom_scenario, get_scenario, scenario_ids
from warehouse_marl.core.seeds import TRAINING_SEED_BASE
from warehouse_marl.envs.aec_obs import (  # noqa: F401  the feature names are part of this module's API
    AMR_FEATURES,
    GLOBAL_FEATURES,
    IMAGE_CHANNELS,
    TASK_FEATURES,
    TIME_SCALE,
    FeatureEncoder,
    ImageEncoder,
)
from warehouse_marl.envs.registration import ENV_NAMESPACE, aec_env_id, register_envs
from warehouse_marl.render.rgb import MapCanvas, render_simulation

OBS_TYPES = ("features", "image")
REWARD_TYPES = ("flow_time", "makespan")
RENDER_MODES = ("rgb_array", "human")


class WarehouseAecEnv(pettingzoo.AECEnv):
    """AMR dispatching in a warehouse as an AEC game: each AMR asks for a task when idle.

    ## Description

    The paper's discrete event simulation (Li et al., WSC 2019) with every AMR an
    agent. At t = 0 a replication releases its tasks (20 in the paper's
    scenarios), each a retrieval (shelf to dock) or a storage (dock to shelf).
    An AMR that is idle (at t = 0, or after an unload) asks for a dispatch: it
    becomes ``agent_selection`` and picks one unassigned task. Between
    decisions the env advances the core simulation (motion at 4 ft a step,
    15-step loading and unloading, traffic holds), so consecutive calls to
    ``step`` are consecutive dispatch requests. Requests at the same time step
    are served in AMR order, each seeing the earlier choices. The simulation
    rules are those of :mod:`warehouse_marl.core.sim`; this env adds only
    observations, rewards and PettingZoo's bookkeeping.

    ## Action Space

    ``Discrete(max_tasks)``: a task slot. Slot ``k`` holds task ``k`` (task ids
    are ``0 .. num_tasks - 1``; slots from ``num_tasks`` on are padding, never
    valid). ``observation["action_mask"]`` is 1 for unassigned tasks. An
    action is *valid* if it is an integer (Python int, NumPy integer, or a
    one-element integer array) naming a slot whose mask entry is 1. Anything
    else (a masked or out-of-range slot, ``None``, a float, ...) is *invalid*
    and gets one behaviour: the STD choice (the unassigned task with the
    nearest pickup, ties to the lowest id, exactly the ``"std"`` policy) is
    dispatched instead, ``invalid_action_penalty`` is subtracted from the
    acting AMR's reward, and ``infos[agent]["invalid_action"]`` is True until
    that AMR acts again. The episode goes on; the simulation never sees the
    invalid choice. Agents that are done must step with ``None`` (PettingZoo's
    dead-agent protocol; anything else raises ``ValueError``).

    ## Observation Space

    A dict ``{"observation": ..., "action_mask": Box(0, 1, (max_tasks,), int8)}``,
    the same space for every agent, always from the observing AMR's view.

    ``obs_type="features"``: a ``float32`` vector, every entry in ``[0, 1]``
    except the time features, in ``[0, max_steps / 1000]``. Blocks, in order
    (names in :meth:`feature_names`):

    * global (:data:`GLOBAL_FEATURES`): sim time / 1000; fraction of tasks
      unassigned; fraction delivered.
    * one block per AMR (:data:`AMR_FEATURES`), the observing AMR first, then
      the others in cyclic order (``i + 1, i + 2, ...``): row / (height - 1),
      col / (width - 1); a one-hot of its :class:`~warehouse_marl.core.AmrState`;
      whether it is in a traffic hold; its remaining route length, the steps
      of handling and of hold left (divided by the map's distance scale, the
      longer of load/unload, and the hold length); the row and col of its
      target (its task's pickup while going there, its drop-off from loading
      to the end of unloading, else its own cell).
    * one block per task slot (:data:`TASK_FEATURES`): valid (unassigned);
      retrieval or not; pickup and drop-off row and col; grid distance from
      the observing AMR to the pickup and from pickup to drop-off (divided by
      the map's distance scale: the longest shortest route to any shelf or
      dock location); age = (time - release) / 1000. All zero when the slot's
      task is assigned or delivered, and for padding slots.

    ``obs_type="image"``: a top-down ``(8, height, width) uint8`` stack (110 x
    110 for S1 and S2; a custom map's own shape), one cell a pixel, 255 where a
    channel holds (:data:`IMAGE_CHANNELS`): obstacles; shelf locations; dock
    locations; pickups of unassigned tasks; drop-offs of unassigned tasks;
    other AMRs; the cells of their remaining routes; this AMR. The three
    static channels are computed once per map.

    ## Rewards

    Cooperative: after every decision, every live AMR receives the same
    (negative) cost of the time that just passed, and PettingZoo accumulates
    it until that AMR's next turn, so the reward an AMR sees at a decision is
    the cost accrued since its previous one (semi-MDP style; ``infos`` gives
    the elapsed time for discounting).

    * ``reward="flow_time"`` (default): minus the flow time accrued, i.e. the
      integral over time of the number of undelivered tasks (all tasks are
      released at t = 0), times ``reward_scale``. Each AMR's episode return is
      therefore ``-reward_scale * sum of flow times = -reward_scale *
      num_tasks * MFT``. Default scale ``0.01 / num_tasks``: return = -MFT / 100.
    * ``reward="makespan"``: minus the time elapsed, times ``reward_scale``;
      the return is ``-reward_scale * makespan``. Default scale 0.01.

    An invalid action also costs the acting AMR ``invalid_action_penalty``.

    ## Starting State

    ``reset(seed=s)`` starts replication ``s`` of the scenario: exactly the
    tasks and start cells of ``scenario.simulation(s)`` (common random numbers
    with every other policy and the evaluation seeds). ``reset()`` without a
    seed draws the next replication seed from a generator seeded by the last
    seeded reset (from OS entropy if there was none), in the training range
    ``>= 2**31``, which no evaluation seed uses. All agents are live after a
    reset, and ``amr_0`` asks first.

    ## Episode End

    An AMR that asks when no unassigned task is left parks and is done: it
    will never be asked again. With every task released at t = 0 that only
    happens after the replication's last dispatch decision, so the env runs
    the simulation to its end within that ``step`` and ends every agent at
    once, each with its final reward (the cost accrued from its last decision
    to the end, which includes the time it spent parked while the others
    finished: parking early does not opt out of the shared cost). Then each
    agent steps once with ``None`` and leaves ``agents``.

    * Termination: every task delivered.
    * Truncation: the scenario's ``max_steps`` cap (20,000 time steps; or the
      ``max_steps`` argument) reached first. It is never a termination.

    ``infos[agent]`` holds ``time`` (the sim time now), ``elapsed`` (time since
    that AMR's last decision, or since t = 0 before its first), ``task`` (the
    task dispatched at its last decision, -1 before it), ``decisions`` (its
    decision count), ``invalid_action`` (whether its last action was invalid)
    and, once the episode has ended, ``metrics``: the replication's
    ``traffic``, ``distance``, ``makespan``, ``mft``, ``contacts``,
    ``delivered``, ``truncated`` and ``fallbacks`` (invalid actions replaced by
    STD, all agents).

    ## Arguments

    Args:
        scenario: A registered scenario id or name (``"S2A4-v0"``, ``"S2A4"``)
            or a :class:`~warehouse_marl.core.scenarios.Scenario` (e.g. from
            :func:`~warehouse_marl.core.scenarios.custom_scenario`). Default ``"S2A4"``.
        render_mode: ``None``; ``"rgb_array"``: ``render()`` returns the floor as
            it stands at the current decision, ``(H, W, 3) uint8`` (see
            :func:`warehouse_marl.render.rgb.render_simulation`); ``"human"``:
            the same in a pygame window at ``metadata["render_fps"]``. Frames
            come one per decision; ``warehouse-marl render`` makes a video with
            one frame per time step.
        render_scale: Pixels per cell of rendered frames.
        obs_type: ``"features"`` or ``"image"``.
        reward: ``"flow_time"`` or ``"makespan"``.
        map_path: A user's map file; with ``num_amrs``, the scenario is
            ``custom_scenario(map_path, num_amrs)``. Not with ``scenario``.
        num_amrs: Fleet size of the custom scenario (only with ``map_path``).
        max_steps: Override the scenario's truncation cap (time steps).
        max_tasks: Action and observation slots, at least the scenario's
            ``num_tasks`` (default); more lets one policy serve scenarios with
            different task counts.
        reward_scale: Multiplier of the cost (positive); ``None``: the defaults above.
        invalid_action_penalty: Extra cost of an invalid action (``>= 0``), in reward units.

    ## Version History

    * v0: initial version (scenario rules v0).
    """

    metadata = {
        "name": "warehouse_marl_aec_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": 4,
        "is_parallelizable": False,
    }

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
    ):
        super().__init__()
        self.scenario = _resolve_scenario(scenario, map_path, num_amrs)
        if max_steps is not None:
            if not isinstance(max_steps, (int, np.integer)) or isinstance(max_steps, bool) or max_steps < 1:
                raise ValueError(f"max_steps must be a positive integer or None, got {max_steps!r}")
            config = dataclasses.replace(self.scenario.config, max_steps=int(max_steps))
            self.scenario = dataclasses.replace(self.scenario, config=config)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
        if not isinstance(render_scale, (int, np.integer)) or isinstance(render_scale, bool) or not 1 <= render_scale <= 32:
            raise ValueError(f"render_scale must be an integer in [1, 32], got {render_scale!r}")
        self.render_scale = int(render_scale)
        self._viewer = None
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type must be one of {OBS_TYPES}, got {obs_type!r}")
        if reward not in REWARD_TYPES:
            raise ValueError(f"reward must be one of {REWARD_TYPES}, got {reward!r}")
        config = self.scenario.config
        self.num_tasks = config.num_tasks
        if max_tasks is None:
            max_tasks = self.num_tasks
        if not isinstance(max_tasks, (int, np.integer)) or isinstance(max_tasks, bool) or max_tasks < self.num_tasks:
            raise ValueError(
                f"max_tasks must be an integer >= the scenario's num_tasks ({self.num_tasks}), got {max_tasks!r}"
            )
        if reward_scale is None:
            reward_scale = 0.01 / self.num_tasks if reward == "flow_time" else 0.01
        if not _is_number(reward_scale) or not math.isfinite(reward_scale) or reward_scale <= 0:
            raise ValueError(f"reward_scale must be a positive finite number or None, got {reward_scale!r}")
        penalty = invalid_action_penalty
        if not _is_number(penalty) or not math.isfinite(penalty) or penalty < 0:
            raise ValueError(f"invalid_action_penalty must be a finite number >= 0, got {penalty!r}")

        self.render_mode = render_mode
        self.obs_type = obs_type
        self.reward_type = reward
        self.max_tasks = int(max_tasks)
        self.reward_scale = float(reward_scale)
        self.invalid_action_penalty = float(penalty)
        self.num_amrs = config.num_amrs
        self.map = self.scenario.load_map()
        self.routes = route_table(self.map)
        self.possible_agents = [f"amr_{i}" for i in range(self.num_amrs)]
        self._index = {agent: i for i, agent in enumerate(self.possible_agents)}

        self._features = FeatureEncoder(self.map, config, self.routes, self.max_tasks)
        self._images = ImageEncoder(self.map, self.num_amrs)
        m = self.max_tasks
        if obs_type == "features":
            make_obs_space = lambda: gymnasium.spaces.Box(  # noqa: E731
                0.0, self._features.highs(), (self._features.size,), np.float32
            )
        else:
            make_obs_space = lambda: gymnasium.spaces.Box(0, 255, self._images.shape, np.uint8)  # noqa: E731
        self.observation_spaces = {
            agent: gymnasium.spaces.Dict(
                {"observation": make_obs_space(), "action_mask": gymnasium.spaces.Box(0, 1, (m,), np.int8)}
            )
            for agent in self.possible_agents
        }
        self.action_spaces = {agent: gymnasium.spaces.Discrete(m) for agent in self.possible_agents}

        self._rng: np.random.Generator | None = None
        self._canvas = None
        self.sim: Simulation | None = None
        self.replication_seed: int | None = None  # the seed of the current replication

    # ----------------------------------------------------------------- PettingZoo API
    def observation_space(self, agent: str) -> gymnasium.spaces.Dict:
        """The observation space of ``agent`` (the same object on every call)."""
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        """The action space of ``agent`` (the same object on every call)."""
        return self.action_spaces[self._check_agent(agent)]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Start a replication.

        Args:
            seed: The replication seed (an integer >= 0): the same tasks and
                start cells as ``scenario.simulation(seed)``. ``None``: the next
                seed from this env's generator, in the training range.
            options: Accepted for API compatibility; unused.
        """
        if seed is not None:
            if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
                raise ValueError(f"seed must be an integer >= 0 or None, got {seed!r}")
            seed = int(seed)
            self._rng = np.random.default_rng(seed)
        else:
            if self._rng is None:
                self._rng = np.random.default_rng()
            seed = int(self._rng.integers(TRAINING_SEED_BASE, 2**63 - 1))
        self.replication_seed = seed
        sim = self.sim = Simulation(self.map, self.scenario.config, seed)
        if sim.request is None:  # cannot happen with num_tasks >= 1 and max_steps >= 1
            raise RuntimeError(f"replication {seed} ended before its first dispatch request")
        self._features.begin(sim)
        n = self.num_amrs
        self.agents = list(self.possible_agents)
        self.rewards = {agent: 0.0 for agent in self.agents}
        self._cumulative_rewards = {agent: 0.0 for agent in self.agents}
        self.terminations = {agent: False for agent in self.agents}
        self.truncations = {agent: False for agent in self.agents}
        self._skip_agent_selection = None
        self._decision_time = [0] * n  # time of each AMR's last decision (0: release)
        self._decisions = [0] * n
        self._last_task = [-1] * n
        self._invalid = [False] * n
        self._fallbacks = 0
        self._cost = self._cost_now()
        self._update_infos()
        self.agent_selection = self.possible_agents[sim.request.amr]

    def step(self, action) -> None:
        """Dispatch the selected AMR's task slot and advance to the next request.

        A done agent must pass ``None``. See the class docstring for invalid actions.
        """
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        sim = self.sim
        request = sim.request
        i = self._index[agent]
        task, invalid = self._decode(action, request)
        t0 = sim.time
        sim.dispatch(task)
        self._decision_time[i] = t0
        self._decisions[i] += 1
        self._last_task[i] = task
        self._invalid[i] = invalid
        self._fallbacks += invalid

        cost = self._cost_now()
        shared = -self.reward_scale * (cost - self._cost)
        self._cost = cost
        self._cumulative_rewards[agent] = 0.0
        for a in self.agents:
            self.rewards[a] = shared
        if invalid:
            self.rewards[agent] = shared - self.invalid_action_penalty
        self._accumulate_rewards()

        if sim.done:
            ended = self.truncations if sim.truncated else self.terminations
            for a in self.agents:
                ended[a] = True
            self._update_infos(final=True)
            self._deads_step_first()
        else:
            self._update_infos()
            self.agent_selection = self.possible_agents[sim.request.amr]

    def observe(self, agent: str) -> dict[str, np.ndarray]:
        """``agent``'s observation now: ``{"observation": ..., "action_mask": (max_tasks,) int8}``."""
        i = self._index[self._check_agent(agent)]
        encoder = self._features if self.obs_type == "features" else self._images
        obs = encoder.encode(self.sim, i)
        return {"observation": obs, "action_mask": self.action_mask()}

    def action_mask(self) -> np.ndarray:
        """``(max_tasks,) int8``: 1 for each slot holding an unassigned task (all 0 once the episode ended)."""
        mask = np.zeros(self.max_tasks, np.int8)
        if not self.sim.done:
            mask[: self.num_tasks] = self.sim.assigned < 0
        return mask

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
                from warehouse_marl.render.viewer import Viewer

                self._viewer = Viewer(f"warehouse_marl {self.scenario.id}", self.metadata["render_fps"])
            self._viewer.show(frame)
            return None
        return frame

    def close(self) -> None:
        """Close the ``"human"`` window, if open."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # ----------------------------------------------------------------- extras
    @property
    def request(self) -> DispatchRequest | None:
        """The pending :class:`~warehouse_marl.core.DispatchRequest` (``None`` once the replication ended).

        Lets any ``warehouse_marl`` policy drive the env: ``env.step(policy(env.unwrapped.request))``.
        """
        return None if self.sim is None else self.sim.request

    def feature_names(self) -> list[str]:
        """Name of every entry of the ``"features"`` vector, e.g. ``"amr1_held"``, ``"task7_age"``.

        AMR blocks are named by position (``amr0`` is the observing AMR), task blocks by slot;
        :meth:`feature_slices` gives each block's slice.
        """
        return self._features.names()

    def feature_slices(self) -> dict[str, slice]:
        """Where each block of the ``"features"`` vector sits: ``"global"``, ``"amr<k>"``, ``"task<k>"``."""
        return self._features.slices()

    def final_metrics(self) -> dict[str, Any]:
        """The replication's metrics as plain numbers (final once the episode ended)."""
        metrics = self.sim.metrics()
        return {
            **metrics.summary(),
            "contacts": int(metrics.contacts),
            "delivered": int(metrics.delivered),
            "truncated": bool(metrics.truncated),
            "fallbacks": int(self._fallbacks),
        }

    # ----------------------------------------------------------------- internals
    def _check_agent(self, agent: str) -> str:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    def _decode(self, action, request: DispatchRequest) -> tuple[int, bool]:
        """``(task, invalid)``: the slot's task if ``action`` is valid, else the STD choice."""
        slot = None
        if isinstance(action, (int, np.integer)) and not isinstance(action, (bool, np.bool_)):
            slot = int(action)
        elif isinstance(action, np.ndarray) and action.size == 1 and action.dtype.kind in "iu":
            slot = int(action.reshape(()))
        if slot is not None and 0 <= slot < self.num_tasks and self.sim.assigned[slot] < 0:
            return slot, False
        return std_task(request), True

    def _cost_now(self) -> int:
        """The cost accrued from t = 0 to now: flow time so far, or elapsed time."""
        sim = self.sim
        t = sim.time
        if self.reward_type == "makespan":
            return t
        delivered = sim.delivery_time[sim.delivery_time >= 0]
        return int(delivered.sum()) + t * (self.num_tasks - len(delivered))

    def _update_infos(self, final: bool = False) -> None:
        t = self.sim.time
        metrics = self.final_metrics() if final else None
        infos = {}
        for agent in self.agents:
            i = self._index[agent]
            info = {
                "time": t,
                "elapsed": t - self._decision_time[i],
                "task": self._last_task[i],
                "decisions": self._decisions[i],
                "invalid_action": self._invalid[i],
            }
            if final:
                info["metrics"] = dict(metrics)
            infos[agent] = info
        self.infos = infos

raw_env = WarehouseAecEnv
"""The bare env class (no wrappers), PettingZoo's ``raw_env`` convention."""


def env(
    scenario: str | Scenario | None = None,
    render_mode: str | None = None,
    obs_type: str = "features",
    reward: str = "flow_time",
    **kwargs,
) -> OrderEnforcingWrapper:
    """The AEC env wrapped in PettingZoo's ``OrderEnforcingWrapper``.

    The wrapper gives PettingZoo's clear errors for calls out of order (``step``
    or ``observe`` before ``reset``, ...). Out-of-range actions are not
    asserted away: they are the env's documented invalid actions.

    Args:
        scenario: Registered scenario id or name, or a ``Scenario``; default ``"S2A4"``.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        obs_type: ``"features"`` or ``"image"``.
        reward: ``"flow_time"`` or ``"makespan"``.
        **kwargs: The other arguments of :class:`WarehouseAecEnv` (``map_path``,
            ``num_amrs``, ``max_steps``, ``max_tasks``, ``reward_scale``,
            ``invalid_action_penalty``, ``render_scale``).
    """
    return OrderEnforcingWrapper(
        WarehouseAecEnv(scenario, render_mode=render_mode, obs_type=obs_type, reward=reward, **kwargs)
    )


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _resolve_scenario(scenario, map_path, num_amrs) -> Scenario:
    if map_path is not None:
        if scenario is not None:
            raise ValueError("give either scenario or map_path (with num_amrs), not both")
        if not isinstance(num_amrs, (int, np.integer)) or isinstance(num_amrs, bool):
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


def env_id(scenario_id: str) -> str:
    """Deprecated alias of :func:`warehouse_marl.envs.registration.aec_env_id`; kept for one release."""
    return aec_env_id(scenario_id)


def register_aec_envs() -> list[str]:
    """Deprecated: :func:`warehouse_marl.envs.registration.register_envs` registers every id; this returns the AEC
    ids, as before. Kept for one release."""
    register_envs()
    return [aec_env_id(sid) for sid in scenario_ids()]


__all__ = [
    "AMR_FEATURES", "ENV_NAMESPACE", "GLOBAL_FEATURES", "IMAGE_CHANNELS", "OBS_TYPES", "RENDER_MODES",
    "REWARD_TYPES", "TASK_FEATURES", "TIME_SCALE", "TRAINING_SEED_BASE", "WarehouseAecEnv", "env", "env_id",
    "raw_env", "register_aec_envs",
]
