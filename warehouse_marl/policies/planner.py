"""The space-time planner as a dispatcher: ``make_policy("planner")`` and ``"planner-traffic"`` (ours).

The best a dispatching agent can do in the paper's virtual environment: the
request says where every other AMR is going, so
:meth:`~warehouse_marl.envs.dispatch.DispatchEnv.planner_action` finds the
path to a pickup with the best paper return that meets no other AMR (no
learning involved). It is the expert the shipped DQN models learn from and a
yardstick for them: a DQN that imitated it perfectly would score what it
scores. ``planner-traffic`` also pays 3 move-costs per step within 4 ft of
another AMR, trading distance for fewer passes. Like ``paper-dqn``, a failed
rollout (no conflict-free path within 100 steps) falls back to STD and is
counted. Needs gymnasium, not torch.
"""

from __future__ import annotations

from warehouse_marl.core import DispatchRequest
from warehouse_marl.policies.rollout import EnvCache, RolloutDispatch


class PlannerDispatch(RolloutDispatch):
    """Dispatch by the space-time planner's rollout in the dispatching-agent env, STD on failure.

    Args:
        near_cost: The planner's extra cost per step ending within 4 ft of
            another AMR (0: the paper's return only).
        name: The policy's name in results.
    """

    def __init__(self, near_cost: float = 0.0, name: str = "planner"):
        super().__init__()
        self.env_for = EnvCache(view="egocentric")  # the cheaper frames; the planner does not look at them
        self.near_cost = float(near_cost)
        self.name = name

    def drive(self, request: DispatchRequest) -> dict:
        env = self.env_for(request)
        env.reset(options={"request": request})
        while True:
            _, _, terminated, truncated, info = env.step(env.planner_action(self.near_cost))
            if terminated or truncated:
                return info
