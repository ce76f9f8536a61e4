"""A trained DQN acting greedily on live dispatch requests: :class:`GreedyDQN`.

The one place where a trained network meets the simulator: the training
run's held-out evaluation, the model soup's and the ``paper-dqn`` dispatcher
all roll it out from a :class:`~warehouse_marl.core.DispatchRequest`.
Importing this module does not import torch; building a :class:`GreedyDQN`
does (the ``rl`` extra).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from gymnasium import spaces

from warehouse_marl.core import PAPER_DISPATCH, DispatchRequest
from warehouse_marl.envs.dispatch import EnvCache, observation_channels


class GreedyDQN:
    """A trained network and the env settings it was trained with, acting greedily.

    Args:
        policy: A loaded :class:`~warehouse_marl.rl.networks.DuelingQRDQNPolicy` (eval mode).
        env_kwargs: :class:`DispatchEnv` keyword arguments it was trained with (``view``, ...).
        shield: Roll out behind the one-step conflict shield: at each step the best action by the Q-values
            among those that do not run into an active AMR on the next step
            (:meth:`DispatchEnv.conflict_free_moves`), the greedy one if every action would.
    """

    def __init__(self, policy, env_kwargs: dict, shield: bool = False):
        import torch as th  # the rl extra

        # Batch-1 inference is fastest on one thread, and evaluation fans out over processes: more threads
        # per process only make them spin against each other on a small machine.
        th.set_num_threads(1)
        self._th = th
        self.policy = policy
        self.env_kwargs = dict(env_kwargs)
        self.env_for = EnvCache(**self.env_kwargs)
        self.shield = shield

    @classmethod
    def load(cls, model_dir: str | Path, weights: str | Path | None = None, shield: bool = False) -> GreedyDQN:
        """Load ``model.pt`` and ``config.json`` from a folder written by ``warehouse-marl train``.

        Args:
            model_dir: The folder.
            weights: Another weights file of the same run instead of ``model.pt`` (``best.pt``, ``checkpoint.pt``).
            shield: Roll out behind the one-step conflict shield.
        """
        # torch and sb3 (the rl extra), which importing this module must not need
        from warehouse_marl.rl.qrdqn import DQNConfig, build_policy
        from warehouse_marl.rl.weights import load_weights

        model_dir = Path(model_dir)
        try:
            config = json.loads((model_dir / "config.json").read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{model_dir / 'config.json'}: cannot read the model's config ({exc})") from None
        dqn = DQNConfig.from_dict(config["dqn"])
        height, width = config["frame_shape"]
        route_horizon = int(config.get("route_horizon", 0))  # models from before these channels have neither
        distance_channel = bool(config.get("distance_channel", False))
        channels = observation_channels(config["num_frames"], route_horizon, distance_channel)
        obs_space = spaces.Box(0, 255, (channels, height, width), np.uint8)
        policy = build_policy(obs_space, spaces.Discrete(PAPER_DISPATCH.num_actions), dqn)
        load_weights(policy, model_dir / "model.pt" if weights is None else weights)
        env_kwargs = {"view": config["view"], "num_frames": config["num_frames"], "max_steps": config["max_steps"],
                      "route_horizon": route_horizon, "distance_channel": distance_channel}
        return cls(policy, env_kwargs, shield)

    def act(self, observation: np.ndarray, allowed: np.ndarray | None = None) -> int:
        """The greedy action: argmax over actions of the mean quantile.

        Args:
            observation: One observation.
            allowed: Optional bool mask of the actions to choose from; ignored when it allows none.
        """
        th = self._th
        with th.no_grad():
            obs = th.as_tensor(observation[None], device=self.policy.device)
            q_values = self.policy.quantile_net(obs).mean(dim=1)[0]  # (A,): the mean over the quantiles
        if allowed is not None and allowed.any():
            q_values = q_values.masked_fill(~th.as_tensor(allowed), -float("inf"))
        return int(q_values.argmax())

    def rollout(self, request: DispatchRequest) -> dict:
        """Drive the dispatching agent from the live request; the episode's final ``info``."""
        env = self.env_for(request)
        obs, _ = env.reset(options={"request": request})
        while True:
            allowed = env.unwrapped.conflict_free_moves() if self.shield else None
            obs, _, terminated, truncated, info = env.step(self.act(obs, allowed))
            if terminated or truncated:
                return info
