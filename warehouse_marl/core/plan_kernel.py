"""The compiled plan search (numba): a replication dispatched by a plan, and simulated annealing over plans.

A *plan* is each AMR's list of tasks: ``plans[amr, :lengths[amr]]``. Followed from a pending request
(:func:`run_plan`), a requesting AMR takes the first task of its list not yet assigned; an AMR whose list is
spent while tasks are left (traffic changed who finished first) takes the last unassigned task of the longest
remaining list (the first such AMR on a tie): the rule of
:func:`warehouse_marl.evaluation.best_known.follow`, which a test holds it to. :func:`anneal` improves a plan
by simulated annealing, every candidate followed to the end by the kernel of :mod:`.std_kernel` (the same
replication as the Python engine's, tested), from copies of one root state. Its moves and its random numbers
(xorshift64*, :func:`next_random`) are those of the plain Python reference
:class:`warehouse_marl.core.plan_search.PlanSearch` uses without numba, so both find the same plan.

Imported on first use by :func:`warehouse_marl.core.kernel.plan_kernel` (so importing the package never
imports numba); compiled with ``cache=True``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from warehouse_marl.core.kernel_layout import (
    P_DELIVERED,
    P_SPEED,
    P_STATUS,
    P_STOP,
    P_SUBSTEP,
    P_TOTAL,
    STATUS_FALLBACK,
    STATUS_REQUEST,
    T_DELIVERY,
)
from warehouse_marl.core.std_kernel import run

MULTIPLIER = np.uint64(2685821657736338717)
"""xorshift64*'s output multiplier."""
MOVES = 4
"""Kinds of :func:`neighbour` moves, drawn alike."""


@numba.njit(cache=True)
def next_random(state):
    """The next 64-bit draw of the xorshift64* generator whose state is ``state[0]`` (a ``uint64`` array, not 0)."""
    x = state[0]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    state[0] = x
    return x * MULTIPLIER


@numba.njit(cache=True)
def below(state, m):
    """A draw in ``0 .. m - 1`` (the draw's top 53 bits, modulo ``m``)."""
    return np.int64((next_random(state) >> np.uint64(11)) % np.uint64(m))


@numba.njit(cache=True)
def uniform(state):
    """A draw in ``[0, 1)`` (the draw's top 53 bits)."""
    return np.float64(next_random(state) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True)
def plan_choice(amr, plans, lengths, positions, assigned):
    """The task the plan gives ``amr`` now (module docstring); -1 if no list holds an unassigned task."""
    k = positions[amr]
    while k < lengths[amr] and assigned[plans[amr, k]] >= 0:
        k += 1
    positions[amr] = k
    if k < lengths[amr]:
        return plans[amr, k]
    longest, most = -1, 0
    for b in range(plans.shape[0]):
        left = 0
        for i in range(positions[b], lengths[b]):
            if assigned[plans[b, i]] < 0:
                left += 1
        if left > most:
            longest, most = b, left
    if longest < 0:
        return -1
    for i in range(lengths[longest] - 1, -1, -1):
        if assigned[plans[longest, i]] < 0:
            return plans[longest, i]
    return -1


@numba.njit(cache=True)
def run_plan(state, fixed, plans, lengths, positions):
    """Follow the plan from the pending request of ``state`` to the replication's end, in place.

    ``state`` is ``(p, a, routes, queue, close, assigned, per_task)`` and ``fixed`` ``(radius2, incidents,
    target_index, target_dirs, target_dist, neighbours, scratch)``, the arguments of :func:`std_kernel.run
    <warehouse_marl.core.std_kernel.run>`; ``positions`` (per AMR, 0 at the start) is the follower's
    scratch. ``P_STATUS`` says how it ended (``STATUS_FALLBACK``: the plan ran out, or a goal was not in the
    table).
    """
    p, a, routes, queue, close, assigned, per_task = state
    radius2, incidents, target_index, target_dirs, target_dist, neighbours, scratch = fixed
    p[P_STOP] = 1
    while p[P_STATUS] == STATUS_REQUEST:
        task = plan_choice(queue[0], plans, lengths, positions, assigned)
        if task < 0:
            p[P_STATUS] = STATUS_FALLBACK
            return
        run(p, radius2, a, routes, queue, close, assigned, per_task, incidents, target_index, target_dirs,
            target_dist, neighbours, scratch, task)


@numba.njit(cache=True)
def outcome(p, per_task):
    """``(makespan, flow)`` of a finished replication: the last delivery (the time reached, if some task is
    undelivered) and the sum of the delivery times (an undelivered task counted at that time)."""
    delivery = per_task[T_DELIVERY]
    end = p[P_SUBSTEP] // p[P_SPEED]
    last, flow = 0, 0
    for k in range(p[P_TOTAL]):
        d = delivery[k] if delivery[k] >= 0 else end
        last = max(last, d)
        flow += d
    return (last if p[P_DELIVERED] == p[P_TOTAL] else end), flow


@numba.njit(cache=True)
def _copy_state(source, target):
    """Copy the state arrays ``source`` into ``target`` (arrays of the same shapes)."""
    target[0][:] = source[0]
    target[1][...] = source[1]
    target[2][...] = source[2]
    target[3][:] = source[3]
    target[4][...] = source[4]
    target[5][:] = source[5]
    target[6][...] = source[6]


@numba.njit(cache=True)
def evaluate(root, work, fixed, plans, lengths, positions):
    """``(makespan, flow, status)`` of following the plan from ``root`` (unchanged; ``work``: arrays of the same
    shapes, overwritten)."""
    _copy_state(root, work)
    positions[:] = 0
    run_plan(work, fixed, plans, lengths, positions)
    makespan, flow = outcome(work[0], work[6])
    return makespan, flow, work[0][P_STATUS]


@numba.njit(cache=True)
def neighbour(plans, lengths, state):
    """Change the plan in place into a random neighbour, by one of :data:`MOVES` kinds: a task moved to another
    place (any AMR's list), two tasks swapped, a stretch of one AMR's list reversed, or the tails of two AMRs'
    lists exchanged (each keeps its list up to a point and takes the other's rest). The plan must hold at least
    two tasks."""
    n = plans.shape[0]
    total = 0
    for b in range(n):
        total += lengths[b]
    kind = below(state, MOVES)
    first = below(state, total)
    second = below(state, total - 1)
    if second >= first:
        second += 1
    a, i = 0, first
    while i >= lengths[a]:
        i -= lengths[a]
        a += 1
    b, j = 0, second
    while j >= lengths[b]:
        j -= lengths[b]
        b += 1
    if kind == 0:
        task = plans[a, i]
        for k in range(i, lengths[a] - 1):
            plans[a, k] = plans[a, k + 1]
        lengths[a] -= 1
        target = below(state, n)
        at = below(state, lengths[target] + 1)
        for k in range(lengths[target], at, -1):
            plans[target, k] = plans[target, k - 1]
        plans[target, at] = task
        lengths[target] += 1
    elif kind == 1 or (kind == 3 and a == b):
        task = plans[a, i]
        plans[a, i] = plans[b, j]
        plans[b, j] = task
    elif kind == 2:
        other = below(state, lengths[a])
        lo, hi = min(i, other), max(i, other)
        while lo < hi:
            task = plans[a, lo]
            plans[a, lo] = plans[a, hi]
            plans[a, hi] = task
            lo += 1
            hi -= 1
    else:  # a keeps its tasks before i and takes b's from j on; b keeps its before j and takes a's from i on
        tail = plans[a, i:lengths[a]].copy()
        length_a = i + lengths[b] - j
        plans[a, i:length_a] = plans[b, j:lengths[b]]
        plans[b, j:j + len(tail)] = tail
        lengths[b] = j + len(tail)
        lengths[a] = length_a


@numba.njit(cache=True)
def _snapshots(root, rows):
    """Room for ``rows`` copies of a state like ``root``."""
    p, a, routes, queue, close, assigned, per_task = root
    return (np.empty((rows,) + p.shape, p.dtype), np.empty((rows,) + a.shape, a.dtype),
            np.empty((rows,) + routes.shape, routes.dtype), np.empty((rows,) + queue.shape, queue.dtype),
            np.empty((rows,) + close.shape, close.dtype), np.empty((rows,) + assigned.shape, assigned.dtype),
            np.empty((rows,) + per_task.shape, per_task.dtype))


@numba.njit(cache=True)
def _save(work, snaps, r):
    snaps[0][r] = work[0]
    snaps[1][r] = work[1]
    snaps[2][r] = work[2]
    snaps[3][r] = work[3]
    snaps[4][r] = work[4]
    snaps[5][r] = work[5]
    snaps[6][r] = work[6]


@numba.njit(cache=True)
def _load(snaps, r, work):
    work[0][:] = snaps[0][r]
    work[1][...] = snaps[1][r]
    work[2][...] = snaps[2][r]
    work[3][:] = snaps[3][r]
    work[4][...] = snaps[4][r]
    work[5][:] = snaps[5][r]
    work[6][...] = snaps[6][r]


@numba.njit(cache=True)
def _run_recorded(work, fixed, plans, lengths, positions, snaps, spare, owner, amrs, tasks, times, first):
    """:func:`run_plan` from request ``first`` of a trajectory, recording each later request's state before its
    dispatch, its AMR, task and time; the requests made. Row ``r`` of the state goes to the one of ``snaps`` and
    ``spare`` that ``owner[r]`` does not name (so the trajectory it was resumed from keeps its rows)."""
    p, a, routes, queue, close, assigned, per_task = work
    radius2, incidents, target_index, target_dirs, target_dist, neighbours, scratch = fixed
    p[P_STOP] = 1
    r = first
    while p[P_STATUS] == STATUS_REQUEST:
        if r > first:
            if owner[r] == 0:
                _save(work, spare, r)
            else:
                _save(work, snaps, r)
        amr = queue[0]
        task = plan_choice(amr, plans, lengths, positions, assigned)
        if task < 0:
            p[P_STATUS] = STATUS_FALLBACK
            return r
        amrs[r] = amr
        tasks[r] = task
        times[r] = p[P_SUBSTEP] // p[P_SPEED]
        run(p, radius2, a, routes, queue, close, assigned, per_task, incidents, target_index, target_dirs,
            target_dist, neighbours, scratch, task)
        r += 1
    return r


@numba.njit(cache=True)
def _divergence(plans, lengths, amrs, tasks, count, assigned, positions):
    """The first request of a recorded trajectory (``amrs``, ``tasks``, ``count`` requests, from a state whose
    assignment is ``assigned``: overwritten) at which the plan would dispatch another task; ``count`` if none."""
    positions[:] = 0
    for r in range(count):
        task = plan_choice(amrs[r], plans, lengths, positions, assigned)
        if task != tasks[r]:
            return r
        assigned[task] = amrs[r]
    return count


@numba.njit(cache=True)
def work_per_step(n):
    """The work of simulating one step of ``n`` AMRs: one per AMR (its move) and one per pair (its contact
    check), ``n (n + 1) / 2``; the kernel's CPU time is about proportional to it (on the paper's three
    scenarios, 27,000-31,000 a millisecond here)."""
    return n * (n + 1) // 2


@numba.njit(cache=True)
def anneal(root, work, fixed, current, current_lengths, best, best_lengths, costs, spent, until, limit,
           start_temperature, end_ratio, flow_weight, stop_at, state):
    """Simulated annealing over plans while ``spent[0]`` (the work simulated, :func:`work_per_step` per step)
    is below ``until``; the evaluations made.

    Each step follows a random :func:`neighbour` of the current plan (``current``/``current_lengths``) from
    ``root``; the energy is the makespan plus ``flow_weight`` times the flow, accepted if not higher or with
    probability ``exp(-rise / temperature)`` (a draw is made at every step), the temperature falling from
    ``start_temperature`` to ``end_ratio`` of it as ``spent`` goes from 0 to ``limit``. The best plan met
    (least makespan, then flow) is kept in ``best``/``best_lengths``; ``costs`` holds ``[best makespan, best
    flow, current energy]`` (in, out). It stops early once the best makespan is at most ``stop_at``. Calls
    that go on where the last stopped give the same search as one (``spent``, ``costs`` and ``state``, the
    generator's, carry it).

    A candidate is dispatched as the current plan is up to the first request at which the two differ, so its
    replication is resumed from the current plan's recorded state there (the same replication as
    :func:`evaluate` from ``root``, tested), not run again from the root. It costs the work it simulates from
    there: the steps from that request to its end (at least one) times :func:`work_per_step`.
    """
    n = current.shape[0]
    weight = work_per_step(n)
    rows = 1
    for b in range(n):
        rows += current_lengths[b]
    positions = np.zeros(n, np.int64)
    assigned = root[5].copy()
    candidate, candidate_lengths = current.copy(), current_lengths.copy()
    snaps, spare = _snapshots(root, rows), _snapshots(root, rows)
    owner = np.ones(rows, np.int64)  # the current trajectory's row r is in snaps (0) or spare (1)
    owner[0] = 0
    amrs, tasks, times = np.zeros(rows, np.int64), np.zeros(rows, np.int64), np.zeros(rows, np.int64)
    trial_amrs, trial_tasks, trial_times = np.zeros(rows, np.int64), np.zeros(rows, np.int64), np.zeros(rows, np.int64)
    # the current plan's trajectory, recorded: row 0 the root, the later ones in snaps
    _copy_state(root, work)
    _save(work, snaps, 0)
    count = _run_recorded(work, fixed, current, current_lengths, positions, snaps, spare, owner, amrs, tasks, times,
                          0)
    owner[1:] = 0
    current_makespan, current_flow = outcome(work[0], work[6])
    current_end = work[0][P_SUBSTEP] // work[0][P_SPEED]
    evaluations = 0
    while spent[0] < until and costs[0] > stop_at:
        temperature = start_temperature * end_ratio ** (spent[0] / limit)
        candidate[...] = current
        candidate_lengths[:] = current_lengths
        neighbour(candidate, candidate_lengths, state)
        assigned[:] = root[5]
        d = _divergence(candidate, candidate_lengths, amrs, tasks, count, assigned, positions)
        evaluations += 1
        if d == count:
            makespan, flow, status, trial_count, end = current_makespan, current_flow, STATUS_REQUEST, count, current_end
            spent[0] += weight
        else:
            if owner[d] == 0:
                _load(snaps, d, work)
            else:
                _load(spare, d, work)
            positions[:] = 0
            trial_count = _run_recorded(work, fixed, candidate, candidate_lengths, positions, snaps, spare, owner,
                                        trial_amrs, trial_tasks, trial_times, d)
            makespan, flow = outcome(work[0], work[6])
            status = work[0][P_STATUS]
            end = work[0][P_SUBSTEP] // work[0][P_SPEED]
            spent[0] += weight * max(end - times[d], 1)
        draw = uniform(state)
        if status == STATUS_FALLBACK:
            continue
        energy = makespan + flow_weight * flow
        if energy <= costs[2] or draw < math.exp((costs[2] - energy) / temperature):
            current[...] = candidate
            current_lengths[:] = candidate_lengths
            costs[2] = energy
            for r in range(d + 1, trial_count):
                owner[r] = 1 - owner[r]
            amrs[d:trial_count] = trial_amrs[d:trial_count]
            tasks[d:trial_count] = trial_tasks[d:trial_count]
            times[d:trial_count] = trial_times[d:trial_count]
            count, current_makespan, current_flow, current_end = trial_count, makespan, flow, end
            if makespan < costs[0] or (makespan == costs[0] and flow < costs[1]):
                costs[0], costs[1] = makespan, flow
                best[...] = candidate
                best_lengths[:] = candidate_lengths
    return evaluations
