"""The paper's DQN on sb3-contrib's QR-DQN: dueling quantile head, double Q, prioritized replay, and CPU aids.

Needs the ``rl`` extra (torch, stable-baselines3, sb3-contrib). Pieces:

- :mod:`warehouse_marl.rl.networks`: the Table 1 encoder (``arch="paper"``), our
  compact CPU encoder (``arch="compact"``), the dueling quantile network and
  :class:`DuelingQRDQNPolicy` (usable as ``QRDQN(DuelingQRDQNPolicy, env)``).
- :mod:`warehouse_marl.rl.replay`: :class:`SumTree` and
  :class:`PrioritizedReplayBuffer` (shared observation slots, prioritized or
  uniform, n-step returns, kept demonstrations).
- :mod:`warehouse_marl.rl.qrdqn`: :class:`PaperQRDQN` (double-Q targets,
  importance weights, priority updates, DQfD margin loss), :class:`DQNConfig`,
  :func:`make_model`, weights-only :func:`save_weights` / :func:`load_weights`
  (:func:`read_weights` checks a file: a corrupt one is a one-line ``ValueError``),
  :func:`build_policy`, :func:`prefill_demonstrations`.
- :mod:`warehouse_marl.rl.train`: ``warehouse-marl train``, the recipes and the held-out evaluation.
- :mod:`warehouse_marl.rl.soup`: ``warehouse-marl soup``, the uniform weight average of fine-tuned runs.
- :mod:`warehouse_marl.rl.toy`: :class:`GoalGridEnv`, a tiny env with the
  dispatching-agent env's spaces, for tests and benchmarks.

A trainer::

    from warehouse_marl.rl import DQNConfig, make_model, prefill_demonstrations, save_weights
    config = DQNConfig(arch="compact", n_step=3)          # every extension on by default
    model = make_model(env, config, seed=0)                # a PaperQRDQN (an sb3 OffPolicyAlgorithm)
    prefill_demonstrations(model.replay_buffer, env, expert, 20_000)   # optional
    model.learn(200_000)
    save_weights(model, "model.pt")                        # plus json.dumps(config.to_dict())

A dispatcher then rebuilds the greedy net from the JSON config and the weights::

    policy = load_weights(build_policy(obs_space, action_space, DQNConfig.from_dict(data)), "model.pt")
    action, _ = policy.predict(obs, deterministic=True)
"""

from warehouse_marl.rl.networks import (
    ARCHITECTURES,
    Architecture,
    CompactCNN,
    DuelingQRDQNPolicy,
    DuelingQuantileNetwork,
    PaperCNN,
    dueling_combine,
)
from warehouse_marl.rl.qrdqn import (
    DQNConfig,
    PaperQRDQN,
    build_policy,
    large_margin_loss,
    load_weights,
    make_model,
    prefill_demonstrations,
    quantile_huber_loss_per_sample,
    quantile_td_targets,
    read_weights,
    save_weights,
    warm_start_weights,
)
from warehouse_marl.rl.replay import PrioritizedReplayBuffer, PrioritizedReplayBufferSamples, SumTree
from warehouse_marl.rl.toy import GoalGridEnv, goal_grid_expert

__all__ = [
    "ARCHITECTURES",
    "Architecture",
    "CompactCNN",
    "DQNConfig",
    "DuelingQRDQNPolicy",
    "DuelingQuantileNetwork",
    "GoalGridEnv",
    "PaperCNN",
    "PaperQRDQN",
    "PrioritizedReplayBuffer",
    "PrioritizedReplayBufferSamples",
    "SumTree",
    "build_policy",
    "dueling_combine",
    "goal_grid_expert",
    "large_margin_loss",
    "load_weights",
    "make_model",
    "prefill_demonstrations",
    "quantile_huber_loss_per_sample",
    "quantile_td_targets",
    "read_weights",
    "save_weights",
    "warm_start_weights",
]
