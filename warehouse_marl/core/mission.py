"""The traffic-free mission model: its exact min-max optimum and a cheap lower bound.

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
- :func:`solve` finds the exact optimum by dynamic programming over task
  subsets: a Held-Karp table shared by all AMRs, then a binary search on the
  makespan in which each step decides, with zeta transforms and exact
  counting, whether the tasks can be split among the AMRs within it.

Example:
    >>> import numpy as np
    >>> mission = Mission(avail=np.array([0, 5]), lead=np.array([[3, 9], [9, 2]]),
    ...                   between=np.array([[0, 4], [4, 0]]), service=np.array([40, 35]))
    >>> solution = solve(mission)
    >>> solution.makespan, solution.plan, solution.optimal
    (43, ((0,), (1,)), True)
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from warehouse_marl.core.sim import AmrState, DispatchRequest

MAX_STEPS = 2**40
"""The largest time value a :class:`Mission` accepts; it keeps every sum far inside int64."""

MAX_SOLVE_TASKS = 22
"""The most tasks :func:`solve` takes: its table has ``2**n * n`` entries."""

MAX_FALLBACK_TASKS = 16
"""The most tasks :func:`solve` takes when the AMR costs are not monotone (see :func:`solve`)."""

# Pairwise coprime moduli for exact counting: 2**64 (uint64 wrap-around) and the largest primes below 2**31.
_PRIMES = (2147483647, 2147483629, 2147483587, 2147483579, 2147483563, 2147483549,
           2147483543, 2147483497, 2147483489, 2147483477, 2147483423, 2147483399)
_COUNT_CAPACITY = 2**64 * math.prod(_PRIMES)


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
    """What :func:`solve` found.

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
    (ties: the lowest AMR, then the lowest task). Used as :func:`solve`'s upper
    bound.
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


def solve(mission: Mission, time_limit: float | None = None) -> Solution:
    """The exact min-max optimum (least traffic-free makespan), by dynamic programming over task subsets.

    1. Held-Karp, shared by all AMRs: ``g[S, i]``, the least time to do every
       task of subset ``S``, starting with ``i``, from arriving at ``i``'s
       pickup. Stored per popcount layer, vectorised over each layer.
    2. Per AMR, ``r[k, S] = avail[k] + min over i in S of lead[k, i] +
       g[S, i]``, the time AMR ``k`` could finish ``S`` (0 for ``S`` empty: an
       unused AMR contributes nothing).
    3. A binary search on the makespan ``T`` between :func:`work_bound` and
       the greedy plan's makespan, over the values ``r`` takes there (the
       optimum is one of them). ``T`` is feasible when the tasks split into
       ``S_1 .. S_m`` with every ``r[k, S_k] <= T``.
    4. At the optimal ``T``, the split and each AMR's order are read back.

    The feasibility test (step 3) uses monotone costs: ``r[k, S - {i}] <=
    r[k, S]``, so each family ``F_k = {S : r[k, S] <= T}`` is closed under
    taking subsets, and a split exists iff the tasks are the union of one
    member of each family (drop from each member the tasks of earlier ones).
    Unions are counted with zeta transforms: the number of tuples ``(A_1 ..
    A_m)``, ``A_k in F_k``, whose union is all ``n`` tasks is ``sum over S of
    (-1)^(n - |S|) prod_k zeta(F_k)[S]``. It is at most ``(2^m - 1)^n``; it is
    computed exactly as residues modulo 2^64 and a few primes whose product
    exceeds that (it is zero iff every residue is).

    Matrices computed from shortest-path distances ``d`` (any metric: grid
    BFS distances, Manhattan), with ``lead = ceil(d(x_k, p_j) / v)``,
    ``between = ceil(d(q_i, p_j) / v)`` and ``service = load + ceil(d(p_j,
    q_j) / v) + unload``, have monotone costs: dropping task ``i`` from a
    sequence replaces a leg ``p -> i -> s`` by ``p -> s``, and ``ceil(d(q_p,
    p_s) / v) <= ceil(d(q_p, p_i) / v) + ceil(d(p_i, q_i) / v) + ceil(d(q_i,
    p_s) / v)`` by the triangle inequality and ``ceil(a + b + c) <= ceil(a) +
    ceil(b) + ceil(c)`` (likewise for a first task, from ``x_k``; a last task
    just goes). Any extra constant in ``lead`` (an AMR still finishing a task)
    keeps this. Monotonicity is checked, on the matrices (that triangle
    inequality) or failing that on ``r`` itself; if it fails the test falls
    back to counting disjoint splits directly (ranked subset convolution,
    about ``n`` times slower), for at most :data:`MAX_FALLBACK_TASKS` tasks.

    Args:
        mission: The mission (at most :data:`MAX_SOLVE_TASKS` tasks).
        time_limit: Seconds; checked between Held-Karp layers and between
            binary-search steps. When it runs out the best plan found so far
            is returned (the greedy plan, or the split at the smallest
            makespan proven feasible, which costs one more split to read
            back), with ``optimal=False`` unless its makespan meets the
            bound. The greedy plan is built before the clock is first checked,
            so a plan always exists and no ``TimeoutError`` is raised.

    Returns:
        The :class:`Solution`. ``bound`` is the largest of :func:`work_bound`
        and the smallest candidate makespan not proven infeasible.

    Raises:
        ValueError: If the mission has more than :data:`MAX_SOLVE_TASKS` tasks
            (or more than :data:`MAX_FALLBACK_TASKS` with non-monotone costs),
            or ``time_limit`` is negative.
    """
    started = time.perf_counter()
    num_amrs, num_tasks = mission.num_amrs, mission.num_tasks
    if num_tasks > MAX_SOLVE_TASKS:
        gib = (2**num_tasks * num_tasks * 2 + num_amrs * 2**num_tasks * 4) / 2**30
        raise ValueError(f"Mission.service has {num_tasks} tasks; solve() handles at most {MAX_SOLVE_TASKS} "
                         f"(its subset tables would need at least {gib:.1f} GiB)")
    if time_limit is not None and not time_limit >= 0:
        raise ValueError(f"time_limit must be None or >= 0 seconds, got {time_limit}")
    deadline = math.inf if time_limit is None else started + time_limit

    def solution(plan: tuple[tuple[int, ...], ...], bound: int) -> Solution:
        makespan = makespan_of(mission, plan)
        return Solution(makespan, bound, plan, makespan == bound, time.perf_counter() - started)

    if num_tasks == 0:
        return solution(((),) * num_amrs, mission.floor)
    greedy = greedy_plan(mission)
    lower, upper = work_bound(mission), makespan_of(mission, greedy)
    if lower == upper:
        return solution(greedy, lower)
    try:
        table = _SequenceTable(mission, deadline)
    except _OutOfTime:
        return solution(greedy, lower)
    costs = table.amr_costs(mission)  # (num_amrs, 2**num_tasks)
    monotone = _obeys_triangle(mission) or _is_monotone(costs)
    if not monotone and num_tasks > MAX_FALLBACK_TASKS:
        raise ValueError(f"the AMR costs of this mission are not monotone in the task set (lead/between break the "
                         f"triangle inequality); solve() then handles at most {MAX_FALLBACK_TASKS} tasks, "
                         f"got {num_tasks}")
    odd = ((num_tasks - table.popcount) & 1).astype(bool)  # (2**num_tasks,) |all \ S| is odd

    def feasible(makespan: int) -> bool:
        families = costs <= makespan
        if monotone:
            return _has_cover(families, odd)
        return bool(_split_chain(families, table.popcount)[0][-1])

    candidates = _candidate_makespans(costs, lower, upper)
    lo, hi = 0, len(candidates) - 1  # candidates[hi] is feasible; those below lo are not
    while lo < hi and time.perf_counter() < deadline:
        mid = (lo + hi) // 2
        if feasible(int(candidates[mid])):
            hi = mid
        else:
            lo = mid + 1
    if hi == len(candidates) - 1:
        return solution(greedy, int(candidates[lo]))
    families = costs <= candidates[hi]
    chain = _split_chain(families, table.popcount if not monotone else None)
    parts = _split(families, chain, table.popcount)
    plan = tuple(table.best_order(mission, amr, part) for amr, part in enumerate(parts))
    found = solution(plan, int(candidates[lo]))
    assert found.makespan <= candidates[hi], "the split read back exceeds its makespan"
    assert lo < hi or found.makespan == candidates[hi], "the plan read back misses the optimum"
    return found


class _OutOfTime(Exception):
    """The time limit ran out while building the Held-Karp table."""


class _SequenceTable:
    """The Held-Karp table ``g[S, i]``: least time to do all of ``S``, starting with ``i``, from ``i``'s pickup.

    ``g[S, i] = service[i]`` for ``S = {i}``, else ``service[i] + min over
    i' in S - {i} of between[i, i'] + g[S - {i}, i']``; ``g[S, i]`` is "inf"
    (a large sentinel) for ``i`` not in ``S``. Subsets are bit masks; the
    table is kept per popcount layer ``p`` as ``layers[p]``, a ``(n,
    C(n, p))`` array whose columns are the layer's subsets in increasing
    order, so that ``g[S, :] = layers[popcount(S)][:, position[S]]``. Each
    layer is computed from the one below with one gather per task. The dtype
    is the smallest of int16/int32/int64 that holds every value with room for
    the sentinel.
    """

    def __init__(self, mission: Mission, deadline: float):
        n = mission.num_tasks
        full = 1 << n
        popcount = np.zeros(full, dtype=np.uint8)  # (2**n,) tasks in each subset
        for bit in range(n):
            popcount[1 << bit: 2 << bit] = popcount[: 1 << bit] + 1
        self.popcount = popcount
        self.order = np.argsort(popcount, kind="stable")  # (2**n,) subsets by layer, increasing within a layer
        self.starts = np.searchsorted(popcount[self.order], np.arange(n + 2))  # layer p is order[starts[p]:starts[p+1]]
        self.position = np.empty(full, dtype=np.int64)  # (2**n,) column of each subset within its layer
        self.position[self.order] = np.arange(full) - self.starts[popcount[self.order]]

        max_between = int(mission.between.max(initial=0))
        longest = int(mission.service.sum()) + (n - 1) * max_between  # no finite g exceeds this
        reach = longest + max(max_between, int(mission.lead.max(initial=0)))
        self.dtype = next(dt for dt in (np.int16, np.int32, np.int64) if np.iinfo(dt).max // 2 > reach)
        self.inf = np.iinfo(self.dtype).max // 2  # > every finite value plus a leg; + a leg still fits
        between = mission.between.astype(self.dtype)
        service = mission.service.astype(self.dtype)

        singletons = np.full((n, n), self.inf, dtype=self.dtype)
        singletons[np.arange(n), np.arange(n)] = service
        self.layers = [np.full((n, 1), self.inf, dtype=self.dtype), singletons]
        tasks = np.arange(n)[:, None]
        has_below = np.eye(n, dtype=bool)  # (n, C(n, size - 1)) which subsets of the layer below hold each task
        for size in range(2, n + 1):
            if time.perf_counter() > deadline:
                raise _OutOfTime
            has = (self.subsets(size)[None, :] >> tasks) & 1 == 1  # (n, C(n, size))
            below = self.layers[size - 1]
            layer = np.full(has.shape, self.inf, dtype=self.dtype)
            for task in range(n):
                # The subsets holding the task are, in the same order, those below without it, plus it.
                rest = np.compress(~has_below[task], below, axis=1)  # (n, has[task].sum()) g[S - {task}, :]
                rest += between[task][:, None]
                layer[task, has[task]] = rest.min(axis=0) + service[task]
            self.layers.append(layer)
            has_below = has

    def subsets(self, size: int) -> np.ndarray:
        """``(C(n, size),) int64`` the subsets of ``size`` tasks, increasing."""
        return self.order[self.starts[size]: self.starts[size + 1]]

    def row(self, subset: int) -> np.ndarray:
        """``(n,) int64`` ``g[subset, :]``."""
        return self.layers[int(self.popcount[subset])][:, self.position[subset]].astype(np.int64)

    def amr_costs(self, mission: Mission) -> np.ndarray:
        """``(num_amrs, 2**n)`` ``r[k, S]``: when AMR ``k`` could finish all of ``S`` (0 for ``S`` empty)."""
        max_cost = int(mission.avail.max()) + int(mission.lead.max(initial=0)) + self.inf
        dtype = np.int32 if max_cost < np.iinfo(np.int32).max else np.int64
        costs = np.zeros((mission.num_amrs, len(self.popcount)), dtype=dtype)
        lead = mission.lead.astype(dtype)
        for size in range(1, mission.num_tasks + 1):
            subsets, layer = self.subsets(size), self.layers[size].astype(dtype)
            for amr in range(mission.num_amrs):
                costs[amr, subsets] = (layer + lead[amr][:, None]).min(axis=0) + mission.avail[amr]
        return costs

    def best_order(self, mission: Mission, amr: int, subset: int) -> tuple[int, ...]:
        """The order in which AMR ``amr`` finishes ``subset`` soonest, read back from the table."""
        order = []
        approach = mission.lead[amr]  # (n,) steps to each pickup from where the AMR is
        while subset:
            task = int(np.argmin(approach + self.row(subset)))  # tasks outside the subset are "inf"
            order.append(task)
            subset ^= 1 << task
            approach = mission.between[task]
        return tuple(order)


def _obeys_triangle(mission: Mission) -> bool:
    """Whether skipping a task never makes a sequence longer, so that every ``r[k, S]`` is monotone in ``S``.

    That is ``lead[k, s] <= lead[k, i] + service[i] + between[i, s]`` for
    ``i != s`` and ``between[p, s] <= between[p, i] + service[i] + between[i,
    s]`` for distinct ``p, i, s``: then dropping ``i`` from the best order of
    ``S`` leaves an order of ``S - {i}`` that is no longer.
    """
    n = mission.num_tasks
    onward = mission.service[:, None] + mission.between  # (n, n) [i, s]: from i's pickup to s's pickup
    via_first = mission.lead[:, :, None] + onward[None]  # (m, n, n) [k, i, s]: AMR k -> i -> s
    via_middle = mission.between[:, :, None] + onward[None]  # (n, n, n) [p, i, s]: p -> i -> s
    same = np.eye(n, dtype=bool)
    first_ok = (mission.lead[:, None, :] <= via_first) | same[None]
    middle_ok = (mission.between[:, None, :] <= via_middle) | same[None] | same[:, :, None] | same[:, None, :]
    return bool(first_ok.all() and middle_ok.all())


def _is_monotone(costs: np.ndarray) -> bool:
    """Whether ``costs[k, S - {i}] <= costs[k, S]`` for every AMR ``k``, subset ``S`` and ``i`` in ``S``."""
    num_rows, full = costs.shape
    for bit in range(full.bit_length() - 1):
        pairs = costs.reshape(num_rows, -1, 2, 1 << bit)  # [..., 0, :] lacks the bit, [..., 1, :] has it
        if (pairs[:, :, 1, :] < pairs[:, :, 0, :]).any():
            return False
    return True


def _candidate_makespans(costs: np.ndarray, lower: int, upper: int) -> np.ndarray:
    """Sorted ``lower``, ``upper`` and every cost strictly between: the optimum is one of them."""
    inside = costs[(costs > lower) & (costs < upper)].astype(np.int64)
    if upper - lower <= 1 << 24:
        is_value = np.zeros(upper - lower + 1, dtype=bool)
        is_value[inside - lower] = True
        is_value[[0, -1]] = True
        return lower + np.flatnonzero(is_value)
    return np.unique(np.concatenate([[lower], inside, [upper]]))


def _zeta(values: np.ndarray) -> np.ndarray:
    """Subset sums along the last axis, in place: ``out[..., S] = sum over A subset of S of values[..., A]``."""
    for bit in range(values.shape[-1].bit_length() - 1):
        pairs = values.reshape(values.shape[:-1] + (-1, 2, 1 << bit))
        pairs[..., 1, :] += pairs[..., 0, :]
    return values


def _mobius(values: np.ndarray) -> np.ndarray:
    """The inverse of :func:`_zeta`, in place."""
    for bit in range(values.shape[-1].bit_length() - 1):
        pairs = values.reshape(values.shape[:-1] + (-1, 2, 1 << bit))
        pairs[..., 1, :] -= pairs[..., 0, :]
    return values


def _union_compose(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """``(2**n,) bool``: which subsets are ``A | B`` with ``first[A]`` and ``second[B]``.

    Exact in int64: a subset-sum is at most ``2**n``, a product ``4**n`` and a
    count of pairs ``3**n``; the Mobius transform's partial results count pairs too.
    """
    counts = _zeta(first.astype(np.int64))
    counts *= _zeta(second.astype(np.int64))
    return _mobius(counts) > 0


def _disjoint_compose(first: np.ndarray, second: np.ndarray, popcount: np.ndarray) -> np.ndarray:
    """``(2**n,) bool``: which subsets are ``A | B`` with ``A & B`` empty, ``first[A]`` and ``second[B]``.

    Ranked subset convolution: the pairs with ``A | B = S`` and ``|A| + |B| =
    |S|`` are exactly the disjoint ones.
    """
    num_tasks, full = int(popcount[-1]), len(popcount)
    subsets = np.arange(full)
    ranked_first = np.zeros((num_tasks + 1, full), dtype=np.int64)
    ranked_first[popcount, subsets] = first
    ranked_second = np.zeros((num_tasks + 1, full), dtype=np.int64)
    ranked_second[popcount, subsets] = second
    _zeta(ranked_first)
    _zeta(ranked_second)
    products = np.zeros_like(ranked_first)
    for size in range(num_tasks + 1):
        for part in range(size + 1):
            products[size] += ranked_first[part] * ranked_second[size - part]
    return _mobius(products)[popcount, subsets] > 0


def _split_chain(families: np.ndarray, popcount: np.ndarray | None) -> list[np.ndarray]:
    """``chain[k]``: the subsets that split among AMRs ``k .. m-1``, a member of each one's family.

    With ``popcount`` (non-monotone costs) the pieces must be disjoint; without
    it the families are closed under subsets and unions suffice.
    """
    chain = [families[-1]]
    for family in families[-2::-1]:
        if popcount is None:
            chain.append(_union_compose(family, chain[-1]))
        else:
            chain.append(_disjoint_compose(family, chain[-1], popcount))
    return chain[::-1]


def _has_cover(families: np.ndarray, odd: np.ndarray) -> bool:
    """Whether all tasks are the union of one member of each family, by exact counting.

    The count of such tuples is ``sum over S of (-1)^(n - |S|) prod_k
    zeta(F_k)[S]`` (inclusion-exclusion over the subsets the union stays in),
    and at most ``(2^q - 1)^n`` for ``q`` families (each task picks which
    members hold it). It is computed as residues modulo 2^64 (uint64
    arithmetic wraps) and then, if that is 0, modulo primes until the moduli's
    product exceeds the bound: the count is 0 iff every residue is. With too
    many families for the primes at hand, the last two are merged first.
    """
    num_tasks = len(odd).bit_length() - 1
    families = list(families)
    while len(families) > 1 and (2 ** len(families) - 1) ** num_tasks >= _COUNT_CAPACITY:
        families[-2:] = [_union_compose(families[-2], families[-1])]
    sums = [_zeta(family.astype(np.int32)) for family in families]  # each at most 2**n
    signed = np.where(odd, -sums[0], sums[0]).astype(np.int64)
    residue = signed.view(np.uint64).copy()
    for subset_sums in sums[1:]:
        residue *= subset_sums.astype(np.uint64)
    if residue.sum(dtype=np.uint64) != 0:
        return True
    bound, modulus = (2 ** len(families) - 1) ** num_tasks, 2**64
    for prime in _PRIMES:
        if modulus > bound:
            break
        residue = signed % prime
        for subset_sums in sums[1:]:
            residue *= subset_sums  # < 2**31 * 2**23: no overflow
            residue %= prime
        if int(residue.sum()) % prime != 0:  # the sum is < 2**22 * 2**31
            return True
        modulus *= prime
    return False


def _split(families: np.ndarray, chain: list[np.ndarray], popcount: np.ndarray) -> list[int]:
    """One subset per AMR, disjoint, covering all tasks, each in its AMR's family (``chain[0]`` must hold all)."""
    rest = len(popcount) - 1
    parts = []
    for amr in range(len(families) - 1):
        options = _submasks(rest)
        is_ok = families[amr][options] & chain[amr + 1][rest ^ options]
        options = options[is_ok]
        part = int(options[np.argmax(popcount[options])])  # any will do; the largest keeps AMRs busy in order
        parts.append(part)
        rest ^= part
    assert families[-1][rest], "the last AMR cannot take what is left"
    parts.append(rest)
    return parts


def _submasks(mask: int) -> np.ndarray:
    """``(2**popcount(mask),) int64`` every subset of ``mask``."""
    subsets = np.zeros(1, dtype=np.int64)
    for bit in range(mask.bit_length()):
        if mask >> bit & 1:
            subsets = np.concatenate([subsets, subsets | (1 << bit)])
    return subsets


# --------------------------------------------------------------------------- from the simulator
def mission_at(request: DispatchRequest) -> tuple[Mission, np.ndarray, np.ndarray]:
    """The traffic-free mission still ahead at a dispatch request.

    Every AMR that is not parked is a mission AMR. An idle one is free at the
    request's time where it stands; in a traffic hold, its first leg starts
    when the hold ends (a hold stops motion only: an AMR standing on a pickup
    starts loading at once, held or not). A busy one
    first finishes its current task along its committed route: ``ceil(cells /
    speed)`` steps of motion from the end of its hold, the rest of its loading,
    carrying and unloading; it is then free at that task's drop-off, and that
    delivery time enters ``floor`` (as do the deliveries already made). Every
    unassigned task is a mission task: ``lead`` and ``between`` are
    ``ceil(grid steps / speed)`` to its pickup, ``service`` is
    ``load_steps + ceil(grid steps pickup -> drop-off / speed) + unload_steps``.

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
    """
    if request.config is None or request.all_tasks is None:
        raise ValueError("this DispatchRequest does not carry the simulation state (not made by Simulation)")
    config, table, tasks = request.config, request.route_table, request.all_tasks
    speed, t = config.speed_cells, int(request.time)

    def steps(cells):
        return -(-np.asarray(cells, dtype=np.int64) // speed)

    def dist(goals, sources):  # grid steps from each source cell to each goal cell (a shelf or dock)
        return table.distances(goals, sources).astype(np.int64)

    service = config.load_steps + steps(dist(tasks.dropoff_cells, tasks.pickup_cells)) + config.unload_steps
    floor = int(request.delivery_times.max(initial=0))
    amrs, avail, where, held = [], [], [], []
    for i, state in enumerate(request.states.tolist()):
        if state == AmrState.PARKED:
            continue
        hold = max(int(request.hold_until[i]) - t, 0)  # a hold stops motion only: handling goes on during it
        if state == AmrState.IDLE:
            ready, cell = t, int(request.cells[i])
            held.append(hold)  # its first leg, if it has to move, starts after the hold
        else:
            task = int(request.task_of[i])
            cell = int(tasks.dropoff_cells[task])
            route = len(request.routes[i])
            if state == AmrState.TO_PICKUP:  # handling starts at the boundary after the last cell
                ready = t + (hold + int(steps(route)) if route else 0) + int(service[task])
            elif state == AmrState.LOADING:  # then carry, once both the load and any hold are over
                carry = int(steps(dist([cell], [int(tasks.pickup_cells[task])])[0]))
                ready = max(int(request.handling_until[i]), t + hold if carry else 0) + carry + config.unload_steps
            elif state == AmrState.CARRYING:
                ready = t + (hold + int(steps(route)) if route else 0) + config.unload_steps
            else:  # UNLOADING
                ready = int(request.handling_until[i])
            floor = max(floor, ready)
            held.append(0)  # free at its drop-off once its delivery is done; no hold known then
        amrs.append(i)
        avail.append(ready)
        where.append(cell)
    ids = np.flatnonzero(request.assigned < 0)
    pickups, dropoffs = tasks.pickup_cells[ids], tasks.dropoff_cells[ids]
    lead = steps(dist(pickups[None, :], np.asarray(where)[:, None]))  # (m, n)
    lead = np.where(lead > 0, lead + np.asarray(held, np.int64)[:, None], 0)  # a held idle AMR moves after its hold
    between = steps(dist(pickups[None, :], dropoffs[:, None]))  # (n, n)
    mission = Mission(avail=np.asarray(avail, np.int64), lead=lead.reshape(len(amrs), len(ids)),
                      between=between.reshape(len(ids), len(ids)), service=service[ids].astype(np.int64), floor=floor)
    return mission, np.asarray(amrs, np.int64), ids.astype(np.int64)
