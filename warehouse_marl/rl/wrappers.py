"""The training env: the dispatching-agent env under the training aids' wrappers (ours).

:func:`training_env` builds it from a :class:`~warehouse_marl.rl.recipes.TrainConfig`:
:class:`PotentialShaping` when ``shaping`` is on, :class:`ExpertLabels` when the
agent's transitions are labelled with the expert's action. :func:`expert_for` is
the demonstrator the config names. The wrappers change only what the learner sees;
the env itself keeps the paper's rewards and observations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

import gymnasium as gym

from warehouse_marl.core.experts import nearest_pickup_field
from warehouse_marl.envs.dispatch import DispatchEnv

if TYPE_CHECKING:  # annotations only: recipes needs torch, these wrappers do not
    from warehouse_marl.rl.recipes import TrainConfig

Expert = Callable[[gym.Env], int]  # expert(env) -> action in the env's current state


def training_env(config: TrainConfig, labels: bool = False) -> gym.Env:
    """The dispatching-agent env of ``config``, with its shaping, and with the expert's labels if ``labels``."""
    env = DispatchEnv(scenario=config.scenario, view=config.view, mode=config.mode,
                      near_penalty=config.near_penalty, route_horizon=config.route_horizon,
                      distance_channel=config.distance_channel)
    if config.shaping:
        env = PotentialShaping(env, config.shaping, config.dqn.gamma)
    return ExpertLabels(env, expert_for(config)) if labels else env


def expert_for(config: TrainConfig) -> Expert:
    """``expert(env) -> action`` for the config's demonstrator (``TrainConfig.expert``)."""
    if config.expert == "planner":
        near_penalty = config.near_penalty  # the planner optimises the penalised return too
        return lambda env: env.unwrapped.planner_action(near_penalty=near_penalty)
    if config.expert == "safe":
        return lambda env: env.unwrapped.safe_expert_action()
    return lambda env: env.unwrapped.expert_action()


class ExpertLabels(gym.Wrapper):
    """Puts the expert's action in the state before each step into ``info["expert_action"]`` (ours).

    The replay buffer stores it with the transition and the large-margin loss
    pulls the greedy action towards it in the states the agent visits
    (DAgger-style labelling; the expert sees the active AMRs' routes, the
    network only the frames). Rewards and observations are unchanged.

    Args:
        env: The dispatching-agent env (possibly wrapped).
        expert: ``expert(env) -> action`` for the current state.
    """

    def __init__(self, env: gym.Env, expert: Expert):
        super().__init__(env)
        self.expert = expert
        self._label = -1

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._label = self.expert(self.env)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = {**info, "expert_action": self._label}
        self._label = -1 if terminated or truncated else self.expert(self.env)
        return obs, reward, terminated, truncated, info


class PotentialShaping(gym.Wrapper):
    """Potential-based shaping (see ``TrainConfig.shaping``) for the dispatching-agent env.

    Adds ``gamma * phi(s') - phi(s)`` to each reward, with ``phi = -scale *
    grid steps to the nearest candidate pickup`` and ``phi = 0`` once the
    episode ends. A training aid only: the env itself keeps the paper's rewards.

    Args:
        env: The dispatching-agent env (possibly wrapped).
        scale: Reward per grid step of the potential.
        gamma: The learner's discount.
    """

    def __init__(self, env: gym.Env, scale: float, gamma: float):
        super().__init__(env)
        self.scale, self.gamma = float(scale), float(gamma)
        self._field, self._phi = None, 0.0

    def _potential(self) -> float:
        steps = self._field[self.env.unwrapped.agent_cell]
        return -self.scale * float(max(steps, 0))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        inner = self.env.unwrapped
        self._field = nearest_pickup_field(inner.map, inner.state.pickups)
        self._phi = self._potential()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = 0.0 if terminated or truncated else self._potential()
        reward = float(reward) + self.gamma * phi - self._phi
        self._phi = phi
        return obs, reward, terminated, truncated, info
