"""The simulation's compiled kernel (numba): :meth:`Simulation.run_std <warehouse_marl.core.sim.Simulation.run_std>` and
the envs' :class:`~warehouse_marl.core.compiled.CompiledRun`.

Imported only on first use, by :func:`warehouse_marl.core.kernel.compiled_kernel` (so ``import warehouse_marl.core``
never imports numba); importing this module raises ``ImportError`` where numba is not installed, and the
simulator then runs on its Python engine, with the same results.

:func:`run` is the replication from a simulation's state to its end under STD (:func:`run_std`), or to its next
dispatch request (``P_STOP``: the envs' compiled replication, :class:`warehouse_marl.core.compiled.CompiledRun`),
after dispatching a given task to the pending request, as one compiled loop over motion sub-steps. The rules are
those of :mod:`warehouse_marl.core.sim` (and of ``tests/reference/sim.py``, the plain reference): boundaries
(incidents ending and starting, arrivals at goals, handling completions, tasks revealed, then the end, parking or
STD dispatches in queue order among the visible tasks), then, sub-step by sub-step, every
travelling AMR that is not held and has route left moves one cell and the pairs ``i < j`` with a mover are
checked for new contacts, in pair order, each applied at once by its mode (hold, count, ignore). Spans in which
nothing can happen are jumped over: while no AMR can move, to the next boundary at which something changes (an
arrival, an incident's start or end, a handling's or a hold's end, the horizon);
while no pair with a mover can come within the radius (:func:`_safe_span`), the AMRs move that many cells at
once. Routes follow the route table's next hops packed as 2-bit moves (``RouteTable.packed_directions``); on a
map whose route table is not dense (over its memory budget: W500) they come from breadth-first searches in the
kernel, walked by the same next-hop rule, and STD's distances from one search from the AMR's cell
(:meth:`Simulation.run_std <warehouse_marl.core.sim.Simulation.run_std>` only: the envs' compiled replication
reads the dense table). The arrays' layout is :mod:`.kernel_layout`. Functions are compiled with ``cache=True``
(the machine code is kept in ``__pycache__`` and reused by later processes).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from warehouse_marl.core.kernel_layout import (  # noqa: F401  (the layout, also read as std_kernel.NAME)
    _BROKEN, _CARRYING, _IDLE, _LOADING, _PARKED, _TO_PICKUP, _UNLOADING, AMR_ROWS, BROKEN_UNTIL, CELL, HANDLE,
    HELD, HOLD, I_AMR, I_BREAKDOWN, I_END, I_START, IDLE_BEFORE, IDX, INCIDENT_ROWS, LENGTH, MODES, MOVED,
    NEW_ROUTE, NUM_PARAMS, P_BOUNDARY_DONE, P_BROKEN, P_CONTACTS, P_DELIVERED, P_DENSE, P_DONE, P_FIRST_OPEN,
    P_HANDLING_MODE, P_HOLD_STEPS, P_HOLDERS_ALL, P_HORIZON, P_LOAD, P_MAX_STEPS, P_MAX_VISIBLE,
    P_NEXT_INCIDENT, P_NUM_INCIDENTS, P_PARKED_MODE, P_POOL, P_QUEUE_LEN, P_RELEASE, P_REVEALED, P_SPEED,
    P_STATUS, P_STOP, P_SUBSTEP, P_TOTAL, P_TRAFFIC, P_TRUNCATED, P_UNASSIGNED, P_UNIT_AMR, P_UNLOAD, P_WIDTH,
    PARKED, RESUME, S_DIST, S_ORDER, S_SEEN, SCRATCH_ROWS, STATE, STATUS_DONE, STATUS_FALLBACK, STATUS_REQUEST,
    T_DELIVERY, T_DISPATCH, T_DROPOFF, T_PICKUP, T_RELEASE, TASK, TASK_ROWS
)

COMPILE_NOTICE = ("warehouse_marl: compiling the simulator's kernel with numba (once after an install or an upgrade, "
                  "about 10-20 s; cached afterwards); WAREHOUSE_MARL_JIT=0 runs the Python engine instead")
"""The notice :func:`warehouse_marl.core.kernel.compiled_kernel` prints when :func:`cache_is_warm` is False."""


def cache_is_warm(function=None) -> bool | None:
    """Whether numba's on-disk cache holds ``function`` (a compiled function; default :func:`run`), so that its
    first call loads it instead of compiling; ``None`` where that cannot be told (it reads numba's cache index
    through numba internals, which may change)."""
    try:
        return bool((function or run)._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001  numba's internals moved: say nothing rather than guess
        return None


@numba.njit(cache=True)
def bfs(source, stop, neighbours, scratch):
    """Breadth-first search over the floor from ``source``, labelling each cell reached with its distance (rows of
    ``scratch``, with a new stamp); it stops once ``stop`` is labelled (-1: never). Returns the cells labelled.

    Cells are labelled in order of distance, so when it stops at ``stop`` every cell nearer than it is labelled.
    """
    dist, seen, order = scratch[S_DIST], scratch[S_SEEN], scratch[S_ORDER]
    stamp = seen[-1] + 1
    seen[-1] = stamp
    seen[source] = stamp
    dist[source] = 0
    order[0] = source
    head, tail = 0, 1
    if source == stop:
        return tail
    while head < tail:
        cell = order[head]
        head += 1
        d = dist[cell] + 1
        for k in range(4):
            nb = neighbours[cell, k]
            if nb >= 0 and seen[nb] != stamp:
                seen[nb] = stamp
                dist[nb] = d
                order[tail] = nb
                tail += 1
                if nb == stop:
                    return tail
    return tail


@numba.njit(cache=True)
def _route_searched(amr, goal, a, p, routes, neighbours, scratch):
    """:func:`_route_to` on a map without a dense table: a search from ``goal`` to the AMR's cell, then the walk
    back along the first neighbour (``WarehouseMap.neighbours`` order: N S W E) one step nearer, as
    ``RouteTable.route`` does; False if unreachable or longer than ``routes`` holds."""
    src = a[CELL, amr]
    bfs(goal, src, neighbours, scratch)
    dist, seen = scratch[S_DIST], scratch[S_SEEN]
    stamp = seen[-1]
    if seen[src] != stamp or dist[src] > routes.shape[1]:
        return False
    cell = src
    for k in range(dist[src]):
        want = dist[cell] - 1
        for m in range(4):
            nb = neighbours[cell, m]
            if nb >= 0 and seen[nb] == stamp and dist[nb] == want:
                break
        cell = nb
        routes[amr, k] = cell
    a[LENGTH, amr] = dist[src]
    a[IDX, amr] = 0
    a[NEW_ROUTE, amr] = 1
    return True


@numba.njit(cache=True)
def _route_to(amr, goal, a, p, routes, target_index, target_dirs, target_dist, neighbours, scratch):
    """Start the shortest route of ``amr`` to ``goal`` in ``routes[amr]``; False if it is not in the table or unreachable.

    The route follows the table's packed moves (``RouteTable.packed_directions``: 2 bits a cell, N S W E); on a
    map without a dense table, a search (:func:`_route_searched`).
    """
    if p[P_DENSE] == 0:
        return _route_searched(amr, goal, a, p, routes, neighbours, scratch)
    row = target_index[goal]
    if row < 0:
        return False
    src = a[CELL, amr]
    steps = target_dist[row, src]
    if steps < 0:
        return False
    width = p[P_WIDTH]
    cell = src
    for k in range(steps):
        move = (target_dirs[row, cell >> 2] >> ((cell & 3) * 2)) & 3
        if move == 0:
            cell -= width
        elif move == 1:
            cell += width
        elif move == 2:
            cell -= 1
        else:
            cell += 1
        routes[amr, k] = cell
    a[LENGTH, amr] = steps
    a[IDX, amr] = 0
    a[NEW_ROUTE, amr] = 1
    return True


@numba.njit(cache=True)
def _handle(amr, t, start, a, p, queue, delivery, release, dropoff_cells, routes, target_index, target_dirs,
            target_dist, neighbours, scratch):
    """Start (``start``) or finish handling at boundary ``t``, chaining zero-length handling; False: fall back.

    A delivery in a pool replication reveals the pool's next task, released now."""
    while True:
        if start:
            if a[STATE, amr] == _TO_PICKUP:
                a[STATE, amr] = _LOADING
                a[HANDLE, amr] = t + p[P_LOAD]
            else:
                a[STATE, amr] = _UNLOADING
                a[HANDLE, amr] = t + p[P_UNLOAD]
            if a[HANDLE, amr] != t:
                return True
        start = True
        task = a[TASK, amr]
        if a[STATE, amr] == _LOADING:
            a[STATE, amr] = _CARRYING
            if not _route_to(amr, dropoff_cells[task], a, p, routes, target_index, target_dirs, target_dist,
                             neighbours, scratch):
                return False
            if a[LENGTH, amr] != 0:
                return True
        else:
            delivery[task] = t
            p[P_DELIVERED] += 1
            a[TASK, amr] = -1
            a[STATE, amr] = _IDLE
            queue[p[P_QUEUE_LEN]] = amr
            p[P_QUEUE_LEN] += 1
            if p[P_POOL] == 1 and p[P_REVEALED] < p[P_TOTAL]:
                release[p[P_REVEALED]] = t
                p[P_REVEALED] += 1
                p[P_UNASSIGNED] += 1
            return True


@numba.njit(cache=True)
def _mode(a, i, j, p):
    si, sj = a[STATE, i], a[STATE, j]
    if si == _LOADING or si == _UNLOADING or sj == _LOADING or sj == _UNLOADING:
        return p[P_HANDLING_MODE]
    if si == _PARKED or sj == _PARKED or si == _BROKEN or sj == _BROKEN:
        return p[P_PARKED_MODE]
    return 0


@numba.njit(cache=True)
def _room(gap_a, gap_b, radius2):
    """The most cells ``e`` two AMRs with coordinate gaps ``gap_a >= gap_b >= 0`` may close in together without
    coming within the radius: the largest ``e`` with ``max(gap_a - e, 0)^2 + max(gap_b - e, 0)^2 >= radius2``
    (-1 if they are within it now). That sum never grows with ``e``."""
    e = gap_a - math.ceil(math.sqrt(radius2))  # the larger gap alone stays at least the radius
    e = max(e, -1)
    while e + 1 <= gap_a:  # the two gaps together may allow a little more (a couple of cells at most)
        da, db = gap_a - e - 1, max(gap_b - e - 1, 0)
        if da * da + db * db < radius2:
            break
        e += 1
    while e >= 0:  # and never more than they allow (rounding of the square root)
        da, db = gap_a - e, max(gap_b - e, 0)
        if da * da + db * db >= radius2:
            break
        e -= 1
    return e


@numba.njit(cache=True)
def _safe_span(a, moved, steps, span, width, radius2):
    """The most sub-steps, at most ``span``, in which no pair with a mover can come within the radius; sets
    ``steps[i]`` to the cells AMR ``i`` moves in them (its route left at most; 0 unless ``moved[i]``).

    Each AMR moves at most one cell per sub-step, so a pair's coordinate gaps shrink by at most the cells the two
    move: a pair with room ``e`` (:func:`_room`) is safe for as many sub-steps as leave ``min(s, left_i) +
    min(s, left_j) <= e``.
    """
    n = a.shape[1]
    for i in range(n):
        ri = a[CELL, i] // width
        ci = a[CELL, i] - ri * width
        li = a[LENGTH, i] - a[IDX, i] if moved[i] else 0
        for j in range(i + 1, n):
            lj = a[LENGTH, j] - a[IDX, j] if moved[j] else 0
            if li + lj == 0:
                continue  # neither moves: their closeness cannot change
            rj = a[CELL, j] // width
            gap_r = abs(ri - rj)
            gap_c = abs(ci - (a[CELL, j] - rj * width))
            e = _room(gap_r, gap_c, radius2) if gap_r >= gap_c else _room(gap_c, gap_r, radius2)
            if li + lj <= e:
                continue  # both finish their routes with room to spare
            lo = min(lj, li)
            s = e - lo if 2 * lo <= e else e // 2
            if s < span:
                span = max(0, s)
                if span == 0:
                    return 0
    for i in range(n):
        steps[i] = 0
        if moved[i]:
            left = a[LENGTH, i] - a[IDX, i]
            steps[i] = min(left, span)
    return span


@numba.njit(cache=True)
def _jump(a, routes, steps):
    """Move every AMR ``steps[i]`` cells along its route at once (no contact can happen: :func:`_safe_span`)."""
    for i in range(a.shape[1]):
        if steps[i]:
            a[IDX, i] += steps[i]
            a[CELL, i] = routes[i, a[IDX, i] - 1]
            a[MOVED, i] += steps[i]


@numba.njit(cache=True)
def first_open(p, assigned):
    """The lowest unassigned task id among the revealed (``P_REVEALED`` if none), kept in ``P_FIRST_OPEN``."""
    k = p[P_FIRST_OPEN]
    revealed = p[P_REVEALED]
    while k < revealed and assigned[k] >= 0:
        k += 1
    p[P_FIRST_OPEN] = k
    return k


@numba.njit(cache=True)
def std_choice(amr, p, a, assigned, pickup_cells, target_index, target_dist):
    """STD's task for ``amr``: the visible task whose pickup is the fewest steps away, ties to the lowest id.

    The visible tasks are the oldest ``P_MAX_VISIBLE`` revealed unassigned ones (all, if -1); the scan starts at
    the first unassigned one and stops after the last visible one. -1 if a pickup is not in the dense table or
    the nearest is unreachable (the caller falls back).
    """
    best, best_dist = -1, 0
    here = a[CELL, amr]
    left = p[P_MAX_VISIBLE]
    for k in range(first_open(p, assigned), p[P_REVEALED]):
        if assigned[k] < 0:
            row = target_index[pickup_cells[k]]
            if row < 0:
                return -1
            d = target_dist[row, here]
            if best < 0 or d < best_dist:
                best, best_dist = k, d
            left -= 1
            if left == 0:
                break
    return best if best_dist >= 0 else -1


@numba.njit(cache=True)
def _std_searched(amr, p, a, assigned, pickup_cells, neighbours, scratch):
    """:func:`std_choice` on a map without a dense table: one search from the AMR's cell (routes are undirected)."""
    bfs(a[CELL, amr], -1, neighbours, scratch)
    dist, seen = scratch[S_DIST], scratch[S_SEEN]
    stamp = seen[-1]
    best, best_dist = -1, 0
    left = p[P_MAX_VISIBLE]
    for k in range(first_open(p, assigned), p[P_REVEALED]):
        if assigned[k] < 0:
            cell = pickup_cells[k]
            if seen[cell] != stamp:
                return -1
            d = dist[cell]
            if best < 0 or d < best_dist:
                best, best_dist = k, d
            left -= 1
            if left == 0:
                break
    return best


@numba.njit(cache=True)
def take_task(task, t, a, p, queue, assigned, dispatch):
    """The bookkeeping of a dispatch of ``task`` to the first queued AMR at boundary ``t``, before its route: the
    AMR leaves the queue (a parked one's idle spell ends), the task is assigned now; returns the AMR."""
    amr = queue[0]
    for q in range(1, p[P_QUEUE_LEN]):
        queue[q - 1] = queue[q]
    p[P_QUEUE_LEN] -= 1
    assigned[task] = amr
    dispatch[task] = t
    p[P_UNASSIGNED] -= 1
    if a[PARKED, amr] >= 0:
        a[IDLE_BEFORE, amr] += t - a[PARKED, amr]
        a[PARKED, amr] = -1
    a[TASK, amr] = task
    a[STATE, amr] = _TO_PICKUP
    return amr


@numba.njit(cache=True)
def _assign(task, t, a, p, routes, queue, assigned, delivery, dispatch, release, pickup_cells, dropoff_cells,
            target_index, target_dirs, target_dist, neighbours, scratch):
    """Dispatch ``task`` to the first queued AMR at boundary ``t`` (``Simulation._dispatch``); False: fall back."""
    amr = take_task(task, t, a, p, queue, assigned, dispatch)
    if not _route_to(amr, pickup_cells[task], a, p, routes, target_index, target_dirs, target_dist, neighbours,
                     scratch):
        return False
    if a[LENGTH, amr] == 0:
        return _handle(amr, t, True, a, p, queue, delivery, release, dropoff_cells, routes, target_index,
                       target_dirs, target_dist, neighbours, scratch)
    return True


@numba.njit(cache=True)
def _incidents(t, a, p, queue, assigned, dispatch, incidents):
    """At boundary ``t`` (``Simulation._incidents``): stopped AMRs whose incident ends go back to what they did (an
    idle one queues again); the incidents starting now stop their AMRs where they are. A stopped idle or parked
    AMR leaves the queue; a handling one finishes that much later; one on its way to a pickup under
    on_breakdown="release" hands its task back."""
    n = a.shape[1]
    for i in range(n):
        if a[STATE, i] == _BROKEN and a[BROKEN_UNTIL, i] <= t:
            a[STATE, i] = a[RESUME, i]
            p[P_BROKEN] -= 1
            if a[STATE, i] == _IDLE:
                queue[p[P_QUEUE_LEN]] = i
                p[P_QUEUE_LEN] += 1
    while p[P_NEXT_INCIDENT] < p[P_NUM_INCIDENTS] and incidents[I_START, p[P_NEXT_INCIDENT]] <= t:
        k = p[P_NEXT_INCIDENT]
        p[P_NEXT_INCIDENT] += 1
        i = incidents[I_AMR, k]
        end = incidents[I_END, k]
        resume = a[STATE, i]
        if resume == _IDLE or resume == _PARKED:
            length = p[P_QUEUE_LEN]
            q = 0
            while queue[q] != i:
                q += 1
            for r in range(q + 1, length):
                queue[r - 1] = queue[r]
            p[P_QUEUE_LEN] = length - 1
            if a[PARKED, i] >= 0:
                a[IDLE_BEFORE, i] += t - a[PARKED, i]
                a[PARKED, i] = -1
            resume = _IDLE
        elif resume == _LOADING or resume == _UNLOADING:
            a[HANDLE, i] += end - t
        elif resume == _TO_PICKUP and incidents[I_BREAKDOWN, k] == 1 and p[P_RELEASE] == 1:
            task = a[TASK, i]
            assigned[task] = -1
            dispatch[task] = -1
            p[P_UNASSIGNED] += 1
            p[P_FIRST_OPEN] = min(p[P_FIRST_OPEN], task)
            a[TASK, i] = -1
            a[LENGTH, i] = 0
            a[IDX, i] = 0
            a[NEW_ROUTE, i] = 1
            resume = _IDLE
        a[STATE, i] = _BROKEN
        p[P_BROKEN] += 1
        a[RESUME, i] = resume
        a[BROKEN_UNTIL, i] = end


@numba.njit(cache=True)
def _next_change(p, release, incidents, end_step):
    """The first boundary after now at which the stream or the incidents change something, or the end
    (``Simulation._next_change``): the next arrival, the next incident's start, the horizon or the cap."""
    change = end_step
    k = p[P_REVEALED]
    if k < p[P_TOTAL] and 0 <= release[k] < change:
        change = release[k]
    k = p[P_NEXT_INCIDENT]
    if k < p[P_NUM_INCIDENTS] and incidents[I_START, k] < change:
        change = incidents[I_START, k]
    return change


@numba.njit(cache=True)
def run_std(p, radius2, a, routes, queue, close, assigned, per_task, incidents, target_index, target_dirs, target_dist,
            neighbours, scratch):
    """:func:`run` with no task to dispatch first: STD's replication to its end, or to the next request (``P_STOP``)."""
    return run(p, radius2, a, routes, queue, close, assigned, per_task, incidents, target_index, target_dirs,
               target_dist, neighbours, scratch, -1)


@numba.njit(cache=True)
def run(p, radius2, a, routes, queue, close, assigned, per_task, incidents, target_index, target_dirs, target_dist,
        neighbours, scratch, task):
    """Dispatch ``task`` (if ``>= 0``) to the pending request, then run on, in place; returns ``(events, num_events)``.

    Runs to the replication's end, every request answered by STD; or, with ``p[P_STOP] == 1``, to the next
    request (or the end), which it leaves pending (``P_STATUS`` is then ``STATUS_REQUEST``, and ``queue[0]``
    the requesting AMR). ``task`` must be a visible unassigned task (the caller checks).

    Args:
        p: ``(NUM_PARAMS,) int64`` scalars (the ``P_*`` slots); the state ones are updated, and ``P_STATUS`` says
            how it ended (``STATUS_DONE``, ``STATUS_REQUEST``, or ``STATUS_FALLBACK``: the state is then partly
            updated and must be discarded).
        radius2: The contact radius squared (float).
        a: ``(AMR_ROWS, n) int64`` per-AMR state (the row constants).
        routes: ``(n, capacity) int64`` each AMR's route cells (the ``LENGTH`` first), walked from ``IDX``.
        queue: ``(n,) int64`` the AMRs asking, in order (``P_QUEUE_LEN`` of them; parked ones stay in it).
        close: ``(n, n) bool`` pairs ``i < j`` closer than the radius now.
        assigned: per task, the AMR it went to (-1: none).
        per_task: ``(TASK_ROWS, M) int64`` per task (the ``T_*`` rows): its pickup and drop-off cell, its delivery
            and dispatch time (-1: none), and the boundary at which it is revealed (-1: by a delivery, in a pool;
            written then).
        incidents: ``(INCIDENT_ROWS, K) int64`` the breakdowns and delays (the ``I_*`` rows), the first
            ``P_NUM_INCIDENTS`` of them in force.
        target_index, target_dist: the dense route table's (``RouteTable``) arrays; target_dirs: its
            ``packed_directions()`` (``P_DENSE``; else empty, unread).
        neighbours: ``WarehouseMap.neighbours``; scratch: ``(SCRATCH_ROWS, num_cells) int32`` (without a dense
            table routes and STD's distances come from searches, :func:`bfs`; else unread).
        task: The task for the pending request's AMR, or -1: none (at the start, or STD's own run).

    Returns:
        ``events``, an ``(E, 4) int64`` array whose first ``num_events`` rows are the new counted contacts
        ``(sub-step, i, j, mode code)`` in order.
    """
    pickup_cells, dropoff_cells = per_task[T_PICKUP], per_task[T_DROPOFF]
    delivery, dispatch, release = per_task[T_DELIVERY], per_task[T_DISPATCH], per_task[T_RELEASE]
    n = a.shape[1]
    speed = p[P_SPEED]
    width = p[P_WIDTH]
    max_steps = p[P_MAX_STEPS]
    end_step = max_steps if p[P_HORIZON] < 0 else p[P_HORIZON]  # the last boundary (the cap, or the horizon)
    events = np.empty((64, 4), np.int64)
    num_events = 0
    moved = np.zeros(n, np.bool_)
    steps = np.zeros(n, np.int64)
    u = p[P_SUBSTEP]
    next_change = _next_change(p, release, incidents, end_step)  # reveals and incidents change at boundaries only
    if task >= 0 and not _assign(task, u // speed, a, p, routes, queue, assigned, delivery, dispatch, release,
                                 pickup_cells, dropoff_cells, target_index, target_dirs, target_dist, neighbours,
                                 scratch):
        p[P_STATUS] = STATUS_FALLBACK
        return events, num_events
    while True:
        t = u // speed
        if u - t * speed == 0:
            if p[P_BOUNDARY_DONE] < t:
                p[P_BOUNDARY_DONE] = t
                if p[P_NEXT_INCIDENT] < p[P_NUM_INCIDENTS] or p[P_BROKEN] > 0:
                    _incidents(t, a, p, queue, assigned, dispatch, incidents)
                for i in range(n):
                    s = a[STATE, i]
                    if ((s == _TO_PICKUP or s == _CARRYING) and a[IDX, i] == a[LENGTH, i]
                            and not _handle(i, t, True, a, p, queue, delivery, release, dropoff_cells, routes,
                                            target_index, target_dirs, target_dist, neighbours, scratch)):
                        p[P_STATUS] = STATUS_FALLBACK
                        return events, num_events
                for i in range(n):
                    s = a[STATE, i]
                    if ((s == _LOADING or s == _UNLOADING) and a[HANDLE, i] == t
                            and not _handle(i, t, False, a, p, queue, delivery, release, dropoff_cells, routes,
                                            target_index, target_dirs, target_dist, neighbours, scratch)):
                        p[P_STATUS] = STATUS_FALLBACK
                        return events, num_events
                if t == 0:
                    q = 0
                    for i in range(n):
                        if a[STATE, i] == _IDLE:
                            queue[q] = i
                            q += 1
                    p[P_QUEUE_LEN] = q
                k = p[P_REVEALED]  # arrivals now (a pool's come with its deliveries)
                while k < p[P_TOTAL] and 0 <= release[k] <= t:
                    k += 1
                p[P_UNASSIGNED] += k - p[P_REVEALED]
                p[P_REVEALED] = k
            while True:  # serve: the end, parking, or an STD dispatch for the first queued AMR
                if p[P_DELIVERED] == p[P_TOTAL] and p[P_REVEALED] == p[P_TOTAL]:
                    p[P_DONE] = 1
                    p[P_SUBSTEP] = u
                    p[P_STATUS] = STATUS_DONE
                    return events, num_events
                if p[P_HORIZON] >= 0 and t >= p[P_HORIZON]:
                    p[P_DONE] = 1
                    p[P_SUBSTEP] = u
                    p[P_STATUS] = STATUS_DONE
                    return events, num_events
                if t >= max_steps:
                    p[P_DONE] = 1
                    p[P_TRUNCATED] = 1
                    p[P_SUBSTEP] = u
                    p[P_STATUS] = STATUS_DONE
                    return events, num_events
                if p[P_QUEUE_LEN] == 0:
                    break
                if p[P_UNASSIGNED] == 0:  # every queued AMR parks (and stays queued: it asks again on an arrival)
                    for q in range(p[P_QUEUE_LEN]):
                        amr = queue[q]
                        if a[STATE, amr] == _IDLE:
                            a[STATE, amr] = _PARKED
                            a[PARKED, amr] = t
                    break
                if p[P_STOP] == 1:
                    p[P_SUBSTEP] = u
                    p[P_STATUS] = STATUS_REQUEST
                    return events, num_events
                if p[P_DENSE] == 1:
                    best = std_choice(queue[0], p, a, assigned, pickup_cells, target_index, target_dist)
                else:
                    best = _std_searched(queue[0], p, a, assigned, pickup_cells, neighbours, scratch)
                if best < 0 or not _assign(best, t, a, p, routes, queue, assigned, delivery, dispatch, release,
                                           pickup_cells, dropoff_cells, target_index, target_dirs, target_dist,
                                           neighbours, scratch):
                    p[P_STATUS] = STATUS_FALLBACK
                    return events, num_events
            next_change = _next_change(p, release, incidents, end_step)
        # Motion from sub-step u of step t. Nobody can move: a jump to the next boundary at which something
        # changes (an arrival, an incident's start or end, the end of a handling or a hold, the horizon or the
        # cap); nothing happens before it. Else a jump over as many sub-steps as no pair with a mover can come
        # within the radius in (:func:`_safe_span`), up to that boundary (the boundaries skipped have nothing to
        # do; nothing changes but the cells). Otherwise one sub-step, its contacts checked.
        any_moved = False
        horizon = next_change
        reach = horizon  # the first boundary at which something changes, arrivals of movers included
        for i in range(n):
            s = a[STATE, i]
            moved[i] = False
            if s == _TO_PICKUP or s == _CARRYING:
                if a[IDX, i] == a[LENGTH, i]:
                    change = t + 1
                elif a[HOLD, i] > t:
                    change = a[HOLD, i]
                else:
                    moved[i] = True
                    any_moved = True
                    arrive = (u + a[LENGTH, i] - a[IDX, i] + speed - 1) // speed
                    reach = min(reach, arrive)
                    continue
            elif s == _LOADING or s == _UNLOADING:
                change = a[HANDLE, i]
            elif s == _BROKEN:
                change = a[BROKEN_UNTIL, i]
            else:
                continue
            horizon = min(horizon, change)
        if not any_moved:
            u = (max(t + 1, horizon)) * speed
            continue
        reach = min(reach, horizon)
        span = _safe_span(a, moved, steps, reach * speed - u, width, radius2)
        if span:
            _jump(a, routes, steps)
            u += span
            continue
        for i in range(n):
            if moved[i]:
                a[CELL, i] = routes[i, a[IDX, i]]
                a[IDX, i] += 1
                a[MOVED, i] += 1
        u += 1
        counted = 0
        involved = 0
        until = t + 1 + p[P_HOLD_STEPS]
        for i in range(n):
            ri = a[CELL, i] // width
            ci = a[CELL, i] - ri * width
            for j in range(i + 1, n):
                if not (moved[i] or moved[j]):
                    continue
                rj = a[CELL, j] // width
                cj = a[CELL, j] - rj * width
                dr = ri - rj
                dc = ci - cj
                now = dr * dr + dc * dc < radius2
                if now and not close[i, j]:
                    mode = _mode(a, i, j, p)
                    if mode != 2:
                        if num_events == events.shape[0]:
                            grown = np.empty((2 * num_events, 4), np.int64)
                            grown[:num_events] = events
                            events = grown
                        events[num_events, 0] = u
                        events[num_events, 1] = i
                        events[num_events, 2] = j
                        events[num_events, 3] = mode
                        num_events += 1
                        counted += 1
                        p[P_CONTACTS] += 1
                        if mode == 0:
                            for b in (i, j):
                                sb = a[STATE, b]
                                if p[P_HOLDERS_ALL] == 1 or sb == _TO_PICKUP or sb == _CARRYING:
                                    start = max(t + 1, a[HOLD, b])
                                    if until > start:
                                        a[HELD, b] += until - start
                                    a[HOLD, b] = max(a[HOLD, b], until)
                close[i, j] = now
        if counted:
            if p[P_UNIT_AMR] == 1:
                # AMRs in this sub-step's counted contacts: the events just written.
                for b in range(n):
                    for e in range(num_events - counted, num_events):
                        if events[e, 1] == b or events[e, 2] == b:
                            involved += 1
                            break
                p[P_TRAFFIC] += involved
            else:
                p[P_TRAFFIC] += counted
