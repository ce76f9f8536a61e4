"""The compiled fast path of :meth:`Simulation.run_std <warehouse_marl.core.sim.Simulation.run_std>` (numba).

Imported only on first use, by :func:`warehouse_marl.core.sim.std_kernel` (so ``import warehouse_marl.core``
never imports numba); importing this module raises ``ImportError`` where numba is not installed, and the
simulator then runs its pure-Python path, with the same results.

:func:`run_std` is the replication from a simulation's state to its end under STD, as one compiled loop over
motion sub-steps: the rules of :mod:`warehouse_marl.core.sim` (and of ``tests/reference/sim.py``, the plain
reference): boundaries (arrivals, handling completions, STD dispatches in queue order, parking), then, sub-step
by sub-step, every travelling AMR that is not held and has route left moves one cell and the pairs ``i < j``
with a mover are checked for new contacts, in pair order, each applied at once by its mode (hold, count,
ignore). A step in which no AMR can move is skipped whole (nothing changes in it but the clock). Routes follow
the route table's stacked next hops (``RouteTable.target_hop``): the kernel runs only on a dense table.

Functions are compiled with ``cache=True`` (the machine code is kept next to this file, in ``__pycache__``, and
reused by later processes).
"""

from __future__ import annotations

import numba
import numpy as np

# Rows of the per-AMR state array (int64, (AMR_ROWS, n)).
CELL, STATE, TASK, IDX, HANDLE, HOLD, PARKED, MOVED, HELD, LENGTH, NEW_ROUTE = range(11)
AMR_ROWS = 11
# Slots of the scalar array (int64): inputs, and outputs written back.
(P_SUBSTEP, P_BOUNDARY_DONE, P_SPEED, P_LOAD, P_UNLOAD, P_MAX_STEPS, P_HOLD_STEPS, P_HOLDERS_ALL, P_HANDLING_MODE,
 P_PARKED_MODE, P_UNIT_AMR, P_WIDTH, P_TRAFFIC, P_CONTACTS, P_DELIVERED, P_UNASSIGNED, P_QUEUE_LEN, P_DONE,
 P_TRUNCATED, P_STATUS) = range(20)
NUM_PARAMS = 20
MODES = ("hold", "count", "ignore")  # contact mode codes 0, 1, 2
STATUS_DONE = 0  # the replication ended (delivered or truncated)
STATUS_FALLBACK = 1  # a goal outside the dense table, or unreachable: the caller runs the Python path instead

_IDLE, _TO_PICKUP, _LOADING, _CARRYING, _UNLOADING, _PARKED = range(6)  # AmrState values


@numba.njit(cache=True)
def _route_to(amr, goal, a, routes, target_index, target_hop, target_dist):
    """Start the shortest route of ``amr`` to ``goal`` in ``routes[amr]``; False if it is not in the table or unreachable."""
    row = target_index[goal]
    if row < 0:
        return False
    src = a[CELL, amr]
    steps = target_dist[row, src]
    if steps < 0:
        return False
    cell = src
    for k in range(steps):
        cell = target_hop[row, cell]
        routes[amr, k] = cell
    a[LENGTH, amr] = steps
    a[IDX, amr] = 0
    a[NEW_ROUTE, amr] = 1
    return True


@numba.njit(cache=True)
def _handle(amr, t, start, a, p, queue, delivery, dropoff_cells, routes, target_index, target_hop, target_dist):
    """Start (``start``) or finish handling at boundary ``t``, chaining zero-length handling; False: fall back."""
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
            if not _route_to(amr, dropoff_cells[task], a, routes, target_index, target_hop, target_dist):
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
            return True


@numba.njit(cache=True)
def _mode(a, i, j, p):
    si, sj = a[STATE, i], a[STATE, j]
    if si == _LOADING or si == _UNLOADING or sj == _LOADING or sj == _UNLOADING:
        return p[P_HANDLING_MODE]
    if si == _PARKED or sj == _PARKED:
        return p[P_PARKED_MODE]
    return 0


@numba.njit(cache=True)
def run_std(p, radius2, a, routes, queue, close, assigned, delivery, pickup_cells, dropoff_cells, target_index,
            target_hop, target_dist):
    """Run the replication to its end under STD, in place; returns ``(events, num_events)``.

    Args:
        p: ``(NUM_PARAMS,) int64`` scalars (the ``P_*`` slots); the state ones are updated, and ``P_STATUS`` says
            how it ended (``STATUS_DONE``, or ``STATUS_FALLBACK``: the state is then partly updated and must be
            discarded).
        radius2: The contact radius squared (float).
        a: ``(AMR_ROWS, n) int64`` per-AMR state (the row constants).
        routes: ``(n, capacity) int64`` each AMR's route cells (the ``LENGTH`` first), walked from ``IDX``.
        queue: ``(n,) int64`` the AMRs asking, in order (``P_QUEUE_LEN`` of them).
        close: ``(n, n) bool`` pairs ``i < j`` closer than the radius now.
        assigned, delivery: per task, the AMR it went to (-1: none) and its delivery time (-1: none).
        pickup_cells, dropoff_cells: per task, flat cells.
        target_index, target_dist, target_hop: the dense route table's (``RouteTable``) arrays.

    Returns:
        ``events``, an ``(E, 4) int64`` array whose first ``num_events`` rows are the new counted contacts
        ``(sub-step, i, j, mode code)`` in order.
    """
    n = a.shape[1]
    m = assigned.shape[0]
    speed = p[P_SPEED]
    width = p[P_WIDTH]
    max_steps = p[P_MAX_STEPS]
    events = np.empty((64, 4), np.int64)
    num_events = 0
    moved = np.zeros(n, np.bool_)
    steps = np.zeros(n, np.int64)
    u = p[P_SUBSTEP]
    while True:
        t = u // speed
        if u - t * speed == 0:
            if p[P_BOUNDARY_DONE] < t:
                p[P_BOUNDARY_DONE] = t
                for i in range(n):
                    s = a[STATE, i]
                    if (s == _TO_PICKUP or s == _CARRYING) and a[IDX, i] == a[LENGTH, i]:
                        if not _handle(i, t, True, a, p, queue, delivery, dropoff_cells, routes, target_index,
                                       target_hop, target_dist):
                            p[P_STATUS] = STATUS_FALLBACK
                            return events, num_events
                for i in range(n):
                    s = a[STATE, i]
                    if (s == _LOADING or s == _UNLOADING) and a[HANDLE, i] == t:
                        if not _handle(i, t, False, a, p, queue, delivery, dropoff_cells, routes, target_index,
                                       target_hop, target_dist):
                            p[P_STATUS] = STATUS_FALLBACK
                            return events, num_events
                if t == 0:
                    q = 0
                    for i in range(n):
                        if a[STATE, i] == _IDLE:
                            queue[q] = i
                            q += 1
                    p[P_QUEUE_LEN] = q
            while True:  # serve: the end, parking, or an STD dispatch for the first queued AMR
                if p[P_DELIVERED] == m:
                    p[P_DONE] = 1
                    p[P_SUBSTEP] = u
                    p[P_STATUS] = STATUS_DONE
                    return events, num_events
                if t >= p[P_MAX_STEPS]:
                    p[P_DONE] = 1
                    p[P_TRUNCATED] = 1
                    p[P_SUBSTEP] = u
                    p[P_STATUS] = STATUS_DONE
                    return events, num_events
                if p[P_QUEUE_LEN] == 0:
                    break
                amr = queue[0]
                for q in range(1, p[P_QUEUE_LEN]):
                    queue[q - 1] = queue[q]
                p[P_QUEUE_LEN] -= 1
                if p[P_UNASSIGNED] == 0:
                    a[STATE, amr] = _PARKED
                    a[PARKED, amr] = t
                    continue
                best, best_dist = -1, 0
                here = a[CELL, amr]
                for k in range(m):
                    if assigned[k] < 0:
                        row = target_index[pickup_cells[k]]
                        if row < 0:
                            p[P_STATUS] = STATUS_FALLBACK
                            return events, num_events
                        d = target_dist[row, here]
                        if best < 0 or d < best_dist:
                            best, best_dist = k, d
                if best_dist < 0:
                    p[P_STATUS] = STATUS_FALLBACK
                    return events, num_events
                assigned[best] = amr
                p[P_UNASSIGNED] -= 1
                a[TASK, amr] = best
                a[STATE, amr] = _TO_PICKUP
                if not _route_to(amr, pickup_cells[best], a, routes, target_index, target_hop, target_dist):
                    p[P_STATUS] = STATUS_FALLBACK
                    return events, num_events
                if a[LENGTH, amr] == 0:
                    if not _handle(amr, t, True, a, p, queue, delivery, dropoff_cells, routes, target_index,
                                   target_hop, target_dist):
                        p[P_STATUS] = STATUS_FALLBACK
                        return events, num_events
        # Motion in step t. Nobody can move: a jump to the next boundary at which something changes (an
        # arrival, the end of a handling or a hold, the cap); nothing happens before it. No pair with a mover
        # can come within the radius in the rest of the step (each coordinate gap shrinks by at most the
        # cells the two move): the rest of the step at once. Otherwise one sub-step.
        any_moved = False
        horizon = max_steps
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
                    continue
            elif s == _LOADING or s == _UNLOADING:
                change = a[HANDLE, i]
            else:
                continue
            if change < horizon:
                horizon = change
        if not any_moved:
            u = (horizon if horizon > t + 1 else t + 1) * speed
            continue
        rest = (t + 1) * speed - u
        for i in range(n):
            steps[i] = 0
            if moved[i]:
                left = a[LENGTH, i] - a[IDX, i]
                steps[i] = rest if rest < left else left
        far = True
        for i in range(n):
            ri = a[CELL, i] // width
            ci = a[CELL, i] - ri * width
            for j in range(i + 1, n):
                e = steps[i] + steps[j]
                if e == 0:
                    continue
                rj = a[CELL, j] // width
                gap_r = abs(ri - rj) - e
                gap_c = abs(ci - (a[CELL, j] - rj * width)) - e
                gap_r = gap_r if gap_r > 0 else 0
                gap_c = gap_c if gap_c > 0 else 0
                if gap_r * gap_r + gap_c * gap_c < radius2:
                    far = False
                    break
            if not far:
                break
        if far:
            for i in range(n):
                if steps[i]:
                    a[IDX, i] += steps[i]
                    a[CELL, i] = routes[i, a[IDX, i] - 1]
                    a[MOVED, i] += steps[i]
            u = (t + 1) * speed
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
                                    start = a[HOLD, b] if a[HOLD, b] > t + 1 else t + 1
                                    if until > start:
                                        a[HELD, b] += until - start
                                    if until > a[HOLD, b]:
                                        a[HOLD, b] = until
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
