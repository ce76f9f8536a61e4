"""The exact min-max optimum of a traffic-free :class:`~warehouse_marl.core.mission.Mission`: :func:`solve`.

Dynamic programming over task subsets: a Held-Karp table shared by all AMRs
(:class:`_SequenceTable`), then a binary search on the makespan in which each
step decides, with zeta transforms and exact counting
(:mod:`warehouse_marl.core.subsets`), whether the tasks can be split among the
AMRs within it; costs that are not monotone in the task set take a slower,
disjoint-split fallback.

Example:
    >>> import numpy as np
    >>> from warehouse_marl.core.mission import Mission
    >>> mission = Mission(avail=np.array([0, 5]), lead=np.array([[3, 9], [9, 2]]),
    ...                   between=np.array([[0, 4], [4, 0]]), service=np.array([40, 35]))
    >>> solution = solve(mission)
    >>> solution.makespan, solution.plan, solution.optimal
    (43, ((0,), (1,)), True)
"""

from __future__ import annotations

import math
import time

import numpy as np

from warehouse_marl.core.mission import Mission, Solution, greedy_plan, makespan_of, work_bound
from warehouse_marl.core.subsets import has_cover, split_chain, split_cover

MAX_SOLVE_TASKS = 22
"""The most tasks :func:`solve` takes: its table has ``2**n * n`` entries."""

MAX_FALLBACK_TASKS = 16
"""The most tasks :func:`solve` takes when the AMR costs are not monotone (see :func:`solve`)."""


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
            return has_cover(families, odd)
        return bool(split_chain(families, table.popcount)[0][-1])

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
    chain = split_chain(families, table.popcount if not monotone else None)
    parts = split_cover(families, chain, table.popcount)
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
