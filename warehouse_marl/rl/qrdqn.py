"""The paper's DQN as a QR-DQN subclass: double-Q targets, prioritized replay, n-step, demonstrations.

:class:`PaperQRDQN` extends sb3-contrib's ``QRDQN`` by overriding ``train``:

- **Double Q** (``double_q=True``; van Hasselt et al. 2016, paper eq. 4): the
  next action is the argmax of the ONLINE net's mean quantiles, and its
  quantiles come from the TARGET net. Off: both from the target net (QR-DQN).
- **Prioritized replay**: with a :class:`~warehouse_marl.rl.replay.PrioritizedReplayBuffer`
  the per-sample quantile Huber loss (summed over current quantiles, averaged
  over target quantiles, the same reduction as sb3-contrib's, before the batch
  mean) is weighted by the importance weights, and becomes each sample's new
  priority. Beta is annealed to 1 with training progress.
- **n-step returns**: the buffer's ``discounts`` (``gamma ** k``) replace ``gamma``.
- **Large-margin loss** on samples with an expert label (DQfD, Hester et al.
  2018; ours, off by default: ``margin_loss_weight=0``):
  ``max_a [Q(s, a) + margin * (a != a_E)] - Q(s, a_E)`` with Q the mean of the
  quantiles, averaged over the batch (zero for unlabelled samples). The label
  ``a_E`` is the action of a demonstration, or the expert's action in the
  state of an agent transition when the env reports it as
  ``info["expert_action"]`` (DAgger-style labels; ours, see
  ``warehouse_marl.rl.wrappers.ExpertLabels``).

:func:`make_model` is the entry point for a trainer::

    from warehouse_marl.rl import DQNConfig, make_model, prefill_demonstrations, save_weights
    config = DQNConfig(arch="compact", n_step=1)       # dueling, double Q, prioritized: on by default
    model = make_model(env, config, seed=0)             # or make_model(env, arch="compact", double_q=False, ...)
    prefill_demonstrations(model.replay_buffer, demo_env, expert, 20_000)   # optional CPU aid
    model.learn(200_000)
    save_weights(model, "model.pt")                     # the online net's state dict, tensors only
    Path("config.json").write_text(json.dumps(model.dqn_config.to_dict()))   # the effective config

and :func:`build_policy` plus :func:`~warehouse_marl.rl.weights.load_weights` rebuild a greedy policy from
a config and weights without an env or a pickle (``torch.load(weights_only=True)``).
The weights functions live in :mod:`warehouse_marl.rl.weights` (re-exported by :mod:`warehouse_marl.rl`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Literal

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib import QRDQN
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv

from warehouse_marl.rl.networks import ARCHITECTURES, DuelingQRDQNPolicy
from warehouse_marl.rl.replay import PrioritizedReplayBuffer

__all__ = [
    "DQNConfig",
    "PaperQRDQN",
    "build_policy",
    "large_margin_loss",
    "make_model",
    "prefill_demonstrations",
    "quantile_huber_loss_per_sample",
    "quantile_td_targets",
]


def quantile_huber_loss_per_sample(current_quantiles: th.Tensor, target_quantiles: th.Tensor) -> th.Tensor:
    """Quantile Huber loss (kappa = 1) of each sample, before the batch mean.

    The reduction matches sb3-contrib's ``quantile_huber_loss(...,
    sum_over_quantiles=True)``: sum over the current quantiles, mean over the
    target quantiles; the batch mean of this is that function's value.

    Args:
        current_quantiles: ``(B, N)`` predicted quantiles of the taken action.
        target_quantiles: ``(B, N')`` target quantiles (no gradient needed).

    Returns:
        ``(B,)`` losses.
    """
    if current_quantiles.ndim != 2 or target_quantiles.ndim != 2:
        raise ValueError(
            f"current_quantiles and target_quantiles must be 2-D (batch, quantiles), got "
            f"{tuple(current_quantiles.shape)} and {tuple(target_quantiles.shape)}"
        )
    num_quantiles = current_quantiles.shape[1]
    taus = (th.arange(num_quantiles, device=current_quantiles.device, dtype=th.float32) + 0.5) / num_quantiles
    deltas = target_quantiles.unsqueeze(1) - current_quantiles.unsqueeze(2)  # (B, N, N')
    abs_deltas = deltas.abs()
    huber = th.where(abs_deltas > 1.0, abs_deltas - 0.5, 0.5 * deltas**2)
    weighted = (taus.view(1, -1, 1) - (deltas.detach() < 0).float()).abs() * huber
    return weighted.sum(dim=1).mean(dim=1)


def quantile_td_targets(
    next_target_quantiles: th.Tensor,
    rewards: th.Tensor,
    dones: th.Tensor,
    discounts: th.Tensor | float,
    next_online_quantiles: th.Tensor | None = None,
) -> th.Tensor:
    """Target quantiles ``r + (1 - done) * discount * Z_target(s', a*)``.

    Args:
        next_target_quantiles: ``(B, N, A)`` target net quantiles at the next observation.
        rewards: ``(B, 1)`` (n-step) rewards.
        dones: ``(B, 1)`` 1 where the transition terminated.
        discounts: ``(B, 1)`` or a float, the bootstrap discount.
        next_online_quantiles: ``(B, N, A)`` online net quantiles at the next
            observation: given, ``a*`` is their mean's argmax (double Q); None,
            ``a*`` is the target net's own argmax.

    Returns:
        ``(B, N)`` target quantiles.
    """
    selector = next_target_quantiles if next_online_quantiles is None else next_online_quantiles
    best_actions = selector.mean(dim=1).argmax(dim=1)  # (B,)
    num_quantiles = next_target_quantiles.shape[1]
    index = best_actions.view(-1, 1, 1).expand(-1, num_quantiles, 1)
    next_quantiles = next_target_quantiles.gather(dim=2, index=index).squeeze(dim=2)  # (B, N)
    return rewards + (1.0 - dones) * discounts * next_quantiles


def large_margin_loss(q_values: th.Tensor, expert_actions: th.Tensor, margin: float) -> th.Tensor:
    """DQfD's supervised large-margin loss per sample: ``max_a [Q(s,a) + l(a_E, a)] - Q(s, a_E)``.

    Args:
        q_values: ``(B, A)`` Q values (mean quantiles).
        expert_actions: ``(B,)`` int actions of the demonstrator.
        margin: ``l(a_E, a)`` for ``a != a_E`` (0 for the expert's action).

    Returns:
        ``(B,)`` non-negative losses; 0 where the expert's action leads every
        other action by at least ``margin``.
    """
    expert_actions = expert_actions.long().view(-1, 1)
    margins = th.full_like(q_values, float(margin)).scatter(1, expert_actions, 0.0)
    return (q_values + margins).max(dim=1).values - q_values.gather(1, expert_actions).squeeze(1)


class PaperQRDQN(QRDQN):
    """QR-DQN with the paper's double-Q targets, prioritized replay weights and priority updates.

    Accepts every ``QRDQN`` argument plus the ones below. With a
    ``PrioritizedReplayBuffer`` as ``replay_buffer_class`` its ``gamma`` and
    ``seed`` default to the algorithm's. With any other SB3 buffer the weights
    are 1 and no priorities are updated.

    Args:
        policy: The policy class or alias (``"DuelingCnnPolicy"`` is
            :class:`~warehouse_marl.rl.networks.DuelingQRDQNPolicy`).
        env: The environment.
        double_q: Select the next action with the online net (True) or the target net.
        margin_loss_weight: Weight of the large-margin loss on samples with an
            expert label (0 turns it off; DQfD used 1.0).
        margin: The margin for non-expert actions (DQfD used 0.8).
        **kwargs: Passed to ``QRDQN``.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        **QRDQN.policy_aliases,
        "DuelingCnnPolicy": DuelingQRDQNPolicy,
    }

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str,
        *,
        double_q: bool = True,
        margin_loss_weight: float = 0.0,
        margin: float = 0.8,
        **kwargs: Any,
    ) -> None:
        if margin_loss_weight < 0:
            raise ValueError(f"margin_loss_weight must be >= 0, got {margin_loss_weight}")
        if margin < 0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.double_q = bool(double_q)
        self.margin_loss_weight = float(margin_loss_weight)
        self.margin = float(margin)
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        buffer_class = self.replay_buffer_class
        if isinstance(buffer_class, type) and issubclass(buffer_class, PrioritizedReplayBuffer):
            given = self.replay_buffer_kwargs.setdefault("gamma", self.gamma)
            if given != self.gamma:
                raise ValueError(f"replay_buffer_kwargs['gamma'] ({given}) must equal gamma ({self.gamma})")
            self.replay_buffer_kwargs.setdefault("seed", self.seed)
        super()._setup_model()

    def compute_target_quantiles(
        self, next_observations: th.Tensor, rewards: th.Tensor, dones: th.Tensor, discounts: th.Tensor | float
    ) -> th.Tensor:
        """``(B, N)`` TD target quantiles; the next action by the online net when ``double_q``.

        Args:
            next_observations: ``(B, *obs_shape)`` observations to bootstrap from.
            rewards: ``(B, 1)`` (n-step) rewards.
            dones: ``(B, 1)`` 1 where the transition terminated.
            discounts: ``(B, 1)`` or a float, the bootstrap discount.
        """
        with th.no_grad():
            next_target = self.quantile_net_target(next_observations)
            next_online = self.quantile_net(next_observations) if self.double_q else None
            return quantile_td_targets(next_target, rewards, dones, discounts, next_online)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """Do ``gradient_steps`` updates of the online net on replayed batches."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        buffer = self.replay_buffer
        is_prioritized = isinstance(buffer, PrioritizedReplayBuffer)
        if is_prioritized:
            buffer.set_progress(1.0 - self._current_progress_remaining)

        losses, margin_losses, mean_weights = [], [], []
        for _ in range(gradient_steps):
            replay_data = buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            target_quantiles = self.compute_target_quantiles(
                replay_data.next_observations, replay_data.rewards, replay_data.dones, discounts
            )

            all_quantiles = self.quantile_net(replay_data.observations)  # (B, N, A)
            actions = replay_data.actions.long().view(-1, 1, 1).expand(-1, self.n_quantiles, 1)
            current_quantiles = all_quantiles.gather(dim=2, index=actions).squeeze(dim=2)  # (B, N)
            per_sample = quantile_huber_loss_per_sample(current_quantiles, target_quantiles)  # (B,)

            weights = getattr(replay_data, "weights", None)
            if weights is None:
                weights = th.ones_like(per_sample)
            loss = (weights * per_sample).mean()
            if self.margin_loss_weight > 0 and hasattr(replay_data, "expert_actions"):
                labels = replay_data.expert_actions
                labelled = (labels >= 0).to(per_sample.dtype)
                margins = large_margin_loss(all_quantiles.mean(dim=1), labels.clamp(min=0), self.margin)
                margin_loss = (weights * labelled * margins).mean()
                loss = loss + self.margin_loss_weight * margin_loss
                margin_losses.append(margin_loss.item())
            losses.append(loss.item())
            mean_weights.append(weights.mean().item())

            self.policy.optimizer.zero_grad()
            loss.backward()
            if self.max_grad_norm is not None:
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

            if is_prioritized:
                buffer.update_priorities(replay_data.indices, per_sample.detach().cpu().numpy())

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(np.mean(losses)))
        self.logger.record("train/mean_is_weight", float(np.mean(mean_weights)))
        if margin_losses:
            self.logger.record("train/margin_loss", float(np.mean(margin_losses)))
        if is_prioritized:
            self.logger.record("train/per_beta", buffer.beta)


# ---------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class DQNConfig:
    """Everything that defines a trained model, stored as JSON next to its weights.

    Defaults are the paper's recipe where the paper states it (Table 1, the
    four extensions on, no n-step, epsilon from 1 to 0) and common values where
    it does not (marked "ours"). Aids for CPU training (``n_step > 1``,
    ``margin_loss_weight > 0``, ``demo_priority_bonus > 0``, the compact net)
    are fields here, so a model's config names them.

    Attributes:
        arch: ``"paper"`` (Table 1) or ``"compact"`` (ours, for CPU).
        net_arch: Hidden sizes per stream; None uses the arch's (1408 / 256).
        n_quantiles: Quantiles per action (ours: 51, Rainbow's atom count).
        dueling: Value and advantage streams.
        double_q: Double-Q targets.
        prioritized: Prioritized replay (False: uniform).
        alpha: Priority exponent (Schaul et al.'s 0.6).
        beta_initial: Initial importance exponent, annealed to 1 (Schaul et al.'s 0.4).
        priority_eps: Added to losses in priorities.
        demo_priority_bonus: Added to demonstration priorities (DQfD's eps_d; 0 = off).
        n_step: n-step returns (1 = the paper).
        margin_loss_weight: DQfD large-margin loss weight (0 = off).
        margin: Its margin.
        learning_rate: Adam learning rate (ours: 2.5e-4).
        buffer_size: Replay observation slots (ours: 200,000, about 9.7 GB of
            4x110x110 frames; SB3's default 1e6 with separate next
            observations would take about 97 GB).
        learning_starts: Steps before the first update.
        batch_size: Minibatch size.
        gamma: Discount.
        train_freq: Env steps between updates.
        gradient_steps: Updates per ``train_freq`` steps.
        target_update_interval: Env steps between target net copies.
        exploration_fraction: Fraction of training over which epsilon decays.
        exploration_initial_eps: Initial epsilon (paper: 1).
        exploration_final_eps: Final epsilon (paper: 0).
        max_grad_norm: Gradient norm clip (None: no clipping).
    """

    arch: Literal["paper", "compact"] = "paper"
    net_arch: tuple[int, ...] | None = None
    n_quantiles: int = 51
    dueling: bool = True
    double_q: bool = True
    prioritized: bool = True
    alpha: float = 0.6
    beta_initial: float = 0.4
    priority_eps: float = 1e-6
    demo_priority_bonus: float = 0.0
    n_step: int = 1
    margin_loss_weight: float = 0.0
    margin: float = 0.8
    learning_rate: float = 2.5e-4
    buffer_size: int = 200_000
    learning_starts: int = 1_000
    batch_size: int = 32
    gamma: float = 0.99
    train_freq: int = 4
    gradient_steps: int = 1
    target_update_interval: int = 2_000
    exploration_fraction: float = 0.5
    exploration_initial_eps: float = 1.0
    exploration_final_eps: float = 0.0
    max_grad_norm: float | None = 10.0

    def __post_init__(self) -> None:
        if self.arch not in ARCHITECTURES:
            raise ValueError(f"arch must be one of {sorted(ARCHITECTURES)}, got {self.arch!r}")
        if self.net_arch is not None:
            object.__setattr__(self, "net_arch", tuple(int(n) for n in self.net_arch))
            if not self.net_arch or min(self.net_arch) < 1:
                raise ValueError(f"net_arch must be None or positive sizes, got {self.net_arch}")
        positive_ints = ("n_quantiles", "n_step", "buffer_size", "batch_size", "train_freq", "target_update_interval")
        for name in positive_ints:
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("learning_starts", "gradient_steps"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        unit = ("alpha", "beta_initial", "gamma", "exploration_fraction", "exploration_initial_eps",
                "exploration_final_eps")
        for name in unit:
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("priority_eps", "learning_rate"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("demo_priority_bonus", "margin_loss_weight", "margin"):
            if not float(getattr(self, name)) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.max_grad_norm is not None and not self.max_grad_norm > 0:
            raise ValueError(f"max_grad_norm must be None or > 0, got {self.max_grad_norm}")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every field."""
        data = dataclasses.asdict(self)
        data["net_arch"] = None if self.net_arch is None else list(self.net_arch)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DQNConfig:
        """Rebuild a config from :meth:`to_dict` output; unknown keys raise a ValueError."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown DQNConfig fields {unknown}; valid fields: {sorted(names)}")
        return cls(**data)

    def replace(self, **changes: Any) -> DQNConfig:
        """A copy with some fields changed; unknown names raise a ValueError listing the valid ones."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(f"unknown DQNConfig fields {unknown}; valid fields: {sorted(names)}")
        return dataclasses.replace(self, **changes)

    def policy_kwargs(self) -> dict[str, Any]:
        """``policy_kwargs`` for :class:`DuelingQRDQNPolicy`."""
        arch = ARCHITECTURES[self.arch]
        return dict(
            n_quantiles=self.n_quantiles,
            net_arch=list(self.net_arch or arch.net_arch),
            features_extractor_class=arch.features_extractor_class,
            dueling=self.dueling,
        )

    def replay_buffer_kwargs(self) -> dict[str, Any]:
        """``replay_buffer_kwargs`` for :class:`PrioritizedReplayBuffer`."""
        return dict(
            prioritized=self.prioritized, alpha=self.alpha, beta_initial=self.beta_initial,
            priority_eps=self.priority_eps, demo_priority_bonus=self.demo_priority_bonus,
            n_steps=self.n_step, gamma=self.gamma,
        )


def make_model(
    env: GymEnv,
    config: DQNConfig | None = None,
    *,
    seed: int | None = None,
    device: str = "cpu",
    verbose: int = 0,
    tensorboard_log: str | None = None,
    **overrides: Any,
) -> PaperQRDQN:
    """Build the paper's DQN for an env: a :class:`PaperQRDQN` with the dueling policy and replay buffer.

    Args:
        env: A Gymnasium env or SB3 VecEnv with a ``(C, H, W)`` uint8 Box
            observation space and a Discrete action space.
        config: The configuration (default: ``DQNConfig()``, the paper's recipe).
        seed: Seeds SB3 (torch, exploration) and the replay sampler.
        device: Torch device (``"cpu"`` by default; ``"auto"`` picks a GPU if any).
        verbose: SB3 verbosity.
        tensorboard_log: SB3 tensorboard directory, if any.
        **overrides: ``DQNConfig`` fields to change, e.g. ``arch="compact", n_step=3``.

    Returns:
        The model, ready for ``learn``; ``model.dqn_config`` is the effective
        config (with the overrides), to store as JSON next to the weights.
    """
    config = (config or DQNConfig()).replace(**overrides)
    model = PaperQRDQN(
        DuelingQRDQNPolicy,
        env,
        double_q=config.double_q,
        margin_loss_weight=config.margin_loss_weight,
        margin=config.margin,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        gamma=config.gamma,
        train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        replay_buffer_class=PrioritizedReplayBuffer,
        replay_buffer_kwargs=config.replay_buffer_kwargs(),
        target_update_interval=config.target_update_interval,
        exploration_fraction=config.exploration_fraction,
        exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps,
        max_grad_norm=config.max_grad_norm,
        policy_kwargs=config.policy_kwargs(),
        seed=seed,
        device=device,
        verbose=verbose,
        tensorboard_log=tensorboard_log,
    )
    model.dqn_config = config
    return model


def build_policy(
    observation_space: spaces.Space, action_space: spaces.Discrete, config: DQNConfig, device: str = "cpu"
) -> DuelingQRDQNPolicy:
    """A fresh policy of the config's architecture, in eval mode, for loading weights into (no env needed)."""
    policy = DuelingQRDQNPolicy(
        observation_space, action_space, lambda _: config.learning_rate, **config.policy_kwargs()
    ).to(device)
    policy.set_training_mode(False)
    return policy


def prefill_demonstrations(
    buffer: PrioritizedReplayBuffer,
    env: gym.Env,
    expert: Callable[[gym.Env, np.ndarray, dict[str, Any]], int],
    num_transitions: int,
    seed: int | None = None,
) -> dict[str, int]:
    """Roll an expert out in a (single, not vectorised) env and store its episodes as demonstrations.

    Args:
        buffer: The model's replay buffer, before any agent step.
        env: An env with the model's spaces (e.g. the dispatching-agent env).
        expert: ``expert(env, obs, info) -> action``, e.g. the env's shortest-path expert.
        num_transitions: Transitions to store; the last episode is cut there.
        seed: Seed of the first ``env.reset``.

    Returns:
        ``{"transitions", "episodes", "terminated", "truncated"}`` counts.
    """
    if int(num_transitions) < 1:
        raise ValueError(f"num_transitions must be >= 1, got {num_transitions}")
    counts = {"transitions": 0, "episodes": 0, "terminated": 0, "truncated": 0}
    obs, info = env.reset(seed=seed)
    frames, actions, rewards = [obs], [], []
    while counts["transitions"] < num_transitions:
        action = int(expert(env, obs, info))
        obs, reward, terminated, truncated, info = env.step(action)
        frames.append(obs)
        actions.append(action)
        rewards.append(float(reward))
        counts["transitions"] += 1
        if terminated or truncated or counts["transitions"] == num_transitions:
            buffer.add_demonstration_episode(np.stack(frames), np.array(actions), np.array(rewards),
                                             bool(terminated), bool(truncated))
            counts["episodes"] += 1
            counts["terminated"] += int(bool(terminated))
            counts["truncated"] += int(bool(truncated) and not terminated)
            obs, info = env.reset()
            frames, actions, rewards = [obs], [], []
    return counts
