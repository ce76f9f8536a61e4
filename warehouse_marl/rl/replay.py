"""Replay memory for the paper's DQN: a sum tree, prioritized or uniform sampling, n-step returns, demonstrations.

:class:`PrioritizedReplayBuffer` is an SB3 ``ReplayBuffer`` (SB3's off-policy
loop calls its ``add`` and ``sample``) built for large image observations:

- **Memory.** Every observation is stored once. A transition holds two slot
  numbers into one observation ring per env: its observation and its next
  observation. Within an episode the next observation of step t is the
  observation of step t+1, so it is the same slot; an episode costs one extra
  slot (its first observation). With the dispatching agent's ``(4, 110, 110)``
  uint8 frames that is 48,400 bytes per slot plus about 80 bytes of per-transition
  arrays and sum tree, against SB3's default layout (observation and next
  observation both stored) of 96,800 bytes. The ring of ``buffer_size`` slots
  holds slightly fewer transitions than slots (one slot per episode goes to its
  first observation); a transition whose slots were overwritten is dropped
  from sampling. Terminal observations of truncated episodes are kept, so
  time limits bootstrap correctly (SB3's ``optimize_memory_usage`` cannot).
- **Sampling.** A :class:`SumTree` over all transitions. Prioritized (Schaul et
  al. 2016): transition i is drawn with probability ``p_i / sum p``, where
  ``p_i = (loss_i + eps) ** alpha`` from its last quantile Huber loss, new ones
  at the largest priority seen so far; the batch is stratified (one draw per
  equal slice of the total). Importance weights ``w_i = (N P(i)) ** -beta``
  are divided by the largest weight in the buffer, which makes them
  ``(p_min / p_i) ** beta``; beta goes linearly from ``beta_initial`` to 1 over
  training (:meth:`PrioritizedReplayBuffer.set_progress`). With
  ``prioritized=False`` every stored transition has priority 1: uniform
  sampling, weights 1, the same memory layout.
- **n-step returns** (``n_steps``, 1 by default as in the paper): the reward sum
  ``sum_k gamma^k r_{t+k}`` up to n steps, cut at an episode end; the sample's
  ``discounts`` is ``gamma ** (steps used)`` for the bootstrap.
- **Demonstrations** (:meth:`PrioritizedReplayBuffer.add_demonstration_episode`):
  expert episodes stored in a reserved front part of the buffer that agent
  transitions never overwrite (as in DQfD, Hester et al. 2018), flagged
  ``is_demo`` in every sample (for the large-margin loss), optionally with a
  priority bonus ``demo_priority_bonus``. They must be added before the first
  agent transition.

Randomness comes from the buffer's own ``np.random.Generator`` (``seed``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["PrioritizedReplayBuffer", "PrioritizedReplayBufferSamples", "SumTree"]

_SCALAR_UPDATE_MAX = 4
"""Updates of at most this many leaves walk the tree with scalar code; larger ones go level by level in numpy."""


class SumTree:
    """A binary tree of priorities with O(log n) updates and proportional search, vectorised in numpy.

    Leaves hold non-negative priorities; each inner node holds the sum (and, in
    a second tree, the minimum of the positive priorities) of its children. A
    priority of 0 means "absent": never found, not in the minimum.

    Args:
        capacity: Number of leaves (>= 1).
    """

    def __init__(self, capacity: int) -> None:
        if int(capacity) < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self._size = 1 << max(0, (self.capacity - 1).bit_length())  # leaves, a power of two
        self._depth = self._size.bit_length() - 1
        self._sums = np.zeros(2 * self._size, dtype=np.float64)  # (2 * size,) node 1 is the root
        self._mins = np.full(2 * self._size, np.inf, dtype=np.float64)  # (2 * size,) inf where empty

    @property
    def total(self) -> float:
        """Sum of all priorities."""
        return float(self._sums[1])

    def min(self) -> float:
        """Smallest positive priority (inf when every leaf is 0)."""
        return float(self._mins[1])

    def priorities(self, indices: np.ndarray) -> np.ndarray:
        """Priorities of the given leaves, ``(len(indices),)`` float64."""
        return self._sums[self._size + self._check_indices(indices)]

    def _check_indices(self, indices: np.ndarray) -> np.ndarray:
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        if indices.size and (indices.min() < 0 or indices.max() >= self.capacity):
            raise ValueError(f"indices must be in [0, {self.capacity}), got [{indices.min()}, {indices.max()}]")
        return indices

    def update(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """Set leaves to new priorities and refresh their ancestors, one vectorised pass per level.

        Args:
            indices: ``(k,)`` leaf indices; for a repeated index the last value wins.
            priorities: ``(k,)`` non-negative finite priorities (or a scalar).
        """
        indices = self._check_indices(indices)
        priorities = np.broadcast_to(np.asarray(priorities, dtype=np.float64), indices.shape)
        if indices.size == 0:
            return
        if not np.all(np.isfinite(priorities)) or priorities.min() < 0:
            raise ValueError("priorities must be finite and >= 0")
        if indices.size > 1:
            # Keep the last occurrence of each index (a stable rule for duplicates).
            reversed_unique, first_in_reversed = np.unique(indices[::-1], return_index=True)
            indices, priorities = reversed_unique, priorities[::-1][first_in_reversed]
        nodes = indices + self._size
        self._sums[nodes] = priorities
        self._mins[nodes] = np.where(priorities > 0, priorities, np.inf)
        if indices.size <= _SCALAR_UPDATE_MAX:
            # A few leaves (every add): plain scalar arithmetic beats numpy's per-call overhead.
            sums, mins = self._sums, self._mins
            for node in nodes.tolist():
                node >>= 1
                while node:
                    left = node << 1
                    sums[node] = sums[left] + sums[left + 1]
                    mins[node] = min(mins[left], mins[left + 1])
                    node >>= 1
            return
        for _ in range(self._depth):
            # Repeated parents get the same value from their already updated children: no unique() needed.
            nodes = nodes >> 1
            left = nodes << 1
            self._sums[nodes] = self._sums[left] + self._sums[left + 1]
            self._mins[nodes] = np.minimum(self._mins[left], self._mins[left + 1])

    def find(self, values: np.ndarray) -> np.ndarray:
        """Leaves whose prefix-sum interval holds each value: leaf i for ``cum[i-1] <= v < cum[i]``.

        Args:
            values: ``(k,)`` numbers in ``[0, total)``.

        Returns:
            ``(k,)`` int64 leaf indices, never a leaf of priority 0 (a value
            pushed past the end by rounding lands on the last positive leaf).
        """
        values = np.array(values, dtype=np.float64).reshape(-1)
        if self.total <= 0:
            raise ValueError("cannot search an empty SumTree (total priority is 0)")
        nodes = np.ones(values.shape, dtype=np.int64)
        for _ in range(self._depth):
            left = 2 * nodes
            left_sums = self._sums[left]
            go_right = (values >= left_sums) & (self._sums[left + 1] > 0)
            values = np.where(go_right, values - left_sums, values)
            nodes = left + go_right
        return nodes - self._size


class PrioritizedReplayBufferSamples(NamedTuple):
    """A sampled batch: SB3's ``ReplayBufferSamples`` fields plus what prioritized replay needs.

    Attributes:
        observations: ``(B, *obs_shape)`` observations as stored (uint8 images).
        actions: ``(B, 1)`` actions.
        next_observations: ``(B, *obs_shape)`` the observation n steps later.
        dones: ``(B, 1)`` 1.0 where the n-step chain ended in a termination (no bootstrap).
        rewards: ``(B, 1)`` n-step discounted reward sums.
        discounts: ``(B, 1)`` ``gamma ** k`` for the bootstrap, k the steps used.
        weights: ``(B,)`` importance-sampling weights (max 1); ones when uniform.
        indices: ``(B,)`` int64 numpy leaf indices for ``update_priorities``.
        is_demo: ``(B,)`` 1.0 for demonstration transitions.
        expert_actions: ``(B,)`` int64 the expert's action in the observed
            state: the action itself for demonstrations, the env's
            ``info["expert_action"]`` for agent transitions, -1 where unknown.
    """

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor
    weights: th.Tensor
    indices: np.ndarray
    is_demo: th.Tensor
    expert_actions: th.Tensor


class PrioritizedReplayBuffer(ReplayBuffer):
    """SB3 replay buffer with shared observation slots, prioritized or uniform sampling, n-step returns and demos.

    See the module docstring for the design. It subclasses SB3's
    ``ReplayBuffer`` so that SB3's checks and ``replay_buffer_class`` accept it,
    but does not call ``ReplayBuffer.__init__`` (which would allocate two full
    observation arrays). Layout: ``buffer_size // n_envs`` transition rows and as
    many observation slots per env; flat transition index ``row * n_envs + env``.

    Args:
        buffer_size: Observation slots in all (split across envs), >= 2 per env.
        observation_space: The observation space.
        action_space: The action space (Discrete for DQN).
        device: Torch device for sampled tensors.
        n_envs: Number of parallel envs.
        optimize_memory_usage: Accepted for SB3 compatibility and ignored: the
            layout above always stores an observation once.
        handle_timeout_termination: Bootstrap through time limits
            (``info["TimeLimit.truncated"]``); False treats them as terminations.
        prioritized: Proportional prioritized sampling (True) or uniform (False).
        alpha: Priority exponent, in [0, 1].
        beta_initial: Importance-sampling exponent at the start of training, in [0, 1].
        priority_eps: Added to every loss so no transition gets priority 0 (> 0).
        demo_priority_bonus: Added to the loss of demonstration transitions (>= 0).
        n_steps: Steps of the n-step return (>= 1; 1 is the one-step target).
        gamma: Discount for the n-step sum (the algorithm's gamma).
        seed: Seed of the buffer's sampling generator.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        prioritized: bool = True,
        alpha: float = 0.6,
        beta_initial: float = 0.4,
        priority_eps: float = 1e-6,
        demo_priority_bonus: float = 0.0,
        n_steps: int = 1,
        gamma: float = 0.99,
        seed: int | None = None,
    ) -> None:
        if not isinstance(observation_space, spaces.Box):
            raise ValueError(f"observation_space must be a Box (Dict spaces are unsupported), got {observation_space}")
        if int(n_envs) < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        if int(buffer_size) // int(n_envs) < 2:
            raise ValueError(f"buffer_size must be >= 2 per env (n_envs={n_envs}), got {buffer_size}")
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {alpha}")
        if not 0.0 <= beta_initial <= 1.0:
            raise ValueError(f"beta_initial must be in [0, 1], got {beta_initial}")
        if not priority_eps > 0:
            raise ValueError(f"priority_eps must be > 0, got {priority_eps}")
        if not demo_priority_bonus >= 0:
            raise ValueError(f"demo_priority_bonus must be >= 0, got {demo_priority_bonus}")
        if int(n_steps) < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = int(buffer_size) // self.n_envs  # rows, and observation slots per env
        self.optimize_memory_usage = False
        self.handle_timeout_termination = bool(handle_timeout_termination)
        self.prioritized = bool(prioritized)
        self.alpha = float(alpha)
        self.beta_initial = float(beta_initial)
        self.beta = float(beta_initial)
        self.priority_eps = float(priority_eps)
        self.demo_priority_bonus = float(demo_priority_bonus)
        self.n_steps = int(n_steps)
        self.gamma = float(gamma)
        self.rng = np.random.default_rng(seed)

        rows, envs = self.buffer_size, self.n_envs
        # (slots, envs, *obs_shape): slot s of env e holds one observation, shared by up to two transitions.
        self.observations = np.zeros((rows, envs, *self.obs_shape), dtype=observation_space.dtype)
        self.obs_slots = np.full((rows, envs), -1, dtype=np.int32)  # (rows, envs) slot of the observation
        self.next_slots = np.full((rows, envs), -1, dtype=np.int32)  # (rows, envs) slot of the next observation
        self.obs_ages = np.full((rows, envs), -1, dtype=np.int64)  # (rows, envs) absolute number of the obs slot write
        self.actions = np.zeros(
            (rows, envs, self.action_dim), dtype=self._maybe_cast_dtype(action_space.dtype)
        )  # (rows, envs, action_dim)
        self.rewards = np.zeros((rows, envs), dtype=np.float32)  # (rows, envs)
        self.dones = np.zeros((rows, envs), dtype=np.float32)  # (rows, envs) terminated or truncated
        self.timeouts = np.zeros((rows, envs), dtype=np.float32)  # (rows, envs) truncated, not terminated
        self.is_stream_end = np.zeros((rows, envs), dtype=bool)  # (rows, envs) n-step chains stop here
        self.is_demo = np.zeros((rows, envs), dtype=bool)  # (rows, envs)
        self.expert_actions = np.full((rows, envs), -1, dtype=np.int8)  # (rows, envs) -1 = no label
        self.reset()

    # ------------------------------------------------------------------ bookkeeping

    def reset(self) -> None:
        """Forget every transition, demonstrations included."""
        super().reset()
        self.max_priority = 1.0
        self.num_demo_rows = 0  # rows [0, num_demo_rows) are the kept demonstrations
        self.num_demo_slots = 0  # observation slots [0, num_demo_slots) likewise
        self.num_demonstrations = 0
        self._demo_rows_per_env = np.zeros(self.n_envs, dtype=np.int64)  # (envs,)
        self._demo_slots_per_env = np.zeros(self.n_envs, dtype=np.int64)  # (envs,)
        self._rows_written = 0  # agent rows written since the start
        self._obs_written = np.zeros(self.n_envs, dtype=np.int64)  # (envs,) agent observation writes
        self._first_valid_row = np.zeros(self.n_envs, dtype=np.int64)  # (envs,) oldest live agent row (absolute)
        self._last_slot = np.full(self.n_envs, -1, dtype=np.int64)  # (envs,) slot written last
        self._last_age = np.full(self.n_envs, -1, dtype=np.int64)  # (envs,) its absolute write number
        self.obs_slots.fill(-1)
        self.next_slots.fill(-1)
        self.obs_ages.fill(-1)
        self.is_demo.fill(False)
        self.expert_actions.fill(-1)
        self.is_stream_end.fill(False)
        self.tree = SumTree(self.buffer_size * self.n_envs)
        self.pos = 0

    @property
    def agent_rows(self) -> int:
        """Rows of the ring for agent transitions (all rows but the kept demonstrations)."""
        return self.buffer_size - self.num_demo_rows

    @property
    def agent_slots(self) -> int:
        """Observation slots per env for agent transitions."""
        return self.buffer_size - self.num_demo_slots

    def size(self) -> int:
        """Transitions that can be sampled now (demonstrations included)."""
        live_agent = int(np.sum(self._rows_written - self._first_valid_row))
        return self.num_demonstrations + live_agent

    def nbytes(self) -> int:
        """Bytes held by the buffer's arrays (observations, per-transition arrays, sum tree)."""
        arrays = (
            self.observations, self.obs_slots, self.next_slots, self.obs_ages, self.actions, self.rewards,
            self.dones, self.timeouts, self.is_stream_end, self.is_demo, self.tree._sums, self.tree._mins,
        )
        return int(sum(a.nbytes for a in arrays))

    @staticmethod
    def estimate_nbytes(
        buffer_size: int, observation_space: spaces.Box, action_space: spaces.Space, n_envs: int = 1
    ) -> int:
        """Bytes :meth:`nbytes` will report for a buffer of this size, without allocating it.

        Use it to size ``buffer_size`` to a memory budget: about 48.5 kB per
        slot for the dispatching agent's ``(4, 110, 110)`` uint8 frames.
        """
        rows = max(int(buffer_size) // int(n_envs), 1)
        cells = rows * int(n_envs)
        obs = cells * int(np.prod(observation_space.shape)) * np.dtype(observation_space.dtype).itemsize
        action_dtype = ReplayBuffer._maybe_cast_dtype(action_space.dtype)
        action_dim = 1 if action_space.shape == () else int(np.prod(action_space.shape))
        per_cell = 4 + 4 + 8 + action_dim * np.dtype(action_dtype).itemsize + 4 + 4 + 4 + 1 + 1
        tree = 2 * 2 * (1 << max(0, (cells - 1).bit_length())) * 8
        return int(obs + cells * per_cell + tree)

    def set_progress(self, fraction: float) -> None:
        """Anneal beta linearly from ``beta_initial`` (fraction 0) to 1 (fraction 1 = end of training)."""
        fraction = min(max(float(fraction), 0.0), 1.0)
        self.beta = self.beta_initial + (1.0 - self.beta_initial) * fraction

    def _new_priority(self) -> float:
        return self.max_priority**self.alpha if self.prioritized else 1.0

    # ------------------------------------------------------------------ adding

    def _write_agent_obs(self, env: int, frame: np.ndarray) -> tuple[int, int]:
        """Write one observation into env's agent ring; return ``(slot, absolute write number)``."""
        age = int(self._obs_written[env])
        slot = self.num_demo_slots + age % self.agent_slots
        self.observations[slot, env] = frame
        self._obs_written[env] = age + 1
        self._last_slot[env], self._last_age[env] = slot, age
        return slot, age

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store one step of every env (SB3's ``ReplayBuffer.add`` signature).

        ``obs`` reuses the slot written last for its env when it holds the same
        frame (the common case: the previous step's next observation), else it
        gets a new slot; ``next_obs`` always gets a new slot.

        Args:
            obs: ``(n_envs, *obs_shape)`` observations.
            next_obs: ``(n_envs, *obs_shape)`` next observations (terminal ones at episode ends).
            action: ``(n_envs,)`` or ``(n_envs, action_dim)`` actions.
            reward: ``(n_envs,)`` rewards.
            done: ``(n_envs,)`` terminated or truncated.
            infos: Per env info dicts; ``"TimeLimit.truncated"`` marks a time limit,
                ``"expert_action"`` (optional) is the expert's action in ``obs``.
        """
        envs = self.n_envs
        obs = np.asarray(obs).reshape(envs, *self.obs_shape)
        next_obs = np.asarray(next_obs).reshape(envs, *self.obs_shape)
        action = np.asarray(action).reshape(envs, self.action_dim)
        done = np.asarray(done, dtype=np.float32).reshape(envs)
        if len(infos) != envs:
            raise ValueError(f"infos must hold one dict per env ({envs}), got {len(infos)}")
        if self.handle_timeout_termination:
            timeout = np.array([info.get("TimeLimit.truncated", False) for info in infos], dtype=np.float32)
        else:
            timeout = np.zeros(envs, dtype=np.float32)

        row = self.pos
        # The row about to be overwritten is the oldest agent row of every env.
        self._first_valid_row = np.maximum(self._first_valid_row, self._rows_written - self.agent_rows + 1)
        for env in range(envs):
            last = int(self._last_slot[env])
            if last >= self.num_demo_slots and np.array_equal(self.observations[last, env], obs[env]):
                obs_slot, obs_age = last, int(self._last_age[env])
            else:
                obs_slot, obs_age = self._write_agent_obs(env, obs[env])
            next_slot, _ = self._write_agent_obs(env, next_obs[env])
            self.obs_slots[row, env], self.next_slots[row, env] = obs_slot, next_slot
            self.obs_ages[row, env] = obs_age
        self.actions[row] = action
        self.rewards[row] = np.asarray(reward, dtype=np.float32).reshape(envs)
        self.dones[row] = done
        self.timeouts[row] = timeout
        self.is_stream_end[row] = done > 0
        self.is_demo[row] = False
        self.expert_actions[row] = [int(info.get("expert_action", -1)) for info in infos]
        self._rows_written += 1

        # Transitions whose observation slot was overwritten leave the sampling tree.
        stale: list[int] = []
        for env in range(envs):
            oldest_live_age = self._obs_written[env] - self.agent_slots
            first = int(self._first_valid_row[env])
            while first < self._rows_written:
                old_row = self.num_demo_rows + first % self.agent_rows
                if self.obs_ages[old_row, env] >= oldest_live_age:
                    break
                stale.append(old_row * envs + env)
                first += 1
            self._first_valid_row[env] = first
        new_leaves = row * envs + np.arange(envs)
        leaves = np.concatenate([np.asarray(stale, dtype=np.int64), new_leaves])
        priorities = np.concatenate([np.zeros(len(stale)), np.full(envs, self._new_priority())])
        self.tree.update(leaves, priorities)

        self.pos = self.num_demo_rows + (row - self.num_demo_rows + 1) % self.agent_rows
        if self.pos == self.num_demo_rows:
            self.full = True

    def add_demonstration_episode(
        self,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminated: bool,
        truncated: bool,
    ) -> None:
        """Store one expert episode in the kept front part of the buffer (before any agent step).

        The episode goes to the env column with the fewest demonstration rows.
        Its observations take ``T + 1`` slots, its transitions ``T`` rows.

        Args:
            observations: ``(T + 1, *obs_shape)`` the observations ``o_0 .. o_T``.
            actions: ``(T,)`` the expert's actions.
            rewards: ``(T,)`` the rewards received.
            terminated: The episode ended in a terminal state after the last
                action (no bootstrap from ``o_T``).
            truncated: It ended at a time limit (bootstrap from ``o_T``). With
                neither flag the episode was cut short: its last transition
                still bootstraps, but no n-step sum runs past it.

        Raises:
            ValueError: After agent transitions were added, on bad shapes, or
                when the demonstrations would leave fewer than 2 agent rows.
        """
        if self._rows_written > 0:
            raise ValueError("demonstrations must be added before the first agent transition (add())")
        observations = np.asarray(observations, dtype=self.observation_space.dtype)
        actions = np.asarray(actions).reshape(-1, self.action_dim)
        rewards = np.asarray(rewards, dtype=np.float32).reshape(-1)
        length = len(actions)
        if length < 1:
            raise ValueError("actions must hold at least one step")
        if observations.shape != (length + 1, *self.obs_shape):
            raise ValueError(
                f"observations must have shape {(length + 1, *self.obs_shape)} (T + 1 frames for T actions), "
                f"got {observations.shape}"
            )
        if rewards.shape != (length,):
            raise ValueError(f"rewards must have shape ({length},), got {rewards.shape}")
        env = int(np.argmin(self._demo_rows_per_env))
        first_row = int(self._demo_rows_per_env[env])
        first_slot = int(self._demo_slots_per_env[env])
        rows_needed = max(self.num_demo_rows, first_row + length)
        slots_needed = max(self.num_demo_slots, first_slot + length + 1)
        if rows_needed > self.buffer_size - 2 or slots_needed > self.buffer_size - 2:
            raise ValueError(
                f"demonstrations need {rows_needed} rows and {slots_needed} slots of the buffer's "
                f"{self.buffer_size} per env; at least 2 must stay for agent transitions"
            )
        slots = first_slot + np.arange(length + 1)
        rows = first_row + np.arange(length)
        self.observations[slots, env] = observations
        self.obs_slots[rows, env] = slots[:-1]
        self.next_slots[rows, env] = slots[1:]
        self.obs_ages[rows, env] = -1
        self.actions[rows, env] = actions
        self.rewards[rows, env] = rewards
        self.dones[rows, env] = 0.0
        self.timeouts[rows, env] = 0.0
        self.dones[rows[-1], env] = float(terminated or truncated)
        self.timeouts[rows[-1], env] = float(truncated and not terminated and self.handle_timeout_termination)
        self.is_stream_end[rows, env] = False
        self.is_stream_end[rows[-1], env] = True
        self.is_demo[rows, env] = True
        self.expert_actions[rows, env] = actions[:, 0] if self.action_dim == 1 else -1
        self._demo_rows_per_env[env] = first_row + length
        self._demo_slots_per_env[env] = first_slot + length + 1
        self.num_demo_rows, self.num_demo_slots = rows_needed, slots_needed
        self.num_demonstrations += length
        self.pos = self.num_demo_rows
        self.tree.update(rows * self.n_envs + env, np.full(length, self._new_priority()))

    # ------------------------------------------------------------------ sampling

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> PrioritizedReplayBufferSamples:
        """Draw a stratified batch proportional to priority (uniform when not prioritized).

        Args:
            batch_size: Transitions to draw (with replacement), >= 1.
            env: Optional VecNormalize to normalise observations and rewards.

        Returns:
            The batch, with importance weights and the leaf indices to update.
        """
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        total = self.tree.total
        if total <= 0:
            raise ValueError("the replay buffer is empty: add transitions before sampling")
        values = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        leaves = self.tree.find(np.minimum(values, np.nextafter(total, 0.0)))
        return self._get_samples(leaves, env=env)

    def _chain_rows(self, rows: np.ndarray) -> np.ndarray:
        """``(B, n_steps)`` rows of each sampled transition and the ones after it, in its ring."""
        steps = np.arange(self.n_steps)[None, :]  # (1, n)
        in_demo = rows[:, None] < self.num_demo_rows
        demo_rows = np.minimum(rows[:, None] + steps, self.buffer_size - 1)
        agent_rows = self.num_demo_rows + (rows[:, None] - self.num_demo_rows + steps) % max(self.agent_rows, 1)
        return np.where(in_demo, demo_rows, agent_rows)

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> PrioritizedReplayBufferSamples:
        leaves = np.asarray(batch_inds, dtype=np.int64)
        rows, cols = leaves // self.n_envs, leaves % self.n_envs  # (B,) each
        chain = self._chain_rows(rows)  # (B, n)
        newest_row = self.num_demo_rows + (self.pos - self.num_demo_rows - 1) % self.agent_rows
        ends = self.is_stream_end[chain, cols[:, None]]
        if self._rows_written > 0:
            ends = ends | ((chain == newest_row) & (chain >= self.num_demo_rows))
        has_end = ends.any(axis=1)
        last_step = np.where(has_end, ends.argmax(axis=1), self.n_steps - 1)  # (B,)
        used = np.arange(self.n_steps)[None, :] <= last_step[:, None]  # (B, n)
        step_discounts = self.gamma ** np.arange(self.n_steps, dtype=np.float64)  # (n,)
        chain_rewards = self._normalize_reward(self.rewards[chain, cols[:, None]], env)  # (B, n)
        returns = (chain_rewards * step_discounts * used).sum(axis=1, keepdims=True).astype(np.float32)
        last_rows = chain[np.arange(len(rows)), last_step]
        final_dones = self.dones[last_rows, cols] * (1.0 - self.timeouts[last_rows, cols])
        discounts = (self.gamma ** (last_step + 1.0)).astype(np.float32)

        if self.prioritized:
            probabilities = self.tree.priorities(leaves)
            weights = (self.tree.min() / probabilities) ** self.beta
        else:
            weights = np.ones(len(leaves))
        obs = self._normalize_obs(self.observations[self.obs_slots[rows, cols], cols], env)
        next_obs = self._normalize_obs(self.observations[self.next_slots[last_rows, cols], cols], env)
        return PrioritizedReplayBufferSamples(
            observations=self.to_torch(obs),
            actions=self.to_torch(self.actions[rows, cols]),
            next_observations=self.to_torch(next_obs),
            dones=self.to_torch(final_dones.reshape(-1, 1).astype(np.float32)),
            rewards=self.to_torch(returns),
            discounts=self.to_torch(discounts.reshape(-1, 1)),
            weights=self.to_torch(weights.astype(np.float32)),
            indices=leaves,
            is_demo=self.to_torch(self.is_demo[rows, cols].astype(np.float32)),
            expert_actions=th.as_tensor(self.expert_actions[rows, cols].astype(np.int64), device=self.device),
        )

    def update_priorities(self, indices: np.ndarray, losses: np.ndarray) -> None:
        """Set sampled transitions' priorities from their per-sample losses (no-op when uniform).

        ``p = (|loss| + priority_eps + demo_priority_bonus * is_demo) ** alpha``.
        Transitions dropped since they were sampled keep priority 0.

        Args:
            indices: ``(B,)`` leaf indices from :meth:`sample`.
            losses: ``(B,)`` per-sample quantile Huber losses.
        """
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        losses = np.abs(np.asarray(losses, dtype=np.float64).reshape(-1))
        if losses.shape != indices.shape:
            raise ValueError(f"losses must have shape {indices.shape} like indices, got {losses.shape}")
        if not np.all(np.isfinite(losses)):
            raise ValueError("losses must be finite")
        if not self.prioritized or indices.size == 0:
            return
        rows, cols = indices // self.n_envs, indices % self.n_envs
        raw = losses + self.priority_eps + self.demo_priority_bonus * self.is_demo[rows, cols]
        self.max_priority = max(self.max_priority, float(raw.max()))
        alive = self.tree.priorities(indices) > 0
        self.tree.update(indices[alive], raw[alive] ** self.alpha)
