"""The simulation's data types: AMR and task states, decisions, task sets, metrics.

Shared by both engines (the Python event loop in :mod:`.sim` and the compiled kernel in :mod:`.std_kernel`,
which takes its state codes from here, and its contact modes from :data:`~.config.CONTACT_MODES`) and by every
layer above the core.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence, Sized
from dataclasses import dataclass
from itertools import islice
from typing import TYPE_CHECKING

import numpy as np

from warehouse_marl.core.config import is_integral
from warehouse_marl.core.grid import WarehouseMap

if TYPE_CHECKING:
    from warehouse_marl.core.measures import LifelongMeasures


class AmrState(enum.IntEnum):
    """What an AMR is doing. A traffic hold is separate (``held``)."""

    IDLE = 0  # asking for a dispatch (only at a boundary)
    TO_PICKUP = 1
    LOADING = 2
    CARRYING = 3
    UNLOADING = 4
    PARKED = 5  # no unassigned task was visible when it asked (it asks again when one is)
    BROKEN = 6  # stopped by a breakdown or a delay (a parked AMR to the traffic rules)


class TaskKind(enum.IntEnum):
    """What a task moves where."""

    RETRIEVAL = 0  # shelf -> dock
    STORAGE = 1  # dock -> shelf


TRAVELLING_STATES = (AmrState.TO_PICKUP, AmrState.CARRYING)
HANDLING_STATES = (AmrState.LOADING, AmrState.UNLOADING)
STOPPED_STATES = (AmrState.PARKED, AmrState.BROKEN)
"""States the traffic rules treat as a parked AMR (``TrafficRules.parked_contacts``)."""


MAX_WAYPOINTS = 4096
"""The most waypoints one :class:`Decision` may give; a decision with more is refused (:class:`InvalidDecision`).

Far above any real route: a route given cell by cell on the largest shipped map (W500, 500 x 500) is at most its
diameter, about 1,000 cells, and on S1 and S2 (110 x 110) a few hundred. The cap keeps a choice's size (what the
harness reads from a policy's worker, what the engines route through) bounded."""


class InvalidDecision(ValueError):
    """A policy returned something that is not a valid dispatch decision."""


@dataclass(frozen=True)
class Decision:
    """A dispatch choice: a task id and, optionally, waypoints to the pickup.

    Attributes:
        task: Id of an unassigned task.
        waypoints: ``(row, col)`` cells visited in order on the way to the
            pickup. Consecutive 4-neighbours are stepped directly; other legs
            take the shortest route. ``None``: the shortest route. At most
            :data:`MAX_WAYPOINTS`.
    """

    task: int
    waypoints: Sequence[tuple[int, int]] | None = None


@dataclass(frozen=True)
class TaskSet:
    """Tasks as arrays (structure of arrays), sorted by id."""

    ids: np.ndarray  # (M,) int32
    kinds: np.ndarray  # (M,) int8 TaskKind
    pickup_cells: np.ndarray  # (M,) int32 flat cells
    dropoff_cells: np.ndarray  # (M,) int32 flat cells
    pickups: np.ndarray  # (M, 2) int32 (row, col)
    dropoffs: np.ndarray  # (M, 2) int32 (row, col)

    def __len__(self) -> int:
        return len(self.ids)


def frozen(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only (it must own its data or be a view of a read-only array)."""
    array.setflags(write=False)
    return array


def frozen_tasks(tasks: TaskSet) -> TaskSet:
    """Read-only copies of a task set's arrays."""
    return TaskSet(*(frozen(np.array(a)) for a in (tasks.ids, tasks.kinds, tasks.pickup_cells,
                                                     tasks.dropoff_cells, tasks.pickups, tasks.dropoffs)))


@dataclass(frozen=True)
class Metrics:
    """The outcome of a replication.

    Attributes:
        makespan: Time the last task was delivered (the cap if truncated).
        mft: Mean flow time: mean over delivered tasks of delivery minus release time.
        distance: Total ft moved by all AMRs.
        traffic: Traffic events counted (in ``TrafficRules.event_unit``).
        contacts: Pair contacts counted (equals ``traffic`` when the unit is ``"pair"``).
        truncated: Whether the replication hit ``max_steps`` before finishing.
        delivered: Tasks delivered.
        amr_distance: ``(num_amrs,)`` ft moved per AMR.
        amr_hold_steps: ``(num_amrs,)`` time steps each AMR spent in traffic holds.
        amr_idle_steps: ``(num_amrs,)`` time steps each AMR spent parked before the end.
        delivery_times: ``(num_tasks,)`` delivery time per task, -1 if not delivered.
        lifelong: A lifelong replication's measures (:class:`~warehouse_marl.core.measures.LifelongMeasures`),
            ``None`` for a batch one.
    """

    makespan: int
    mft: float
    distance: int
    traffic: int
    contacts: int
    truncated: bool
    delivered: int
    amr_distance: np.ndarray
    amr_hold_steps: np.ndarray
    amr_idle_steps: np.ndarray
    delivery_times: np.ndarray
    lifelong: LifelongMeasures | None = None

    def summary(self) -> dict[str, int | float]:
        """The paper's four measures as plain numbers (``mft`` is NaN if nothing was delivered), and a lifelong
        replication's measures after them."""
        out = {
            "traffic": int(self.traffic),
            "distance": int(self.distance),
            "makespan": int(self.makespan),
            "mft": float(self.mft),
        }
        if self.lifelong is not None:
            out.update(self.lifelong.summary())
        return out


def replication_metrics(delivery_time: np.ndarray, num_delivered: int, time: int, moved, held_steps, parked_at,
                        traffic: int, contacts: int, truncated: bool, *, idle_before=None, release=None,
                        lifelong: LifelongMeasures | None = None) -> Metrics:
    """:class:`Metrics` from a replication's state now (``moved``, ``held_steps``, ``parked_at``,
    ``idle_before`` (steps parked in earlier spells): per AMR; ``release``: per task, its arrival; batch: 0)."""
    done = delivery_time >= 0
    delivered = delivery_time[done]
    makespan = int(delivered.max()) if num_delivered == len(delivery_time) and lifelong is None else time
    idle = np.array([max(makespan - p, 0) if p >= 0 else 0 for p in parked_at], np.int64)
    if idle_before is not None:
        idle += np.asarray(idle_before, np.int64)
    flow = delivered if release is None else delivered - release[done]
    return Metrics(
        makespan=makespan,
        mft=float(flow.mean()) if len(flow) else float("nan"),
        distance=int(sum(moved)),
        traffic=int(traffic),
        contacts=int(contacts),
        truncated=bool(truncated),
        delivered=int(num_delivered),
        amr_distance=np.array(moved, dtype=np.int64),
        amr_hold_steps=np.array(held_steps, dtype=np.int64),
        amr_idle_steps=idle,
        delivery_times=delivery_time.copy(),
        lifelong=lifelong,
    )



def validate_decision(decision, assigned: np.ndarray, wmap: WarehouseMap, where: str,
                      max_visible: int | None = None) -> tuple[int, list[int]]:
    """A policy's choice checked against the replication: ``(task id, waypoint cells)``; both engines use it.

    Args:
        decision: A task id or a :class:`Decision`.
        assigned: ``(num_tasks,)`` the AMR each revealed task went to, -1 if unassigned.
        wmap: The map (waypoints must be passable cells on it).
        where: The request's place in the replication, for the message (``"t=12, amr_1"``).
        max_visible: Only the first this many unassigned tasks may be chosen (``SimConfig.max_visible``).

    Raises:
        InvalidDecision: Not a visible unassigned task id, or waypoints that are not passable ``(row, col)``
            cells.
    """
    waypoints = None
    if isinstance(decision, Decision):
        task, waypoints = decision.task, decision.waypoints
    else:
        task = decision
    if isinstance(task, (bool, np.bool_)) or not isinstance(task, (int, np.integer)):
        raise InvalidDecision(f"{where}: expected a task id (int) or Decision, got {decision!r}")
    task = int(task)
    if not 0 <= task < len(assigned) or assigned[task] >= 0 or (
            max_visible is not None and (assigned[:task] < 0).sum() >= max_visible):
        unassigned = np.flatnonzero(assigned < 0)[:max_visible].tolist()
        what = "unassigned (unassigned" if max_visible is None else "a visible unassigned task (visible"
        raise InvalidDecision(f"{where}: task {task} is not {what}: {unassigned})")
    cells = []
    if waypoints is not None:
        height, width = wmap.shape
        if isinstance(waypoints, (str, bytes)):
            raise InvalidDecision(f"{where}: waypoints must be a sequence of (row, col), got {waypoints!r}")
        count = len(waypoints) if isinstance(waypoints, Sized) else None  # the cap first, before any iteration
        if count is not None and count > MAX_WAYPOINTS:
            raise InvalidDecision(f"{where}: a Decision with {count} waypoints; at most {MAX_WAYPOINTS} are "
                                  "allowed per decision")
        try:
            points = [tuple(p) for p in islice(waypoints, MAX_WAYPOINTS + 1)]
        except TypeError:
            raise InvalidDecision(f"{where}: waypoints must be a sequence of (row, col), got {waypoints!r}")
        if len(points) > MAX_WAYPOINTS:
            raise InvalidDecision(f"{where}: a Decision with more than {MAX_WAYPOINTS} waypoints; at most "
                                  f"{MAX_WAYPOINTS} are allowed per decision")
        for p in points:
            ok = len(p) == 2 and all(is_integral(v) for v in p)
            if not ok or not (0 <= p[0] < height and 0 <= p[1] < width):
                raise InvalidDecision(f"{where}: waypoint {p!r} is not a (row, col) inside the map")
            cell = wmap.cell(int(p[0]), int(p[1]))
            if not wmap.passable[cell]:
                raise InvalidDecision(f"{where}: waypoint {p!r} is an obstacle")
            cells.append(cell)
    return task, cells
