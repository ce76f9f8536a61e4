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


class FirstComeFirstServed:
    """FCFS: the oldest visible unassigned task.

    Task ids are in arrival order, so the oldest is the lowest id (in a lifelong request the visible tasks are
    the oldest unassigned ones, oldest first). In a batch every task arrives at t = 0 and this is the lowest id.
    """

    name = "fcfs"

    def __call__(self, request: DispatchRequest) -> int:
        return int(request.tasks.ids.min())


DEFAULT_MAX_AGE = 500
"""``std-age``'s default age cap, in steps: on 60 training seeds of an S2A4-P85-like config, of the caps 150 to
1,000 the one with the lowest mean flow time and a worst seed within a step of STD's (a lower cap turns the rule
into FCFS on a loaded seed and its flow time climbs; ``python benchmarks/lifelong_rollout.py --tune``)."""


class AgeCappedSTD:
    """STD with an age cap (``std-age``, ours): the oldest visible task once it has waited more than ``max_age``
    steps since its arrival, else STD's nearest pickup.

    STD alone can leave a task whose pickup is out of the way waiting for a long time while nearer ones keep
    arriving; the cap bounds that wait (in a lifelong replication's flow time) at the price of some travel.
    The age is ``request.time - request.release_times[task]``; a request without release times (a batch on
    the compiled engine) counts every task as released at t = 0, as a batch's are.

    Args:
        max_age: The age cap in steps (an integer >= 0): a task older than this is served first.
        name: The policy's name in results.

    Raises:
        ValueError: ``max_age`` is not an integer >= 0.
    """

    def __init__(self, max_age: int = DEFAULT_MAX_AGE, name: str = "std-age"):
        if isinstance(max_age, bool) or not isinstance(max_age, (int, np.integer)) or max_age < 0:
            raise ValueError(f"std-age max_age must be an integer >= 0, got {max_age!r}")
        self.max_age = int(max_age)
        self.name = name

    def __call__(self, request: DispatchRequest) -> int:
        oldest = int(request.tasks.ids.min())
        release = 0 if request.release_times is None else int(request.release_times[oldest])
        if request.time - release > self.max_age:
            return oldest
        return std_task(request)
