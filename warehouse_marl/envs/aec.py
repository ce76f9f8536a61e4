"""The multi-agent face of the benchmark: a PettingZoo AEC env, one agent per AMR.

Each AMR is an agent that acts only when it is idle and asks for a dispatch; the
env is a thin layer over :class:`warehouse_marl.core.Simulation`, which does all
of the simulating. ``env(...)`` is the env wrapped in PettingZoo's
``OrderEnforcingWrapper`` (clear errors for calls out of order), ``raw_env``
the bare class. ``import warehouse_marl`` registers
``warehouse_marl/Warehouse-<scenario id>`` (e.g. ``warehouse_marl/Warehouse-S2A4-v0``)
in PettingZoo's registry for every registered scenario
(:mod:`warehouse_marl.envs.registration`); the observations are built by :mod:`warehouse_marl.envs.aec_obs`::

    import pettingzoo
    import warehouse_marl  # registers the envs

    env = pettingzoo.make("aec", "warehouse_marl/Warehouse-S2A4-v0")
    env.reset(seed=7)
    for agent in env.agent_iter():
        obs, reward, terminated, truncated, info = env.last()
        action = None if terminated or truncated else env.action_space(agent).sample(obs["action_mask"])
        env.step(action)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pettingzoo
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from warehouse_marl.core.scenarios import Scenario
from warehouse_marl.core.seeds import TRAINING_SEED_BASE
from warehouse_marl.envs.aec_obs import (  # noqa: F401  the feature names are part of this module's API
    AMR_FEATURES,
    GLOBAL_FEATURES,
    IMAGE_CHANNELS,
    LIFELONG_AMR_FEATURES,
    LIFELONG_GLOBAL_FEATURES,
    TASK_FEATURES,
    TIME_SCALE,
)
from warehouse_marl.envs.multiagent import OBS_TYPES, RENDER_MODES, REWARD_TYPES, WarehouseBase
from warehouse_marl.envs.registration import ENV_NAMESPACE


class WarehouseAecEnv(WarehouseBase, pettingzoo.AECEnv):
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
    the same space for every agent, always from the observing AMR's view. The
    mask is the unassigned tasks for the agent whose turn it is and all zero for
    the others (PettingZoo's convention).
    ``obs_format="box"``: the observation alone (the mask in ``infos[agent]["action_mask"]``), for
    wrappers that take a Box (SuperSuit, PettingZoo's ``FrameStack``...);
    ``obs_format="rllib"``: the keys ``"observations"`` and ``"action_mask"``.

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

    ``state()`` is the global state for centralised critics (MAPPO), the same for every agent: ``amr_0``'s
    ``"features"`` vector, every AMR's block in AMR order and every task slot's, whatever ``obs_type``.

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

    ``infos[agent]`` holds numbers only, the same keys from the reset on (what
    TorchRL and RLlib need): ``time`` (the sim time now), ``elapsed`` (time since
    that AMR's last decision, or since t = 0 before its first), ``task`` (the
    task dispatched at its last decision, -1 before it), ``decisions`` (its
    decision count), ``invalid_action`` (whether its last action was invalid),
    ``action_mask`` (with ``obs_format="box"`` only, where the observation has no mask) and
    ``metrics_<name>`` for each of
    :data:`~warehouse_marl.envs.multiagent.METRICS` (the replication's
    ``makespan``, ``mft``, ``distance``, ``traffic``, ``contacts``,
    ``delivered``, ``truncated`` and ``fallbacks``: invalid actions replaced by
    STD, all agents): -1.0 until the episode ends, then the final values.
    :meth:`final_metrics` gives them as a dict at any time.

    ## Lifelong Scenarios

    A lifelong scenario (``scenario.config.horizon`` set: tasks keep arriving, e.g. ``"S2A4-P85-v0"``) changes
    four things; everything above holds otherwise.

    * Actions: ``Discrete(max_tasks)`` with ``max_tasks`` defaulting to the scenario's ``max_visible`` (fixed per
      scenario). Slot ``k`` is the ``k``-th oldest *visible* task: the unassigned tasks revealed so far, oldest
      first, the first ``max_visible`` of them (``request.tasks``); the rest wait in arrival order and move up as
      slots empty. The mask is 1 for the slots holding a task (a prefix); an empty slot is an invalid action
      (STD's choice among the visible tasks, penalised). The slots are fixed from the start of a turn to its
      action (the Parallel env: of an epoch).
    * Observations (``"features"``): the global block is :data:`LIFELONG_GLOBAL_FEATURES` (time; visible tasks /
      ``max_visible``; tasks waiting behind them / ``max_visible``, at most 1), each AMR block
      :data:`LIFELONG_AMR_FEATURES` (the batch features, whose one-hot includes ``state_broken``, then
      ``stopped_left``: steps until a broken-down or delayed AMR is back, over the longest incident the scenario
      draws; a stopped AMR's target is that of the task it resumes), and task slot ``k`` describes the ``k``-th
      visible task, its ``age`` the steps since it arrived / 1000. Time features are bounded by ``horizon / 1000``.
      ``"image"``: the waiting-task channels show the visible tasks. Nothing tells of tasks not yet arrived or
      incidents not yet started.
    * Rewards: ``reward="flow_time"`` only (``"makespan"`` is refused: the episode lasts until the horizon
      whatever the dispatching). After every decision each live AMR receives minus the flow time accrued since
      the last decision, the steps every open task (revealed, not delivered) waited in between, times
      ``reward_scale`` (shared, as in a batch). An AMR's return is ``-reward_scale * sum over the revealed tasks
      of (min(delivery, end) - arrival)``: minus the total flow time, open tasks counted up to the end, warm-up
      included. Default scale ``1 / horizon``: the return is minus the mean number of open tasks over the
      episode (Little's law: arrival rate times mean flow time).
    * Episode end: at the horizon every agent is *truncated* (``truncations`` all True); an episode that ends
      earlier because every task the replication can reveal is delivered (a finite trace) *terminates*.
      ``infos`` also hold the lifelong measures as ``metrics_<name>``
      (:data:`~warehouse_marl.envs.multiagent.LIFELONG_METRICS`: ``throughput``, ``flow_mean``, ...; -1.0 until
      the end); ``metrics_truncated`` stays the ``max_steps`` cap's flag.

    A broken-down or delayed AMR (``AmrState.BROKEN``) is never asked: it is not ``agent_selection`` while
    stopped (in the Parallel env it only waits), and asks again when it is back and idle. AMRs that find no
    visible task park and ask again when a task arrives.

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
            ``num_tasks`` (default; lifelong: ``max_visible``); more lets one
            policy serve scenarios with different task counts.
        reward_scale: Multiplier of the cost (positive); ``None``: the defaults above
            (lifelong: ``1 / horizon``).
        invalid_action_penalty: Extra cost of an invalid action (``>= 0``), in reward units.
        obs_format: ``"dict"`` (default), ``"box"`` or ``"rllib"`` (Observation Space).

    ## Version History

    * v0: initial version (scenario rules v0). 0.1.0 (same id, the rules and
      numbers unchanged): flat ``metrics_<name>`` infos instead of a nested
      ``metrics`` dict at the end, ``action_mask`` in ``infos``, all-zero masks
      for agents whose turn it is not, ``obs_format``. After 0.1.0 (same id, same numbers): with numba,
      the replication runs compiled (``CompiledRun``) and ``sim`` is a snapshot built when read; the mask
      in ``infos`` with ``obs_format="box"`` only. Later (same id, same numbers): ``state()``, as the
      Parallel env has it.
    """

    metadata = {
        "name": "warehouse_marl_aec_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": 4,
        "is_parallelizable": False,
    }

    # ----------------------------------------------------------------- PettingZoo API
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Start a replication.

        Args:
            seed: The replication seed (an integer >= 0): the same tasks and
                start cells as ``scenario.simulation(seed)``. ``None``: the next
                seed from this env's generator, in the training range.
            options: Accepted for API compatibility; unused.
        """
        sim = self._start_replication(seed)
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
        self._cost = self._cost_now()
        self.agent_selection = self.possible_agents[sim.requesting_amr]
        self._update_infos()

    def step(self, action) -> None:
        """Dispatch the selected AMR's task slot and advance to the next request.

        A done agent must pass ``None``. See the class docstring for invalid actions.
        """
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        sim = self._run
        i = self._index[agent]
        task, invalid = self._decode(action)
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
            ended = self.truncations if self._ended_truncated() else self.terminations
            for a in self.agents:
                ended[a] = True
            self._update_infos(final=True)
            self._deads_step_first()
        else:
            self.agent_selection = self.possible_agents[sim.requesting_amr]
            self._update_infos()

    def observe(self, agent: str) -> Any:
        """``agent``'s observation now, as ``obs_format`` packs it; the mask is all zero unless it is ``agent``'s turn."""
        i = self._index[self._check_agent(agent)]
        return self._pack(i, self._mask_of(agent))

    def action_mask(self) -> np.ndarray:
        """``(max_tasks,) int8``: 1 for each slot holding an unassigned task (all 0 once the episode ended)."""
        return self._task_mask()

    # ----------------------------------------------------------------- internals
    def _mask_of(self, agent: str) -> np.ndarray:
        """The action mask ``agent`` sees: the task mask on its turn, else all zero (PettingZoo's convention)."""
        if agent == self.agent_selection and not self._run.done:
            return self._turn_mask.copy()
        return np.zeros(self.num_actions, np.int8)

    def _update_infos(self, final: bool = False) -> None:
        """The infos after a change (reset or step); also the turn's slots and task mask, which :meth:`_mask_of`
        copies."""
        self._refresh_slots()
        self._turn_mask = self._task_mask()
        t = self._run.time
        metrics = self._metrics_info(final)
        self.infos = {agent: self._agent_info(self._index[agent], t, metrics, lambda agent=agent: self._mask_of(agent))
                      for agent in self.agents}


raw_env = WarehouseAecEnv
"""The bare env class (no wrappers), PettingZoo's ``raw_env`` convention."""


def _forwarded(name: str) -> property:
    """A read-only attribute of the wrapped env, refused before ``reset`` as ``OrderEnforcingWrapper`` refuses it."""

    def get(self):
        if not self._has_reset:
            raise AttributeError(f"{name} cannot be accessed before reset")
        return getattr(self.env, name)

    return property(get, doc=f"The wrapped env's ``{name}`` (after ``reset``).")


class OrderEnforcing(OrderEnforcingWrapper):
    """PettingZoo's ``OrderEnforcingWrapper`` with the attributes a learner reads at every turn forwarded directly.

    The same checks and errors; ``agent_selection``, ``agents``, ``rewards``, ``terminations``, ``truncations``,
    ``infos`` and ``_cumulative_rewards`` are properties instead of going through ``__getattr__`` (PettingZoo's
    ``last()`` and ``agent_iter()`` read several of them per turn: about 15 us of a 100 us turn).
    """

    agent_selection = _forwarded("agent_selection")
    agents = _forwarded("agents")
    rewards = _forwarded("rewards")
    terminations = _forwarded("terminations")
    truncations = _forwarded("truncations")
    infos = _forwarded("infos")

    @property
    def _cumulative_rewards(self):
        """The wrapped env's ``_cumulative_rewards`` (PettingZoo's ``last()`` reads it)."""
        return self.env._cumulative_rewards

    def __str__(self) -> str:
        """The wrapped env's name, as ``OrderEnforcingWrapper`` itself prints."""
        return str(self.env)


def env(
    scenario: str | Scenario | None = None,
    render_mode: str | None = None,
    obs_type: str = "features",
    reward: str = "flow_time",
    **kwargs,
) -> OrderEnforcingWrapper:
    """The AEC env wrapped in PettingZoo's ``OrderEnforcingWrapper`` (:class:`OrderEnforcing`, a subclass).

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
            ``invalid_action_penalty``, ``render_scale``, ``obs_format``).
    """
    return OrderEnforcing(
        WarehouseAecEnv(scenario, render_mode=render_mode, obs_type=obs_type, reward=reward, **kwargs)
    )


__all__ = [
    "AMR_FEATURES", "ENV_NAMESPACE", "GLOBAL_FEATURES", "IMAGE_CHANNELS", "LIFELONG_AMR_FEATURES",
    "LIFELONG_GLOBAL_FEATURES", "OBS_TYPES", "RENDER_MODES",
    "REWARD_TYPES", "TASK_FEATURES", "TIME_SCALE", "TRAINING_SEED_BASE", "OrderEnforcing", "WarehouseAecEnv", "env",
    "raw_env",
]
