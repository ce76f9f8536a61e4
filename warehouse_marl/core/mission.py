"""The traffic-free mission model: plans, their makespan and a cheap lower bound.

Without traffic an AMR's timeline is deterministic. An AMR free at time ``a``
that takes task ``j`` next reaches the pickup ``lead`` steps later, delivers
``service[j]`` steps after that and is free again at the drop-off. The
makespan of a plan (an ordered task list per AMR) is the time of its last
delivery. Traffic (holds, detours) only adds time, so the least traffic-free
makespan over all plans is a lower bound on any dispatcher's makespan in the
simulator.

Everything here works on integer time matrices, a :class:`Mission`;
:func:`mission_at` computes them for a live :class:`DispatchRequest` (the
mission still ahead from that request, from the map's distances, the speed,
the handling times and each AMR's timers).

- :func:`makespan_of` evaluates a plan; :func:`greedy_plan` is a quick
  list-scheduling plan; :func:`work_bound` is a cheap valid lower bound.
- The exact optimum is :func:`warehouse_marl.core.mission_solver.solve`.

Example:
    >>> import numpy as np
    >>> mission = Mission(avail=np.array([0, 5]), lead=np.array([[3, 9], [9, 2]]),
    ...                   between=np.array([[0, 4], [4, 0]]), service=np.array([40, 35]))
    >>> makespan_of(mission, ((0,), (1,))), makespan_of(mission, ((0, 1), ()))
    (43, 82)
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from warehouse_marl.core.free_times import free_times
from warehouse_marl.core.request import DispatchRequest
from warehouse_marl.core.types import AmrState

MAX_STEPS = 2**40
"""The largest time value a :class:`Mission` accepts; it keeps every sum far inside int64."""


@dataclass(frozen=True, eq=False)
class Mission:
    """A traffic-free mission: who is free when, and what each task costs (all integer time steps).

    The arrays are stored as read-only int64 copies. The diagonal of ``between``
    is never used and is stored as zeros. Equality is identity (the fields are
    arrays).

    Attributes:
        avail: ``(num_amrs,) int64`` time each AMR is free to take its first task.
        lead: ``(num_amrs, num_tasks) int64`` steps from AMR ``k``'s free
            position to task ``j``'s pickup.
        between: ``(num_tasks, num_tasks) int64`` steps from task ``i``'s
            drop-off to task ``j``'s pickup.
        service: ``(num_tasks,) int64`` pickup arrival to delivery (load,
            carry, unload).
        floor: The makespan can't be below this (deliveries already made,
            tasks in progress).
    """

    avail: np.ndarray  # (num_amrs,) int64
    lead: np.ndarray  # (num_amrs, num_tasks) int64
    between: np.ndarray  # (num_tasks, num_tasks) int64, diagonal unused
    service: np.ndarray  # (num_tasks,) int64
    floor: int = 0

    def __post_init__(self) -> None:
        avail = _steps_array("avail", self.avail, ndim=1)
        num_amrs = len(avail)
        if num_amrs < 1:
            raise ValueError("Mission.avail must list at least one AMR, got shape (0,)")
        lead = _steps_array("lead", self.lead, ndim=2)
        if lead.shape[0] != num_amrs:
            raise ValueError(f"Mission.lead must have shape (num_amrs, num_tasks) = ({num_amrs}, n), "
                             f"got {lead.shape}")
        num_tasks = lead.shape[1]
        service = _steps_array("service", self.service, ndim=1)
        if service.shape != (num_tasks,):
            raise ValueError(f"Mission.service must have shape (num_tasks,) = ({num_tasks},), got {service.shape}")
        between = np.array(self.between)  # a copy: its diagonal is zeroed below
        if between.shape != (num_tasks, num_tasks):
            raise ValueError(f"Mission.between must have shape (num_tasks, num_tasks) = ({num_tasks}, {num_tasks}), "
                             f"got {between.shape}")
        np.fill_diagonal(between, 0)
        between = _steps_array("between", between, ndim=2)
        if isinstance(self.floor, (bool, np.bool_)):
            raise ValueError(f"Mission.floor must be an integer, got {self.floor!r}")
        try:
            floor = operator.index(self.floor)
        except TypeError:
            raise ValueError(f"Mission.floor must be an integer, got {self.floor!r}") from None
        if not 0 <= floor <= MAX_STEPS:
            raise ValueError(f"Mission.floor must be in [0, 2**40], got {floor}")
        for name, value in (("avail", avail), ("lead", lead), ("between", between), ("service", service)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "floor", floor)

    @property
    def num_amrs(self) -> int:
        """Fleet size ``m``."""
        return len(self.avail)

    @property
    def num_tasks(self) -> int:
        """Number of tasks ``n``."""
        return len(self.service)


def _steps_array(name: str, value, ndim: int) -> np.ndarray:
    """``value`` as a fresh int64 array of time steps, checked (``ValueError`` naming ``Mission.<name>``)."""
    array = np.asarray(value)
    if array.ndim != ndim:
        raise ValueError(f"Mission.{name} must be {ndim}-D, got shape {array.shape}")
    if array.size == 0:
        return np.zeros(array.shape, dtype=np.int64)
    if not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"Mission.{name} must hold integers (time steps), got dtype {array.dtype}")
    if array.min() < 0:
        raise ValueError(f"Mission.{name} must be non-negative, got a minimum of {array.min()}")
    if array.max() > MAX_STEPS:
        raise ValueError(f"Mission.{name} must be at most 2**40, got a maximum of {array.max()}")
    return array.astype(np.int64)  # always a copy


@dataclass(frozen=True)
class Solution:
    """What :func:`~warehouse_marl.core.mission_solver.solve` found.

    Attributes:
        makespan: Makespan of ``plan``: the optimal traffic-free makespan when
            ``optimal``, else the best found in the time limit.
        bound: A proven lower bound on the optimum (``== makespan`` when ``optimal``).
        plan: Per AMR, the ordered task ids achieving ``makespan``.
        optimal: Whether ``makespan`` is proven optimal.
        seconds: Wall time spent.
    """

    makespan: int
    bound: int
    plan: tuple[tuple[int, ...], ...]
    optimal: bool
    seconds: float


def makespan_of(mission: Mission, plan: Sequence[Sequence[int]]) -> int:
    """Makespan of a plan: the time of its last delivery, and at least ``mission.floor``.

    An AMR with no task contributes nothing.

    Args:
        mission: The mission.
        plan: ``plan[k]`` is the ordered task ids of AMR ``k``; every task
            appears exactly once overall.

    Returns:
        ``max(floor, max over AMRs with a task of their last delivery)``.

    Raises:
        ValueError: If the plan does not have one entry per AMR, names a task
            that does not exist, or does not hold every task exactly once.
    """
    plan = _checked_plan(mission, plan)
    makespan = mission.floor
    for amr, tasks in enumerate(plan):
        if tasks:
            end = int(mission.avail[amr] + mission.lead[amr, tasks[0]] + mission.service[tasks[0]])
            for prev, task in zip(tasks, tasks[1:]):
                end += int(mission.between[prev, task] + mission.service[task])
            makespan = max(makespan, end)
    return makespan


def _checked_plan(mission: Mission, plan: Sequence[Sequence[int]]) -> tuple[tuple[int, ...], ...]:
    """``plan`` as a tuple of tuples of ints, after checking it is a plan of ``mission``."""
    if isinstance(plan, (str, bytes)) or not isinstance(plan, (Sequence, np.ndarray)):
        raise ValueError(f"plan must be a sequence of task sequences, got {type(plan).__name__}")
    if len(plan) != mission.num_amrs:
        raise ValueError(f"plan must have one entry per AMR ({mission.num_amrs}), got {len(plan)}")
    seen = np.zeros(mission.num_tasks, dtype=bool)
    checked = []
    for amr, tasks in enumerate(plan):
        ids = []
        for task in tasks:
            try:
                if isinstance(task, (bool, np.bool_)):
                    raise TypeError
                task = operator.index(task)
            except TypeError:
                raise ValueError(f"plan[{amr}] holds {task!r}, not a task id") from None
            if not 0 <= task < mission.num_tasks:
                raise ValueError(f"plan[{amr}] names task {task}; task ids are 0 .. {mission.num_tasks - 1}")
            if seen[task]:
                raise ValueError(f"plan assigns task {task} more than once")
            seen[task] = True
            ids.append(task)
        checked.append(tuple(ids))
    if not seen.all():
        raise ValueError(f"plan leaves out tasks {np.flatnonzero(~seen).tolist()}")
    return tuple(checked)


def greedy_plan(mission: Mission) -> tuple[tuple[int, ...], ...]:
    """A quick plan by list scheduling: repeatedly give the AMR that would deliver it earliest its next task.

    At each of the ``n`` rounds, among every unassigned task and every AMR
    (appending the task to its list), the pair with the earliest delivery wins
    (ties: the lowest AMR, then the lowest task). Used as the upper bound of
    :func:`~warehouse_marl.core.mission_solver.solve`.
    """
    num_amrs, num_tasks = mission.num_amrs, mission.num_tasks
    free = mission.avail.copy()  # (num_amrs,) when each AMR is next free
    last = np.full(num_amrs, -1)  # (num_amrs,) its last task, -1 before its first
    is_done = np.zeros(num_tasks, dtype=bool)
    plan: list[list[int]] = [[] for _ in range(num_amrs)]
    for _ in range(num_tasks):
        travel = np.where((last < 0)[:, None], mission.lead, mission.between[np.maximum(last, 0)])
        delivery = free[:, None] + travel + mission.service[None, :]  # (num_amrs, num_tasks)
        delivery[:, is_done] = np.iinfo(np.int64).max
        amr, task = np.unravel_index(np.argmin(delivery), delivery.shape)
        plan[amr].append(int(task))
        free[amr], last[amr], is_done[task] = delivery[amr, task], task, True
    return tuple(tuple(tasks) for tasks in plan)


def work_bound(mission: Mission) -> int:
    """A cheap valid lower bound on the optimal makespan: the largest of three.

    (a) ``floor``, by definition.

    (b) The latest of the tasks' earliest possible deliveries. Task ``j``,
    done by AMR ``k`` after some chain of other tasks, is delivered no earlier
    than ``avail[k] + lead[k, j] + service[j]`` when the matrices obey the
    triangle inequality (a detour through other tasks is never shorter). To
    stay valid for any matrices, the earliest delivery is computed as a
    shortest path over chains of tasks (Bellman-Ford over walks, which include
    every real chain); with the triangle inequality this equals the formula.

    (c) Load balance. In any plan each task has a distinct predecessor: an
    AMR's start (each used at most once) or another task's drop-off (each used
    at most once). So the plan's total empty travel is at least ``W_min``, the
    cost of a minimum-cost assignment of predecessors to tasks (Hungarian
    algorithm). An AMR that is used finishes at ``avail[k]`` plus the empty
    travel and service of its tasks; if ``u`` AMRs are used, their finishing
    times sum to at least ``T_work + (the u smallest avail)``, with ``T_work =
    W_min + sum(service)``, and the makespan is at least their mean. As ``u``
    is not known, the bound is the least over ``u = 1 .. min(m, n)`` of
    ``ceil((T_work + sum of the u smallest avail) / u)``.
    """
    num_amrs, num_tasks = mission.num_amrs, mission.num_tasks
    if num_tasks == 0:
        return mission.floor
    earliest = _earliest_deliveries(mission)  # (num_amrs, num_tasks)
    latest_task = int(earliest.min(axis=0).max())

    cost = np.empty((num_tasks, num_amrs + num_tasks), dtype=np.int64)  # task j's predecessor options
    cost[:, :num_amrs] = mission.lead.T
    cost[:, num_amrs:] = mission.between.T
    forbidden = (num_tasks + 1) * (int(cost.max()) + 1)  # dearer than any whole assignment without it
    cost[np.arange(num_tasks), num_amrs + np.arange(num_tasks)] = forbidden  # a task can't precede itself
    choice = _min_cost_assignment(cost)
    empty_travel = int(cost[np.arange(num_tasks), choice].sum())
    total_work = empty_travel + int(mission.service.sum())
    starts = np.cumsum(np.sort(mission.avail))
    balance = min(-(-(total_work + int(starts[u - 1])) // u) for u in range(1, min(num_amrs, num_tasks) + 1))
    return max(mission.floor, latest_task, balance)


def _earliest_deliveries(mission: Mission) -> np.ndarray:
    """``(num_amrs, num_tasks)`` the earliest time AMR ``k`` could deliver task ``j``, over any chain before it."""
    earliest = mission.avail[:, None] + mission.lead + mission.service[None, :]
    step = mission.between + mission.service[None, :]  # free at i's drop-off -> free at j's drop-off
    np.fill_diagonal(step, np.iinfo(np.int64).max // 4)
    for _ in range(mission.num_tasks - 1):  # Bellman-Ford: a chain has at most n - 1 hops
        relaxed = np.minimum(earliest, (earliest[:, :, None] + step[None, :, :]).min(axis=1))
        if np.array_equal(relaxed, earliest):
            break
        earliest = relaxed
    return earliest


def _min_cost_assignment(cost: np.ndarray) -> np.ndarray:
    """The column of each row in a least-cost assignment of rows to distinct columns.

    The Hungarian algorithm with potentials, O(rows^2 * columns): rows join
    one at a time, each along a shortest augmenting path in reduced costs.

    Args:
        cost: ``(rows, columns) int64`` with ``rows <= columns``.

    Returns:
        ``(rows,) int64`` column indices.
    """
    num_rows, num_cols = cost.shape
    big = np.iinfo(np.int64).max // 4
    a = np.zeros((num_rows + 1, num_cols + 1), dtype=np.int64)  # row 0 and column 0 are dummies
    a[1:, 1:] = cost
    row_pot = np.zeros(num_rows + 1, dtype=np.int64)
    col_pot = np.zeros(num_cols + 1, dtype=np.int64)
    owner = np.zeros(num_cols + 1, dtype=np.int64)  # row (1-based) holding each column, 0 for none
    for row in range(1, num_rows + 1):
        owner[0] = row  # the new row starts at the dummy column
        col = 0
        slack = np.full(num_cols + 1, big, dtype=np.int64)  # least reduced cost into each column so far
        came_from = np.zeros(num_cols + 1, dtype=np.int64)
        is_used = np.zeros(num_cols + 1, dtype=bool)
        while owner[col] != 0:  # owner[0] is the new row, so the first pass always runs
            is_used[col] = True
            at = owner[col]
            reduced = a[at] - row_pot[at] - col_pot
            is_free = ~is_used
            better = is_free & (reduced < slack)
            slack[better] = reduced[better]
            came_from[better] = col
            candidates = np.where(is_free, slack, big)
            nxt = int(np.argmin(candidates))
            delta = candidates[nxt]
            row_pot[owner[is_used]] += delta
            col_pot[is_used] -= delta
            slack[is_free] -= delta
            col = nxt
        while col:  # flip the augmenting path
            prev = came_from[col]
            owner[col] = owner[prev]
            col = prev
    choice = np.empty(num_rows, dtype=np.int64)
    held = np.flatnonzero(owner[1:])
    choice[owner[1:][held] - 1] = held
    return choice


def mission_at(request: DispatchRequest) -> tuple[Mission, np.ndarray, np.ndarray]:
    """The traffic-free mission still ahead at a dispatch request.

    Every AMR that is not parked is a mission AMR, free at
    :attr:`FreeTimes.boundary <warehouse_marl.core.free_times.FreeTimes.boundary>`
    where :func:`~warehouse_marl.core.free_times.free_times` puts it. An idle
    one is free at the request's time where it stands; in a traffic hold, its
    first leg starts when the hold ends. A busy one first finishes its current
    task along its committed route (the rest of its hold and route, its
    loading, carry and unloading, each leg from a step boundary); it is then
    free at that task's drop-off, and that delivery time enters ``floor`` (as
    do the deliveries already made). Every unassigned task is a mission task:
    ``lead`` and ``between`` are ``ceil(grid steps / speed)`` to its pickup,
    ``service`` is ``load_steps + ceil(grid steps pickup -> drop-off / speed) +
    unload_steps``.

    Why the optimum of this mission bounds the simulator's makespan from below
    (for every policy, from this request on): in the simulator an AMR moves at
    most ``speed`` cells a step along a route at least as long as the shortest
    one, starts each leg at a boundary and starts handling at the boundary after
    it arrives, so a leg of ``d`` grid steps takes at least ``ceil(d / speed)``
    steps; handling takes exactly ``load_steps`` and ``unload_steps``; an AMR
    asks again at the boundary of its delivery. Traffic holds and detours only
    add time. So the tasks each AMR ends up doing, in the order it does them,
    form a plan of this mission whose traffic-free makespan is at most the
    realised one, and the optimum is at most that.

    Returns:
        ``(mission, amrs, task_ids)``: mission AMR ``k`` is the simulation's AMR
        ``amrs[k]``; mission task ``j`` is task ``task_ids[j]``.

    Raises:
        ValueError: The request does not carry the simulation state (not made by ``Simulation``).
    """
    free = free_times(request)
    config, table, tasks, t = request.config, request.route_table, request.all_tasks, int(request.time)
    speed = config.speed_cells

    def steps(cells):
        return -(-np.asarray(cells, dtype=np.int64) // speed)

    def dist(goals, sources):  # grid steps from each source cell to each goal cell (a shelf or dock)
        return table.distances(goals, sources).astype(np.int64)

    service = config.load_steps + steps(dist(tasks.dropoff_cells, tasks.pickup_cells)) + config.unload_steps
    amrs = np.flatnonzero(request.states != AmrState.PARKED)
    avail, where, busy = free.boundary[amrs], free.cells[amrs], free.busy[amrs]
    floor = max(int(request.delivery_times.max(initial=0)), int(avail[busy].max(initial=0)))
    # An idle AMR in a hold moves after it (its handling, standing on a pickup, would not wait); a busy one is
    # free at its drop-off once its delivery is done, with no hold known then.
    held = np.where(busy, 0, np.maximum(request.hold_until[amrs].astype(np.int64) - t, 0))
    ids = np.flatnonzero(request.assigned < 0)
    pickups, dropoffs = tasks.pickup_cells[ids], tasks.dropoff_cells[ids]
    lead = steps(dist(pickups[None, :], where[:, None]))  # (m, n)
    lead = np.where(lead > 0, lead + held[:, None], 0)
    between = steps(dist(pickups[None, :], dropoffs[:, None]))  # (n, n)
    mission = Mission(avail=avail, lead=lead.reshape(len(amrs), len(ids)),
                      between=between.reshape(len(ids), len(ids)), service=service[ids].astype(np.int64), floor=floor)
    return mission, amrs.astype(np.int64), ids.astype(np.int64)
