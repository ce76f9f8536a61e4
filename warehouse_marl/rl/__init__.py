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
  :func:`make_model`, :func:`build_policy`, :func:`prefill_demonstrations`.
- :mod:`warehouse_marl.rl.weights`: weights-only :func:`save_weights` / :func:`load_weights`
  (:func:`read_weights` checks a file: a corrupt one is a one-line ``ValueError``),
  :func:`warm_start_weights`.
- :mod:`warehouse_marl.rl.greedy`: :class:`~warehouse_marl.rl.greedy.GreedyDQN`, a
  trained net rolled out greedily on live dispatch requests (what ``paper-dqn`` runs).
- :mod:`warehouse_marl.rl.train`: ``warehouse-marl train``, top to bottom; with
  :mod:`~warehouse_marl.rl.recipes` (``TrainConfig``, the ``paper`` and ``cpu``
  recipes), :mod:`~warehouse_marl.rl.wrappers` (the training aids' env wrappers),
  :mod:`~warehouse_marl.rl.held_out` (the held-out evaluation) and
  :mod:`~warehouse_marl.rl.logs` (the run's CSV logs and Figure 3).
- :mod:`warehouse_marl.rl.soup`: ``warehouse-marl soup``, the uniform weight average of fine-tuned runs.
- :mod:`warehouse_marl.rl.distill`: ``warehouse-marl train-dispatcher``, the rollout distilled into a candidate
  scorer by DAgger (the ``distilled`` dispatcher); its config in :mod:`~warehouse_marl.rl.distill_config`,
  its labels and dev scoring in :mod:`~warehouse_marl.rl.distill_data`, the torch network in
  :mod:`~warehouse_marl.rl.scorer_model`, the fit and refit in :mod:`~warehouse_marl.rl.distill_fit`, the
  worker processes in :mod:`~warehouse_marl.rl.distill_pool`, the learning curve in
  :mod:`~warehouse_marl.rl.distill_plot`. Deciding needs no torch: the numpy forward pass is
  :mod:`~warehouse_marl.rl.scorer`, and :mod:`~warehouse_marl.rl.scorer_files` loads a model folder with
  :mod:`~warehouse_marl.rl.pt_reader` (a ``torch.save`` file of tensors read with numpy).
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

The names below are imported on first use (:pep:`562`), so ``import
warehouse_marl.rl.greedy`` does not import torch: the torch-free dispatchers
(``planner``) reach it for its env cache.
"""

import importlib

_HOMES = {  # name -> the module that defines it
    **dict.fromkeys(("ARCHITECTURES", "Architecture", "CompactCNN", "DuelingQRDQNPolicy", "DuelingQuantileNetwork",
                     "PaperCNN", "dueling_combine"), "networks"),
    **dict.fromkeys(("DQNConfig", "PaperQRDQN", "build_policy", "large_margin_loss", "make_model",
                     "prefill_demonstrations", "quantile_huber_loss_per_sample", "quantile_td_targets"), "qrdqn"),
    **dict.fromkeys(("load_weights", "read_weights", "save_weights", "warm_start_weights"), "weights"),
    **dict.fromkeys(("PrioritizedReplayBuffer", "PrioritizedReplayBufferSamples", "SumTree"), "replay"),
    **dict.fromkeys(("GoalGridEnv", "goal_grid_expert"), "toy"),
}

__all__ = sorted(_HOMES)


def __getattr__(name: str):
    """Import ``name`` from its module on first use (torch and sb3 load only then)."""
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
