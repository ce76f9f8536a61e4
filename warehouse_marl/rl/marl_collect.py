"""Sampling for IPPO and MAPPO: whole replications of the PettingZoo AEC env, several per process, cut into each
AMR's semi-MDP transitions (numpy only; the policy is a callable).

Every AMR acts when it asks for a task. Its transition runs from that decision to *its own* next decision (or
the end of the replication), with the reward the AEC env accumulated for it in between (``env.last()``), so
an AMR's trajectory is one episode of its own and GAE bootstraps each decision from the same AMR's next one.

:class:`VectorSampler` steps ``num_envs`` AEC envs in lock step: at each step it encodes every env's pending
request (:class:`~warehouse_marl.envs.candidates.CandidateEncoder`, the rows the scorer reads), calls the policy
once on the batch and dispatches each env's sampled slot. A finished replication is handed over as
:class:`Replication` and its env restarts on the next training seed. The policy call is batched; that is the
vectorised path ``benchmarks/marl_speed.py`` times against one env.

:class:`ShardedSampler` splits each rollout into independent shards (:func:`sample_shard`, each its own
vector of envs and seeds) that worker processes or Ray tasks can run: the scale-out path.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from warehouse_marl.core.seeds import TRAINING_SEED_BASE
from warehouse_marl.envs.aec import WarehouseAecEnv
from warehouse_marl.envs.candidates import CandidateEncoder
from warehouse_marl.rl.marl_policy import ObservationLayout

BatchPolicy = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""``policy(obs (B, size), masks (B, slots)) -> (actions (B,), values (B,), log_probs (B,))``."""


@dataclass
class Replication:
    """One finished replication, per AMR its transitions in order.

    Attributes:
        seed: The replication's seed.
        steps: Per AMR, a list of ``(obs, mask, action, value, log_prob, reward)``.
        truncated: Whether the replication hit ``max_steps`` (the last transitions are then bootstrapped).
        metrics: ``env.final_metrics()`` at the end.
    """

    seed: int
    steps: list[list[tuple]] = field(default_factory=list)
    truncated: bool = False
    metrics: dict = field(default_factory=dict)

    @property
    def decisions(self) -> int:
        """Decisions in the replication (every AMR's)."""
        return sum(len(s) for s in self.steps)


def slot_tasks(env: WarehouseAecEnv) -> np.ndarray:
    """The task in each slot of the AEC env now (batch scenarios: slot ``k`` is task ``k``)."""
    base = env.unwrapped
    return base._slot_tasks if base.lifelong else np.arange(base.num_tasks)


class Observer:
    """The flat observation (:class:`~warehouse_marl.rl.marl_policy.ObservationLayout`) of an AEC env's pending
    request: its candidates in their task slots, and the global state where the layout holds one.

    Args:
        env: The AEC env (bare).
        encoder: The candidate encoder.
        state_amrs: 0: no global state (``ippo``); else the state's AMR blocks, at least the env's fleet
            (``mappo``): the env's :meth:`~warehouse_marl.envs.multiagent.WarehouseBase.state` with zero blocks
            for the missing AMRs, so that scenarios of different fleets share one layout.
    """

    def __init__(self, env: WarehouseAecEnv, encoder: CandidateEncoder, state_amrs: int = 0):
        self.env, self.encoder = env, encoder
        base = env.unwrapped
        if state_amrs and state_amrs < base.num_amrs:
            raise ValueError(f"state_amrs ({state_amrs}) is less than the fleet of {base.scenario.id} "
                             f"({base.num_amrs})")
        slices = base.feature_slices()
        amr = slices["amr0"].stop - slices["amr0"].start
        start = slices["global"].stop + base.num_amrs * amr  # the first task block
        source = np.arange(base._features.size)
        shift = np.where(source >= start, (state_amrs - base.num_amrs) * amr, 0)
        self._state_index = source + shift  # where each entry of env.state() goes
        state_size = base._features.size + (state_amrs - base.num_amrs) * amr if state_amrs else 0
        self.layout = ObservationLayout(base.max_tasks, encoder.num_features + encoder.num_context, state_size)

    def state(self) -> np.ndarray:
        """The env's global state in the layout's AMR blocks (zeros for AMRs the fleet lacks)."""
        out = np.zeros(self.layout.state_size, np.float32)
        out[self._state_index] = self.env.unwrapped.state()
        return out

    def __call__(self, out: np.ndarray | None = None) -> np.ndarray:
        """The pending request's observation (written into ``out`` when given)."""
        base = self.env.unwrapped
        ids, rows, context = self.encoder.encode(base.request)
        if base.lifelong:  # slot k holds the k-th oldest visible task; candidates beyond the slots are left out
            where = {int(task): k for k, task in enumerate(slot_tasks(self.env))}
            keep = [j for j, task in enumerate(ids) if int(task) in where]
            ids, rows = np.array([where[int(ids[j])] for j in keep], np.int64), rows[keep]
        state = self.state() if self.layout.state_size else None
        return self.layout.pack(ids, rows, context, state, out)


def _play(env: WarehouseAecEnv, observer: Observer, seed: int) -> Iterator:
    """A generator that plays one replication: it yields ``(obs, mask)`` at each decision, is sent
    ``(action, value, log_prob)`` back, and returns the :class:`Replication`."""
    env.reset(seed=seed)
    base = env.unwrapped
    index = {agent: i for i, agent in enumerate(base.possible_agents)}
    rep = Replication(seed, [[] for _ in base.possible_agents])
    pending: dict[str, tuple] = {}
    for agent in env.agent_iter():
        _, reward, terminated, truncated, _ = env.last(observe=False)
        if agent in pending:
            rep.steps[index[agent]].append((*pending.pop(agent), float(reward)))
        if terminated or truncated:
            rep.truncated |= bool(truncated)
            env.step(None)
            continue
        mask = env.action_mask().astype(bool)
        obs = observer()
        action, value, log_prob = yield obs, mask
        pending[agent] = (obs, mask, int(action), float(value), float(log_prob))
        env.step(int(action))
    rep.metrics = env.final_metrics()
    return rep


class VectorSampler:
    """``num_envs`` AEC envs stepped in lock step with one batched policy call per step.

    Args:
        makers: Each builds one bare AEC env; env ``k`` is ``makers[k % len(makers)]()`` (several scenarios
            sampled together).
        encoder: The candidate encoder.
        state_amrs: The observations' global state (:class:`Observer`; 0: none).
        num_envs: Envs in the process.
        seed_start: Offset of the first training seed from ``2**31``; the ``k``-th replication the sampler
            starts runs training seed ``2**31 + seed_start + k`` (after a resume, from :attr:`next_seed`).

    Attributes:
        layout: The observation layout (the same for every env).
        next_seed: Offset of the next replication's training seed.
    """

    def __init__(self, makers: Sequence[Callable[[], WarehouseAecEnv]], encoder: CandidateEncoder,
                 state_amrs: int = 0, num_envs: int = 8, seed_start: int = 0):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.envs = [makers[k % len(makers)]() for k in range(num_envs)]
        self.observers = [Observer(env, encoder, state_amrs) for env in self.envs]
        if len({observer.layout for observer in self.observers}) > 1:
            slots = {env.unwrapped.scenario.id: observer.layout.slots for env, observer in zip(self.envs, self.observers)}
            raise ValueError(f"one network cannot read these scenarios together: their task slots differ ({slots})")
        self.layout = self.observers[0].layout
        self.next_seed = int(seed_start)
        self._games: list = [None] * num_envs
        self._asks: list = [None] * num_envs

    def _start(self, k: int) -> None:
        game = _play(self.envs[k], self.observers[k], TRAINING_SEED_BASE + self.next_seed)
        self.next_seed += 1
        self._games[k], self._asks[k] = game, next(game)

    def collect(self, policy: BatchPolicy, decisions: int) -> list[Replication]:
        """Whole replications under ``policy`` until they hold at least ``decisions`` decisions.

        Replications still running when enough have finished are dropped (on-policy data only): every
        call starts its envs afresh.
        """
        for k in range(len(self.envs)):
            self._start(k)
        done: list[Replication] = []
        gathered = 0
        while gathered < decisions:
            obs = np.stack([ask[0] for ask in self._asks])
            masks = np.stack([ask[1] for ask in self._asks])
            actions, values, log_probs = policy(obs, masks)
            for k, game in enumerate(self._games):
                try:
                    self._asks[k] = game.send((actions[k], values[k], log_probs[k]))
                except StopIteration as stop:
                    done.append(stop.value)
                    gathered += stop.value.decisions
                    self._start(k)
        return done




class TorchBatchPolicy:
    """An sb3 actor-critic policy as a :data:`BatchPolicy` (sampled actions, values, log-probabilities); it
    pickles, so it travels to the processes or Ray tasks that run :func:`sample_shard`.

    Args:
        policy: The ``MaskableActorCriticPolicy`` (on the CPU).
    """

    def __init__(self, policy):
        self.policy = policy

    def __call__(self, obs: np.ndarray, masks: np.ndarray):
        import torch as th

        with th.no_grad():
            actions, values, log_probs = self.policy(th.as_tensor(obs), action_masks=masks)
        return actions.numpy(), values.numpy().reshape(-1), log_probs.numpy()


SHARD_SEEDS = 10**5
"""Training seeds each shard of a rollout may use (:class:`ShardedSampler`); a shard runs far fewer replications."""

_SHARD_SAMPLERS: dict = {}  # per process: each shard layout's envs, kept between rollouts


def sample_shard(policy: BatchPolicy, scenario_ids: Sequence[str], reward: str, state_amrs: int, seed_start: int,
                 torch_seed: int, decisions: int) -> list[Replication]:
    """One shard of a rollout: envs of ``scenario_ids`` (one each) from training seed ``2**31 + seed_start`` on,
    the policy's draws from torch's generator seeded with ``torch_seed``, until ``decisions`` are gathered.

    A pure function of its arguments (the caller's random state is left as it was), so it gives the same
    replications in this process, in a worker process or in a Ray task.
    """
    import torch as th

    from warehouse_marl.core.scenarios import get_scenario

    key = (tuple(scenario_ids), reward, state_amrs)
    sampler = _SHARD_SAMPLERS.get(key)
    if sampler is None:
        makers = [lambda s=get_scenario(sid): WarehouseAecEnv(s, reward=reward) for sid in scenario_ids]
        sampler = _SHARD_SAMPLERS[key] = VectorSampler(makers, CandidateEncoder(), state_amrs, len(makers))
    sampler.next_seed = seed_start
    threads = th.get_num_threads()
    th.set_num_threads(1)
    try:
        with th.random.fork_rng(devices=[]):
            th.manual_seed(torch_seed)
            return sampler.collect(policy, decisions)
    finally:
        th.set_num_threads(threads)


class ShardedSampler:
    """A rollout as ``shards`` independent pieces, each :func:`sample_shard` on a share of the envs, run by
    ``mapper``: one after another in this process, over worker processes, or as Ray tasks, with the same
    replications every way (the shards' seeds follow from the run's seed and the rollout's index alone).

    Args:
        scenario_ids: The scenario of each env of the vector (env ``j`` goes to shard ``j % shards``).
        reward: The envs' reward.
        state_amrs: The observations' global state (:class:`Observer`; 0: none).
        shards: Pieces per rollout.
        seed_base: The run's first training seed offset; rollout ``r``'s shard ``k`` starts at
            ``seed_base + (r * shards + k) * SHARD_SEEDS``.
        mapper: ``mapper(fn, jobs) -> [fn(*job) for job in jobs]``, in order (default: in this process).

    Attributes:
        next_seed: The index of the next rollout (what a checkpoint records).
    """

    def __init__(self, scenario_ids: Sequence[str], reward: str, state_amrs: int, shards: int, seed_base: int,
                 mapper: Callable | None = None):
        if not 1 <= shards <= len(scenario_ids):
            raise ValueError(f"shards must be in [1, {len(scenario_ids)}] (the envs), got {shards}")
        self.parts = [tuple(scenario_ids[k::shards]) for k in range(shards)]
        self.reward, self.state_amrs, self.seed_base = reward, state_amrs, seed_base
        self.mapper = mapper or (lambda fn, jobs: [fn(*job) for job in jobs])
        self.next_seed = 0

    def collect(self, policy: BatchPolicy, decisions: int) -> list[Replication]:
        """One rollout's replications, at least ``decisions`` decisions, shard by shard in order."""
        shards, r = len(self.parts), self.next_seed
        share = -(-decisions // shards)
        jobs = [(policy, part, self.reward, self.state_amrs, self.seed_base + (r * shards + k) * SHARD_SEEDS,
                 self.seed_base + r * shards + k, share) for k, part in enumerate(self.parts)]
        self.next_seed += 1
        return [rep for part in self.mapper(sample_shard, jobs) for rep in part]


__all__ = ["SHARD_SEEDS", "BatchPolicy", "Observer", "Replication", "ShardedSampler", "TorchBatchPolicy",
           "VectorSampler", "sample_shard", "slot_tasks"]
