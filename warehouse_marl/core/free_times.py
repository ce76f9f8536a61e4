"""When and where each AMR of a dispatch request is next free: the rest of its current task, traffic-free.

An AMR on a task asks for its next one at the boundary of its delivery, at its task's drop-off. What is left
of the task until then is a fixed sequence of phases: a wait (the rest of a traffic hold, or of the loading),
the rest of its route, the loading (before the pickup), the carry (if it has not started) and the unloading.
:func:`free_times` reads those phases off a :class:`~warehouse_marl.core.request.DispatchRequest` once, and
:class:`FreeTimes` times them two ways:

* :attr:`FreeTimes.boundary`: as the simulation does without traffic. Each leg starts at a step boundary and
  takes ``ceil(cells / speed)`` steps; handling starts at the boundary after the arrival. This is the time at
  which the AMR asks again if no new hold delays it (tested against the simulation), and the time
  :func:`~warehouse_marl.core.mission.mission_at` gives the mission's ``avail``.
* :attr:`FreeTimes.steps`: the same phases back to back with motion in fractions of a step (``cells /
  speed``), relative to the request. The candidate features of
  :class:`~warehouse_marl.envs.candidates.CandidateEncoder` use it (the learned dispatcher was trained on it).

They differ by the legs' rounding alone: ``boundary - time - steps`` is ``ceil(c / speed) - c / speed``
summed over the (at most two) legs ``c``, in ``[0, 2)``, and 0 where every leg is a whole number of steps.
A hold stops motion only: it delays an AMR that still has a leg to go, not its handling. Idle and parked AMRs
are free now where they stand (an idle AMR's hold, before its first move, is not part of its free time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warehouse_marl.core.request import DispatchRequest
from warehouse_marl.core.types import AmrState


@dataclass(frozen=True, eq=False)
class FreeTimes:
    """The rest of every AMR's current task at a dispatch request, as phases, and when and where it ends.

    Every array is ``(num_amrs,) int64`` and 0 for an AMR that is not :attr:`busy`. Equality is identity.

    Attributes:
        time: The request's boundary time.
        speed: Cells an AMR moves per step (``SimConfig.speed_cells``).
        busy: ``(num_amrs,) bool`` on a task (neither idle nor parked).
        cells: Flat cell where each AMR is free: its task's drop-off, or where it stands.
        wait: Steps before its next leg (or, unloading, before it is free): the rest of its hold when it
            still has to move, of its loading (the carry starts when both end), of its unloading.
        route: Grid steps of its current route still ahead (to the pickup, or carrying to the drop-off).
        load: Loading steps after the route (``load_steps`` on the way to the pickup).
        carry: Grid steps from the pickup to the drop-off, when the carry has not started.
        unload: Unloading steps still to start (``unload_steps`` unless unloading).
    """

    time: int
    speed: int
    busy: np.ndarray
    cells: np.ndarray
    wait: np.ndarray
    route: np.ndarray
    load: np.ndarray
    carry: np.ndarray
    unload: np.ndarray

    @property
    def steps(self) -> np.ndarray:
        """``(num_amrs,) float64`` steps from the request until each AMR is free, motion in fractions of a step.

        The phases back to back, each leg ``cells / speed`` steps (0 for an AMR not busy).
        """
        speed = float(self.speed)
        return self.route / speed + self.wait + self.load + self.carry / speed + self.unload

    @property
    def boundary(self) -> np.ndarray:
        """``(num_amrs,) int64`` the boundary time at which each AMR is free, traffic-free, as the simulation times it.

        Each leg starts at a step boundary and takes ``ceil(cells / speed)`` steps (:attr:`time` for an AMR not busy).
        """
        def whole(cells):
            return -(-cells // self.speed)

        return self.time + self.wait + whole(self.route) + self.load + whole(self.carry) + self.unload


def free_times(request: DispatchRequest) -> FreeTimes:
    """When and where each AMR of ``request`` is next free (module docstring).

    Args:
        request: A dispatch request made by ``Simulation`` (it carries the config, the timers and every task).

    Returns:
        The :class:`FreeTimes`.

    Raises:
        ValueError: The request does not carry the simulation state (one built by hand).
    """
    if (request.config is None or request.all_tasks is None or request.task_of is None
            or request.hold_until is None or request.handling_until is None):
        raise ValueError("this DispatchRequest does not carry the simulation state (config, task_of, timers, "
                         "all_tasks): not made by Simulation")
    config, tasks, t = request.config, request.all_tasks, int(request.time)
    states = request.states.astype(np.int64)
    task = request.task_of.astype(np.int64)
    busy = (task >= 0) & (states != AmrState.IDLE) & (states != AmrState.PARKED)
    to_pickup, loading = busy & (states == AmrState.TO_PICKUP), busy & (states == AmrState.LOADING)
    carrying, unloading = busy & (states == AmrState.CARRYING), busy & (states == AmrState.UNLOADING)
    hold = np.maximum(request.hold_until.astype(np.int64) - t, 0)
    handling = np.maximum(request.handling_until.astype(np.int64) - t, 0)
    of = np.where(busy, task, 0)
    pickups, drops = tasks.pickup_cells[of].astype(np.int64), tasks.dropoff_cells[of].astype(np.int64)
    carry = np.zeros(len(states), np.int64)
    if (to_pickup | loading).any():
        carry = np.where(to_pickup | loading, request.route_table.distances(drops, pickups), 0).astype(np.int64)
    route = np.array([len(r) for r in request.routes], np.int64)
    route = np.where(to_pickup | carrying, route, 0)
    # A hold stops motion only: it delays an AMR that still has a leg to go, not its handling.
    before_route = np.where(route > 0, hold, 0)
    before_carry = np.where(carry > 0, np.maximum(handling, hold), handling)  # the carry starts when both end
    wait = np.select([to_pickup | carrying, loading, unloading], [before_route, before_carry, handling], 0)
    wait = wait.astype(np.int64)
    load = np.where(to_pickup, int(config.load_steps), 0).astype(np.int64)
    unload = np.where(to_pickup | loading | carrying, int(config.unload_steps), 0).astype(np.int64)
    cells = np.where(busy, drops, request.cells.astype(np.int64))
    for value in (busy, cells, wait, route, load, carry, unload):
        value.setflags(write=False)
    return FreeTimes(time=t, speed=int(config.speed_cells), busy=busy, cells=cells, wait=wait, route=route,
                     load=load, carry=carry, unload=unload)


__all__ = ["FreeTimes", "free_times"]
