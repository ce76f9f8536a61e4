"""The space-time planner as a dispatcher: ``make_policy("planner")`` and ``"planner-traffic"`` (ours).

The best a dispatching agent can do in the paper's virtual environment: the request says where every other
AMR is going, so the planner (:meth:`~warehouse_marl.core.dispatch_episode.DispatchEpisode.planner_action`)
finds the path to a pickup with the best paper return that meets no other AMR (no learning involved). It is
the expert the shipped DQN models learn from and a yardstick for them: a DQN that imitated it perfectly would
score what it scores. ``planner-traffic`` also pays the shipped models' traffic penalty, 0.15 (3 moves) per
step within 4 ft of another AMR, trading distance for fewer passes. Like ``paper-dqn``, a failed rollout (no
conflict-free path within 100 steps) falls back to STD and is counted. Numpy only: the episode is the core's.
"""

from __future__ import annotations

from warehouse_marl.core import DispatchRequest
from warehouse_marl.core.config import PAPER_DISPATCH, DispatchRules
from warehouse_marl.core.dispatch_episode import DispatchEpisode
from warehouse_marl.core.dispatch_state import state_from_request
from warehouse_marl.policies.agent_episode import AgentEpisodeDispatch


class PlannerDispatch(AgentEpisodeDispatch):
    """Dispatch by the space-time planner's rollout of the dispatching-agent episode, STD on failure.

    Args:
        near_penalty: The planner's extra cost per step ending within 4 ft of another AMR, in reward units
            as the env's ``near_penalty`` (0: the paper's return only).
        name: The policy's name in results.
        rules: The episode's rules (the paper's).
    """

    def __init__(self, near_penalty: float = 0.0, name: str = "planner", rules: DispatchRules = PAPER_DISPATCH):
        super().__init__()
        self.rules = rules
        self.near_penalty = float(near_penalty)
        self.name = name

    def drive(self, request: DispatchRequest) -> dict:
        episode = DispatchEpisode(state_from_request(request), self.rules)
        while not episode.done:
            episode.step(episode.planner_action(self.near_penalty))
        return episode.final_info()
