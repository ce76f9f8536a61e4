"""What the dispatchers that drive the paper's dispatching agent share (``paper-dqn``, ``planner``).

Such a dispatcher builds a dispatching-agent episode from the live request, lets something drive the
dispatching AMR until the episode ends, and turns a success into a ``Decision``: the task whose pickup was
reached, with the path as waypoints. A failed episode falls back to STD and is counted.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core import Decision, DispatchRequest, std_task
from warehouse_marl.core.dispatch_state import task_at_agent

__all__ = ["AgentEpisodeDispatch", "task_at_agent"]


class AgentEpisodeDispatch:
    """Base of the dispatchers that answer a request by a dispatching-agent episode.

    Subclasses implement :meth:`drive`.

    Attributes:
        fallbacks: Requests answered by STD because the episode failed, this replication.
        decisions: Requests answered, this replication.
    """

    name = "agent-episode"

    def __init__(self):
        self.fallbacks = 0
        self.decisions = 0

    def reset(self, rng: np.random.Generator) -> None:
        """Start a replication: the counters go back to zero (the policy is deterministic)."""
        self.fallbacks = self.decisions = 0

    def drive(self, request: DispatchRequest) -> dict:
        """Drive the dispatching agent through an episode from ``request``; the episode's final ``info``."""
        raise NotImplementedError

    def __call__(self, request: DispatchRequest) -> int | Decision:
        self.decisions += 1
        task = task_at_agent(request)
        if task is not None:
            return task
        info = self.drive(request)
        if info["outcome"] == "success":
            return Decision(task=int(info["task"]), waypoints=[tuple(map(int, p)) for p in info["path"][1:]])
        self.fallbacks += 1
        return std_task(request)
