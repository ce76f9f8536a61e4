"""What a policy sees when an AMR asks for a task (:class:`DispatchRequest`), and STD, the paper's rule on it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.routing import RouteTable
from warehouse_marl.core.types import TaskSet

_simulation_from: Callable | None = None  # Simulation._from_request, once bound


def bind_simulation(build: Callable) -> None:
    """Give :meth:`DispatchRequest.fork` the event loop's constructor (:mod:`warehouse_marl.core.sim` calls this
    when it is imported: it imports this module, so this module cannot import it back)."""
    global _simulation_from
    _simulation_from = build


PENDING = object()
"""A simulation's request slot while a request is pending but not built yet (built when read: ``run_std`` and
the compiled engine never build the ones nobody reads)."""

@dataclass(frozen=True)
class DispatchRequest:
    """Everything a policy sees when an AMR asks for a task.

    A request from :class:`Simulation` is a complete, read-only snapshot of the
    replication at that boundary: :meth:`fork` rebuilds from it alone a
    simulation whose future is identical to the live one's, so a policy can
    look ahead (even in a process that holds no simulator). Every array is
    ``writeable=False``; writing into one raises ``ValueError``.

    Attributes:
        time: The boundary time of the request.
        amr: Index of the requesting AMR.
        positions: ``(num_amrs, 2) int32`` every AMR's ``(row, col)``.
        cells: ``(num_amrs,) int32`` the same as flat cells.
        states: ``(num_amrs,) int8`` :class:`AmrState` values.
        held: ``(num_amrs,) bool`` whether each AMR is in a traffic hold.
        routes: per AMR, the ``(L, 2) int32`` cells of its remaining route.
        tasks: The unassigned tasks (at least one).
        map: The map.
        route_table: Distances and shortest routes on the map.
        config: The replication's rules and fleet.
        seed: The replication seed (its policy stream seeds a fork's ``run``).
        hold_until: ``(num_amrs,) int64`` boundary at which each AMR's traffic
            hold ends (held while ``hold_until > time``).
        handling_until: ``(num_amrs,) int64`` boundary at which a loading or
            unloading AMR finishes (meaningful in those states only).
        task_of: ``(num_amrs,) int32`` the task each AMR carries out, -1 if none.
        parked_at: ``(num_amrs,) int64`` boundary at which each AMR parked, -1 if not parked.
        amr_distance: ``(num_amrs,) int64`` ft moved so far per AMR.
        amr_hold_steps: ``(num_amrs,) int64`` hold steps so far per AMR.
        all_tasks: Every task of the replication, by id.
        assigned: ``(num_tasks,) int32`` the AMR each task went to, -1 if unassigned.
        delivery_times: ``(num_tasks,) int64`` delivery time per task, -1 if not delivered yet.
        in_contact: ``(num_pairs,) bool`` pairs in contact now, in the order of
            ``np.triu_indices(num_amrs, 1)`` (a pair in contact is not counted again until it separates).
        queue: The AMRs asking at this boundary, in the order they are served (``queue[0] == amr``).
        traffic: Traffic events so far (in ``TrafficRules.event_unit``).
        contacts: Pair contacts so far.
        release_times: ``(num_tasks,) int64`` the boundary at which each task arrived (0 in a batch).
        dispatch_times: ``(num_tasks,) int64`` the boundary at which each task was dispatched, -1 if not yet.
        amr_idle_before: ``(num_amrs,) int64`` steps each AMR was parked in spells that ended.
        broken_until: ``(num_amrs,) int64`` for a stopped (``BROKEN``) AMR, the boundary its incident ends.
        resume_states: ``(num_amrs,) int64`` the :class:`AmrState` a stopped AMR goes back to.

    In a lifelong replication ``all_tasks`` and the per-task arrays hold the tasks revealed so far (ids ``0 ..
    len(all_tasks) - 1``, in arrival order) and ``tasks`` the visible unassigned ones (``SimConfig.max_visible``);
    nothing in a request tells of tasks not yet arrived or incidents not yet started.
    """

    time: int
    amr: int
    positions: np.ndarray
    cells: np.ndarray
    states: np.ndarray
    held: np.ndarray
    routes: tuple[np.ndarray, ...]
    tasks: TaskSet
    map: WarehouseMap
    route_table: RouteTable
    config: SimConfig | None = None
    seed: int = 0
    hold_until: np.ndarray | None = None
    handling_until: np.ndarray | None = None
    task_of: np.ndarray | None = None
    parked_at: np.ndarray | None = None
    amr_distance: np.ndarray | None = None
    amr_hold_steps: np.ndarray | None = None
    all_tasks: TaskSet | None = None
    assigned: np.ndarray | None = None
    delivery_times: np.ndarray | None = None
    in_contact: np.ndarray | None = None
    queue: tuple[int, ...] = ()
    traffic: int = 0
    contacts: int = 0
    release_times: np.ndarray | None = None
    dispatch_times: np.ndarray | None = None
    amr_idle_before: np.ndarray | None = None
    broken_until: np.ndarray | None = None
    resume_states: np.ndarray | None = None

    def distances_to_pickups(self) -> np.ndarray:
        """``(M,) int32`` grid steps from the requesting AMR to each task's pickup."""
        return self.route_table.distances(self.tasks.pickup_cells, int(self.cells[self.amr]))

    def fork(self):
        """A new :class:`~warehouse_marl.core.sim.Simulation` positioned at this request, built from it alone.

        Its future under any deterministic policy equals the live
        simulation's (the same metrics, and the same events from here on; the
        fork's :attr:`Simulation.events` starts empty). Dispatch a choice for
        its pending :attr:`Simulation.request` (this request) to go on.

        Raises:
            ValueError: The request does not carry the full state (one built by hand).
        """
        if _simulation_from is None:  # pragma: no cover  (importing warehouse_marl.core binds it)
            raise RuntimeError("DispatchRequest.fork needs warehouse_marl.core.sim imported")
        return _simulation_from(self)


def std_task(request: DispatchRequest) -> int:
    """STD, the paper's baseline rule: the unassigned task whose pickup is the fewest grid steps away.

    Distance is the shortest 4-connected route from the requesting AMR's cell to each pickup; ties go to the
    lowest task id. The one definition of the rule: the ``"std"`` policy and the look-ahead dispatchers'
    fallback call it; :meth:`Simulation.std_choice` is its request-free fast path (tested equal), which the
    envs' answer to an invalid action uses (and ``std_kernel.std_choice``, the compiled one).
    """
    return int(request.tasks.ids[np.argmin(request.distances_to_pickups())])

