"""The paper's DQN as a dispatch policy (``make_policy("paper-dqn")``).

When an AMR asks for a task, the dispatching-agent env
(:class:`~warehouse_marl.envs.dispatch.DispatchEnv`) is built from the live
request and the DQN drives the dispatching agent greedily until it reaches a
candidate pickup: that task is the choice, and the path it took becomes the
waypoints the AMR follows (the paper's Section 3.1). If the rollout fails (it
runs onto an active AMR, or 100 steps pass), the policy falls back to STD and
counts it in :attr:`PaperDQNPolicy.fallbacks`. An AMR already standing on a
pickup takes that task (no rollout needed; not a fallback).

``paper-dqn-shield`` (ours) is the same model behind a one-step shield: at
each step of the rollout it takes the best action by the DQN's Q-values among
those that do not run into an active AMR on the next step
(:meth:`DispatchEnv.conflict_free_moves`, exact because the active AMRs'
routes are known), and the greedy one if every action would. It shows how
much of the DQN's shortfall is conflicts; ``paper-dqn`` stays the paper's
greedy rollout.

Models are a weights file (the online net's ``state_dict``, loaded with
``torch.load(weights_only=True)``; never a pickle) and a ``config.json`` next
to it, in ``baselines/paper_dqn/<map name>/``, shipped inside the wheel. Needs
torch, stable-baselines3 and sb3-contrib (``pip install "warehouse-marl[rl]"``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from warehouse_marl.core import PAPER_DISPATCH, DispatchRequest
from warehouse_marl.envs.dispatch import EnvCache, observation_channels
from warehouse_marl.policies.rollout import RolloutDispatch


def models_dir() -> Path:
    """The folder of the shipped models (inside the installed package, or the checkout's ``baselines/paper_dqn``)."""
    packaged = Path(__file__).resolve().parent.parent / "baselines" / "paper_dqn"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent.parent / "baselines" / "paper_dqn"


class GreedyDQN:
    """A trained network and the env settings it was trained with, acting greedily.

    Args:
        policy: A loaded :class:`~warehouse_marl.rl.networks.DuelingQRDQNPolicy` (eval mode).
        env_kwargs: :class:`DispatchEnv` keyword arguments it was trained with (``view``, ...).
        shield: Roll out behind the one-step conflict shield (module docstring).
    """

    def __init__(self, policy, env_kwargs: dict, shield: bool = False):
        import torch as th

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
        from gymnasium import spaces

        from warehouse_marl.rl import DQNConfig, build_policy, load_weights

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


class PaperDQNPolicy(RolloutDispatch):
    """The ``paper-dqn`` dispatcher: a greedy DQN rollout per request, STD on failure.

    Args:
        models: ``{map name: folder}``; default: the shipped models in :func:`models_dir`.
        shield: Roll out behind the one-step conflict shield (``paper-dqn-shield``; module docstring).

    Attributes:
        fallbacks: Requests answered by STD because the rollout failed, this replication.
        decisions: Requests answered, this replication.
    """

    name = "paper-dqn"

    def __init__(self, models: dict[str, str | Path] | None = None, shield: bool = False):
        super().__init__()
        self.shield = shield
        if shield:
            self.name = "paper-dqn-shield"
        self._model_dirs = {k: Path(v) for k, v in (models or {}).items()}
        self._models: dict[str, GreedyDQN] = {}

    def model_for(self, request: DispatchRequest) -> GreedyDQN:
        """The model trained for the request's map, loaded on first use."""
        name = request.map.name
        if name not in self._models:
            folder = self._model_dirs.get(name, models_dir() / name)
            if not (folder / "model.pt").is_file():
                raise FileNotFoundError(
                    f"paper-dqn has no model for map {name!r} (looked in {folder}); train one with "
                    f"'warehouse-marl train --scenario ... --out {folder}'"
                )
            self._models[name] = GreedyDQN.load(folder, shield=self.shield)
        return self._models[name]

    def drive(self, request: DispatchRequest) -> dict:
        return self.model_for(request).rollout(request)
