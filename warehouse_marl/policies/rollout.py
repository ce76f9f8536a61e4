"""What the dispatchers that drive the paper's dispatching agent share (``paper-dqn``, ``planner``).

Such a dispatcher builds a :class:`~warehouse_marl.envs.dispatch.DispatchEnv`
episode from the live request, lets something drive the dispatching AMR until
the episode ends, and turns a success into a ``Decision``: the task whose
pickup was reached, with the path as waypoints. A failed rollout falls back to
STD and is counted.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core import Decision, DispatchRequest
from warehouse_marl.rl.greedy import EnvCache  # TODO(arch): EnvCache belongs with the env

__all__ = ["EnvCache", "RolloutDispatch", "task_at_agent"]


def task_at_agent(request: DispatchRequest) -> int | None:
    """The task whose pickup the requesting AMR stands on (no rollout needed), or ``None``."""
    here = int(request.cells[request.amr])
    hits = np.flatnonzero(request.tasks.pickup_cells == here)
    return int(request.tasks.ids[hits[0]]) if len(hits) else None


class RolloutDispatch:
    """Base of the dispatchers that answer a request by a dispatching-agent rollout.

    Subclasses implement :meth:`drive`.

    Attributes:
        fallbacks: Requests answered by STD because the rollout failed, this replication.
        decisions: Requests answered, this replication.
    """

    name = "rollout"

    def __init__(self):
        self.fallbacks = 0
        self.decisions = 0

    def reset(self, rng: np.random.Generator) -> None:
        """Start a replication: the counters go back to zero (the policy is deterministic)."""
        self.fallbacks = self.decisions = 0

    def drive(self, request: DispatchRequest) -> dict:
        """Roll the dispatching agent out from ``request``; the episode's final ``info``."""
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
        return int(request.tasks.ids[np.argmin(request.distances_to_pickups())])
