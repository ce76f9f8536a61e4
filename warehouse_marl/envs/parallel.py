"""The multi-agent face of the benchmark as a PettingZoo Parallel env: every idle AMR acts at once.

The AEC env (:mod:`.aec`) asks one AMR at a time; this env asks, at each decision epoch (a time step at which
one or more AMRs are idle and ask for a task), all of them together, which is what RLlib, AgileRL, BenchMARL,
MAPPO implementations and SuperSuit's vector envs take. Same simulation, observations, rewards and seeds::

    import warehouse_marl
    env = warehouse_marl.parallel_env(scenario="S2A4")
    observations, infos = env.reset(seed=7)
    while env.agents:
        actions = {a: env.action_space(a).sample(observations[a]["action_mask"]) for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

``pettingzoo.make("parallel", "warehouse_marl/Warehouse-S2A4-v0")`` after ``import warehouse_marl``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pettingzoo

from warehouse_marl.core.scenarios import Scenario
from warehouse_marl.envs.multiagent import RENDER_MODES, WarehouseBase


class WarehouseParallelEnv(WarehouseBase, pettingzoo.ParallelEnv):
    """AMR dispatching in a warehouse as a Parallel game: the AMRs that are idle choose their tasks together.

    ## Description

    The simulation of :class:`~warehouse_marl.envs.aec.WarehouseAecEnv` (the paper's DES, every AMR an agent),
    stepped by decision epochs: ``step`` takes one action per agent, dispatches the *acting* agents (those
    asking for a task now, ``infos[agent]["acting"] == 1``) and advances the simulation to the next epoch.

    ## Agents

    Every AMR, ``amr_0 .. amr_{n-1}``, stays in ``agents`` at every step until the replication ends (then
    ``agents`` is empty). An AMR that is not asking acts with the "wait" action. Why not drop the non-acting
    AMRs from ``agents`` for the step: SuperSuit's vector envs, RLlib's and AgileRL's multi-agent loops and
    TorchRL's specs want a fixed set of agents; and why "wait" rather than an all-zero mask: masked categorical
    distributions (RLlib's action-masking module, TorchRL's ``MaskedCategorical``, SB3's ``MaskablePPO``) fail
    or return NaN on a mask with no valid action, while a mask with exactly one valid action is fine.

    ## Action Space

    ``Discrete(max_tasks + 1)``: action ``k < max_tasks`` is task slot ``k`` (task ids ``0 .. num_tasks - 1``;
    more slots are padding, never valid); action ``max_tasks`` is "wait". An acting agent's valid actions are
    the unassigned tasks; a non-acting agent's only valid action is "wait" (anything else it sends is ignored).

    Acting agents are served in AMR order, each seeing the choices before it. An acting agent's action is
    invalid when it is not a valid slot, is "wait", is missing from ``actions``, or names a task an earlier
    agent took at this epoch (a clash): the STD choice (the nearest unassigned task, exactly the ``"std"``
    policy) is dispatched instead, ``invalid_action_penalty`` is subtracted from that agent's reward and
    ``infos[agent]["invalid_action"]`` is 1 until it acts again (``infos[agent]["clash"]`` too, for a clash: a
    mask cannot rule one out, since the agents of an epoch choose together).

    ## Observation Space

    As the AEC env (``obs_type`` ``"features"`` or ``"image"``; ``obs_format`` ``"dict"``, ``"box"`` or
    ``"rllib"``), each agent from its own view, with an ``action_mask`` of ``max_tasks + 1`` entries.

    ## Rewards

    Cooperative, as the AEC env: after each epoch every agent receives minus the cost of the time that passed
    (flow time or elapsed time, times ``reward_scale``); an invalid action also costs its agent
    ``invalid_action_penalty``. An episode's return is therefore the AEC env's.

    ## Starting State and Episode End

    ``reset(seed=s)`` starts replication ``s`` (the tasks and start cells of ``scenario.simulation(s)``);
    without a seed, the next seed from the env's generator, in the training range ``>= 2**31``. At t = 0 every
    AMR is idle, so every agent acts. When the last task is dispatched the env runs the simulation to its end
    within that step: every agent is terminated (all tasks delivered) or truncated (the ``max_steps`` cap).

    Lifelong scenarios: as in the "Lifelong Scenarios" section of
    :class:`~warehouse_marl.envs.aec.WarehouseAecEnv`: ``Discrete(max_visible + 1)``, slot ``k`` the ``k``-th
    oldest visible task at the start of the epoch, the same slots for every acting agent; truncation at the
    horizon. AMRs that park (no visible task)
    stay in the queue, so an epoch after an arrival can have more acting agents than tasks: once an earlier agent
    takes the last visible task, the later ones are not dispatched (no penalty; their actions are ignored) and
    ask again at the next arrival. A broken-down AMR never acts: its only valid action is "wait".

    ``infos[agent]`` holds numbers only, the same keys from the reset on: ``time``, ``acting`` (1 if the agent
    acts at this epoch), ``elapsed`` (time since its last decision), ``task`` (its last task, -1 before any),
    ``decisions``, ``invalid_action``, ``clash``, ``action_mask`` (with ``obs_format="box"`` only) and
    ``metrics_<name>`` (-1.0 until the end, as in the AEC env). After the last step every mask is all zero
    (there is nothing left to choose).

    ## Arguments

    The AEC env's (:class:`~warehouse_marl.envs.aec.WarehouseAecEnv`): ``scenario``, ``render_mode``,
    ``obs_type``, ``reward``, ``map_path``, ``num_amrs``, ``max_steps``, ``max_tasks``, ``reward_scale``,
    ``invalid_action_penalty``, ``render_scale``, ``obs_format``.

    ## Version History

    * v0: initial version (scenario rules v0).
    """

    metadata = {
        "name": "warehouse_marl_parallel_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": 4,
        "is_parallelizable": True,
    }

    EXTRA_ACTIONS = 1  # the last action waits
    _acting: tuple[int, ...] | list[int] = ()  # the AMRs that act this step (none before the first reset)

    @property
    def wait_action(self) -> int:
        """The action that waits (the last one: ``max_tasks``)."""
        return self.max_tasks

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start a replication; ``(observations, infos)`` for every agent.

        Args:
            seed: The replication seed (an integer >= 0), or ``None``: the next training seed.
            options: Accepted for API compatibility; unused.
        """
        self._start_replication(seed)
        n = self.num_amrs
        self.agents = list(self.possible_agents)
        self._decision_time = [0] * n
        self._decisions = [0] * n
        self._last_task = [-1] * n
        self._invalid = [0] * n
        self._clash = [0] * n
        self._cost = self._cost_now()
        self._acting = self._epoch()
        self._refresh_slots()
        return self._observations(), self._infos(final=False)

    def step(self, actions: dict[str, Any]):
        """Dispatch the acting agents' tasks, in AMR order, and advance to the next epoch.

        Returns:
            ``(observations, rewards, terminations, truncations, infos)``, one entry per agent of this step.
        """
        if not self.agents:
            raise RuntimeError("step() after the episode ended (or before reset()); call reset()")
        sim = self._run
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        unknown = set(actions) - set(self.agents)
        if unknown:
            raise ValueError(f"actions for unknown agents {sorted(unknown)}; agents are {self.agents}")
        t0 = sim.time
        taken: set[int] = set()
        invalid_now = set()
        for i in self._acting:
            if sim.requesting_amr != i or sim.time != t0:  # tasks ran out: the rest park (batch: only at the end)
                break
            action = actions.get(self.possible_agents[i])
            task, invalid = self._decode(action)  # a task an earlier agent took is assigned by now
            self._clash[i] = int(invalid and self._slot_task(action) in taken)
            taken.add(task)
            sim.dispatch(task)
            self._decision_time[i] = t0
            self._decisions[i] += 1
            self._last_task[i] = task
            self._invalid[i] = int(invalid)
            self._fallbacks += invalid
            if invalid:
                invalid_now.add(i)
        cost = self._cost_now()
        shared = -self.reward_scale * (cost - self._cost)
        self._cost = cost
        agents = list(self.agents)
        rewards = {a: shared - (self.invalid_action_penalty if self._index[a] in invalid_now else 0.0) for a in agents}
        done = sim.done
        self._acting = [] if done else self._epoch()
        self._refresh_slots()
        observations = self._observations()
        infos = self._infos(final=done)
        truncated = done and self._ended_truncated()
        terminations = {a: done and not truncated for a in agents}
        truncations = {a: truncated for a in agents}
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    # ----------------------------------------------------------------- internals
    def _epoch(self) -> list[int]:
        """The AMRs asking now, in the order they are served (the pending request's queue)."""
        return list(self._run.queue)

    def _mask(self, i: int) -> np.ndarray:
        mask = np.zeros(self.num_actions, np.int8)
        if i in self._acting:
            mask[:] = self._task_mask()
        elif not self._run.done:
            mask[self.wait_action] = 1
        return mask

    def _observations(self) -> dict[str, Any]:
        return {agent: self._pack(i, self._mask(i)) for agent, i in self._index.items() if agent in self.agents}

    def _infos(self, final: bool) -> dict[str, dict[str, Any]]:
        t = self._run.time
        metrics = self._metrics_info(final)
        infos = {}
        for agent in self.agents:
            i = self._index[agent]
            infos[agent] = self._agent_info(i, t, metrics, lambda i=i: self._mask(i), acting=int(i in self._acting),
                                            clash=self._clash[i])
        return infos


def parallel_env(
    scenario: str | Scenario | None = None,
    render_mode: str | None = None,
    obs_type: str = "features",
    reward: str = "flow_time",
    **kwargs,
) -> WarehouseParallelEnv:
    """The Parallel env (:class:`WarehouseParallelEnv`); ``kwargs`` as the AEC env's ``env(...)``."""
    return WarehouseParallelEnv(scenario, render_mode=render_mode, obs_type=obs_type, reward=reward, **kwargs)


__all__ = ["WarehouseParallelEnv", "parallel_env"]
