"""Rule-based dispatchers: the paper's STD baseline and a random one."""

from __future__ import annotations

import numpy as np

from warehouse_marl.core import DispatchRequest, std_task


class ShortestTravelDistance:
    """STD: the unassigned task whose pickup is the fewest grid steps away.

    Distance is the shortest 4-connected route from the requesting AMR's cell
    to the task's pickup; ties go to the lowest task id
    (:func:`~warehouse_marl.core.sim.std_task`, the rule's one definition). One
    array lookup in the map's precomputed distance fields.
    """

    name = "std"

    def __call__(self, request: DispatchRequest) -> int:
        return std_task(request)


class RandomDispatch:
    """A uniformly random unassigned task, from the replication's policy stream."""

    name = "random"

    def __init__(self) -> None:
        self._rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        """Use ``rng`` (the replication's policy stream) for the choices that follow."""
        self._rng = rng

    def __call__(self, request: DispatchRequest) -> int:
        return int(request.tasks.ids[self._rng.integers(len(request.tasks))])
