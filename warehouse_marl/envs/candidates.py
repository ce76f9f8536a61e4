"""Per-candidate features of a dispatch request, for a learned dispatcher that scores tasks (numpy only).

:class:`CandidateEncoder` turns a :class:`~warehouse_marl.core.DispatchRequest` into one row of
:data:`CANDIDATE_FEATURES` per unassigned task and one vector of :data:`CONTEXT_FEATURES` for the whole
request. It is the AEC env's information (:class:`~warehouse_marl.envs.aec_obs.FeatureEncoder`: every AMR's
cell, state, route, handling and hold timers, the unassigned tasks), rearranged per task so that a
permutation-equivariant network (one shared scorer per row, :mod:`warehouse_marl.rl.distill`) can rank the
tasks without look-ahead. The plain AEC features give each AMR's position and timers but not what a scorer
needs to compare tasks across AMRs without search: when and where each other AMR will be free, how far that
is from each pickup, how far each drop-off is from the next work. These are derived here from the same
request, with the route table's exact grid distances (one gather each; no simulation, no fork).

Every time is in time steps (grid distance divided by the AMR speed, plus the load and unload steps),
divided by :data:`TIME_UNIT`; coordinates are divided by the map's size. Nothing depends on the map's identity,
so one network serves every map and fleet size of the same kind (the held-out map in
``baselines/distilled/README.md``).

The *hold* features are a free-flow collision check of the candidate's plan against the other AMRs' known
plans, with the traffic rules' contact radius: the requester's hold, route to the pickup, loading, carry and
unloading, sub-step by sub-step, against each other AMR's hold, remaining route, handling and (before its
pickup) its carry and unloading; an AMR that arrives mid-step starts handling at the next step boundary, as
in the simulation. Nothing after an AMR's current task is assumed: its next dispatch decides that. A
*predicted hold* is a new contact there that the rules would make hold the requester
(:class:`~warehouse_marl.core.config.TrafficRules`: both travelling, or a handling or parked AMR where those
contacts hold). Every AMR moves as if nobody were held: no hold is applied, no later dispatch is guessed,
nothing is searched. With two AMRs the first predicted hold is the simulation's, to the sub-step, while the
other's plan lasts (tested); with more, a hold between two others can shift their plans.

A *free* AMR is one that will ask for a task next: its *free time* is the steps until it asks (the rest of its
hold, route and handling and, before the pickup, the carry and both handlings; 0 for an idle or parked AMR),
motion in fractions of a step, and its *free cell* where it will be then (its task's drop-off, or its cell):
:attr:`FreeTimes.steps <warehouse_marl.core.free_times.FreeTimes.steps>` and ``cells`` of
:func:`~warehouse_marl.core.free_times.free_times`, the same phases that time the mission's ``avail`` in
:func:`~warehouse_marl.core.mission.mission_at`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from warehouse_marl.core import AmrState, DispatchRequest, TaskKind
from warehouse_marl.core.free_times import free_times

TIME_UNIT = 100.0
"""Times are time steps divided by this (a task takes about 50 to 90 steps in the paper's scenarios)."""

CANDIDATE_FEATURES = (
    "approach",  # steps from the requesting AMR to the pickup
    "carry",  # steps from the pickup to the drop-off
    "retrieval",  # 1 for a retrieval (shelf to dock), 0 for a storage
    "approach_regret",  # approach minus the smallest approach (0 for STD's choice)
    "is_nearest",  # 1 for STD's choice (nearest pickup, ties to the lowest id)
    "approach_rank",  # rank of the approach among the candidates, 0 (nearest) to 1 (farthest)
    "other_reach",  # earliest step another AMR could reach the pickup (free time + steps from its free cell)
    "approach_minus_other",  # approach minus other_reach (negative: the requester gets there first)
    "others_sooner",  # share of the other AMRs that could reach the pickup before the requester
    "other_nearest",  # steps from the nearest other AMR's free cell to the pickup (its free time ignored)
    "next_nearest",  # steps from the drop-off to the nearest other unassigned pickup
    "next_mean",  # mean steps from the drop-off to the other unassigned pickups
    "carry_minus_max",  # carry minus the longest carry among the candidates (longest-task-first)
    "carry_rank",  # rank of the carry, 0 (longest) to 1 (shortest)
    "finish",  # approach + load + carry + unload: when the requester would be free again
    "finish_minus_others",  # finish minus the latest other AMR's free time
    "pickup_busy",  # share of other AMRs whose cell or next goal is within BUSY_RADIUS ft of the pickup
    "dropoff_busy",  # the same around the drop-off
    "route_near_pickup",  # share of other AMRs whose remaining route passes within BUSY_RADIUS ft of the pickup
    "pickup_row", "pickup_col", "dropoff_row", "dropoff_col",  # divided by the map's height and width
    "holds_approach",  # predicted traffic holds of the requester before the pickup (free-flow check, below)
    "holds_carry",  # the same from the pickup to the drop-off
    "first_hold",  # steps to the first predicted hold (to the drop-off's unload end if none)
)
"""Features of one candidate task, one row per unassigned task (times in :data:`TIME_UNIT`)."""

CONTEXT_FEATURES = (
    "unassigned_fraction",  # unassigned tasks / num_tasks
    "tasks_per_amr",  # unassigned tasks / num_amrs / 10
    "num_amrs",  # num_amrs / 4
    "work_per_amr",  # (every unassigned task's load + carry + unload + the others' free times) / num_amrs
    "others_free_min", "others_free_mean", "others_free_max",  # the other AMRs' free times (0 without others)
    "row", "col",  # the requester's cell, divided by the map's height and width
    "time",  # the request's time
)
"""Features of the whole request (times in :data:`TIME_UNIT`)."""

BUSY_RADIUS = 6.0
"""Radius (ft, Euclidean between cell centres) of the congestion features."""

NO_OTHER_STEPS = 500.0
"""The ``other_reach`` and ``other_nearest`` of a fleet of one (no other AMR): far, in steps."""

_C = {name: k for k, name in enumerate(CANDIDATE_FEATURES)}
_X = {name: k for k, name in enumerate(CONTEXT_FEATURES)}
_HOLDS = ("holds_approach", "holds_carry", "first_hold")
_HOLD_COLUMNS = [_C[name] for name in _HOLDS]
_TRAVEL, _HANDLE, _PARK, _GONE = 0, 1, 2, 3  # what an AMR does at a sub-step of its plan (_hold_rows)


class _Plans:
    """Plans on a time axis of motion sub-steps (index 0: the request's time): per plan and sub-step the flat
    cell (-1: unknown, after the plan) and the activity (:data:`_TRAVEL`, ...). Pieces are appended in order."""

    def __init__(self, count: int, horizon: int):
        self.cells = np.full((count, horizon), -1, np.int64)
        self.kind = np.full((count, horizon), _GONE, np.int8)
        self.at = np.zeros(count, np.int64)

    def add(self, i: int, cells, kind: int, n: int = 1) -> None:
        """Append to plan ``i``: the route ``cells`` (an array), or the one cell ``cells`` for ``n`` sub-steps."""
        start = int(self.at[i])
        if np.ndim(cells):
            n = len(cells)
        stop = min(start + n, self.cells.shape[1])
        if stop > start:
            self.cells[i, start:stop] = cells[: stop - start] if np.ndim(cells) else cells
            self.kind[i, start:stop] = kind
        self.at[i] = start + max(n, 0)

    def wait(self, i: int, cell: int, speed: int) -> None:
        """Append to plan ``i``: standing at ``cell``, still travelling, until the next step boundary (an AMR
        that arrives mid-step starts its handling at the boundary)."""
        self.add(i, cell, _TRAVEL, -(int(self.at[i]) - 1) % speed)


def _route(table, src: int, goal: int) -> np.ndarray:
    """The flat cells of the shortest route from ``src`` to ``goal``, ``src`` left out (cached by the table)."""
    return table.path(int(src), int(goal))[0] if src != goal else np.zeros(0, np.int64)


def _other_plans(request: DispatchRequest, horizon: int) -> _Plans:
    """Each other AMR's known plan (module docstring), cut at ``horizon`` sub-steps: its hold, the rest of its
    route, its handling and, before its pickup, the carry and the unloading. An asking AMR's plan is its cell
    now; a parked AMR stays to the horizon."""
    config, table, t = request.config, request.route_table, int(request.time)
    sp, every, width = config.speed_cells, request.all_tasks, request.map.shape[1]
    others = [k for k in range(len(request.cells)) if k != request.amr]
    plans = _Plans(len(others), horizon)
    for i, k in enumerate(others):
        state, task, here = int(request.states[k]), int(request.task_of[k]), int(request.cells[k])
        hold = max(int(request.hold_until[k]) - t, 0) * sp
        handle = max(int(request.handling_until[k]) - t, 0) * sp
        now = {AmrState.TO_PICKUP: _TRAVEL, AmrState.CARRYING: _TRAVEL, AmrState.LOADING: _HANDLE,
               AmrState.UNLOADING: _HANDLE, AmrState.PARKED: _PARK}.get(state, _GONE)
        plans.add(i, here, now)
        route = request.routes[k]
        route = route[:, 0].astype(np.int64) * width + route[:, 1] if len(route) else np.zeros(0, np.int64)
        if state == AmrState.PARKED:
            plans.add(i, here, _PARK, horizon)
        elif state in (AmrState.TO_PICKUP, AmrState.LOADING):
            pick, drop = int(every.pickup_cells[task]), int(every.dropoff_cells[task])
            if state == AmrState.TO_PICKUP:
                plans.add(i, here, _TRAVEL, hold)
                plans.add(i, route, _TRAVEL)
                plans.wait(i, pick, sp)
                plans.add(i, pick, _HANDLE, config.load_steps * sp)
            else:
                plans.add(i, here, _HANDLE, max(hold, handle))
            plans.add(i, _route(table, pick, drop), _TRAVEL)
            plans.wait(i, drop, sp)
            plans.add(i, drop, _HANDLE, config.unload_steps * sp)
        elif state == AmrState.CARRYING:
            drop = int(every.dropoff_cells[task])
            plans.add(i, here, _TRAVEL, hold)
            plans.add(i, route, _TRAVEL)
            plans.wait(i, drop, sp)
            plans.add(i, drop, _HANDLE, config.unload_steps * sp)
        elif state == AmrState.UNLOADING:
            plans.add(i, here, _HANDLE, max(hold, handle))
    return plans


def _hold_rows(request: DispatchRequest, approach: np.ndarray, carry: np.ndarray) -> np.ndarray:
    """``(M, 3) float32`` the hold features of every candidate (module docstring): holds before the pickup,
    holds from the pickup on, and steps to the first hold / :data:`TIME_UNIT`. ``approach`` and ``carry`` are
    the candidates' grid steps from the requester to the pickup and from the pickup to the drop-off."""
    config, table, rules = request.config, request.route_table, request.config.traffic
    sp, t, a, width = config.speed_cells, int(request.time), int(request.amr), request.map.shape[1]
    tasks = request.tasks
    m = len(tasks.ids)
    src = int(request.cells[a])
    hold = max(int(request.hold_until[a]) - t, 0) * sp
    pickups, drops = tasks.pickup_cells.astype(np.int64), tasks.dropoff_cells.astype(np.int64)
    def boundary(k):  # the step boundary at or after sub-step k
        return -(-k // sp) * sp

    split = boundary(hold + approach.astype(np.int64)) + 1  # the first sub-step of the loading
    ends = boundary(split - 1 + config.load_steps * sp + carry.astype(np.int64)) + config.unload_steps * sp + 1
    out = np.zeros((m, 3), np.float32)
    out[:, 2] = ends / sp / TIME_UNIT
    if len(request.cells) == 1:
        return out
    horizon = int(ends.max())
    ours = _Plans(m, horizon)
    for j in range(m):
        ours.add(j, src, _TRAVEL, 1 + hold)
        ours.add(j, _route(table, src, pickups[j]), _TRAVEL)
        ours.wait(j, int(pickups[j]), sp)
        ours.add(j, int(pickups[j]), _HANDLE, config.load_steps * sp)
        ours.add(j, _route(table, pickups[j], drops[j]), _TRAVEL)
        ours.wait(j, int(drops[j]), sp)
        ours.add(j, int(drops[j]), _HANDLE, config.unload_steps * sp)
    theirs = _other_plans(request, horizon)
    r1, c1 = np.divmod(ours.cells, width)
    r2, c2 = np.divmod(theirs.cells, width)
    d2 = (r1[:, None] - r2[None]) ** 2 + (c1[:, None] - c2[None]) ** 2  # (M, K, T)
    known = (ours.cells >= 0)[:, None] & (theirs.cells >= 0)[None]
    close = known & (d2 < rules.radius_ft**2)
    new = close[:, :, 1:] & ~close[:, :, :-1]
    a_kind, b_kind = ours.kind[:, None, 1:], theirs.kind[None, :, 1:]
    handling = (a_kind == _HANDLE) | (b_kind == _HANDLE)
    parked = (a_kind == _PARK) | (b_kind == _PARK)
    holds = np.where(handling, rules.handling_contacts == "hold",
                     np.where(parked, rules.parked_contacts == "hold", b_kind == _TRAVEL))
    held_at = (new & holds & ((rules.holders == "all") | (a_kind == _TRAVEL))).any(axis=1)  # (M, T - 1)
    steps = np.arange(1, horizon)
    out[:, 0] = (held_at & (steps < split[:, None])).sum(axis=1)
    out[:, 1] = (held_at & (steps >= split[:, None])).sum(axis=1)
    first = np.where(held_at.any(axis=1), held_at.argmax(axis=1) + 1, ends)
    out[:, 2] = first / sp / TIME_UNIT
    return out


def _rank(values: np.ndarray) -> np.ndarray:
    """Each value's rank among ``values`` (stable), scaled to 0..1."""
    m = len(values)
    ranks = np.empty(m, np.float32)
    ranks[np.argsort(values, kind="stable")] = np.arange(m, dtype=np.float32)
    return ranks / max(m - 1, 1)


class CandidateEncoder:
    """The per-candidate rows and the context vector of a dispatch request (module docstring).

    One encoder serves any map, fleet and request (it keeps nothing between requests).

    Args:
        features: The candidate features to give, by name, in this order (default: every one of
            :data:`CANDIDATE_FEATURES`; a model lists the ones it was trained on).

    Attributes:
        features: The candidate features given, in order.
        num_features: Their count (the width of :meth:`encode`'s rows).
        num_context: The count of :data:`CONTEXT_FEATURES`.

    Raises:
        ValueError: An unknown or repeated feature name (the message names it).
    """

    num_context = len(CONTEXT_FEATURES)

    def __init__(self, features: Sequence[str] | None = None):
        self.features = tuple(CANDIDATE_FEATURES if features is None else features)
        for name in self.features:
            if name not in _C:
                raise ValueError(f"unknown candidate feature {name!r} (known: {', '.join(CANDIDATE_FEATURES)})")
        if len(set(self.features)) != len(self.features):
            raise ValueError(f"candidate features repeat a name: {list(self.features)}")
        self.num_features = len(self.features)
        self._columns = np.array([_C[name] for name in self.features], np.int64)
        self._holds = any(name in _HOLDS for name in self.features)

    def encode(self, request: DispatchRequest) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The request's candidates.

        Returns:
            ``(task_ids, rows, context)``: ``(M,) int64`` the unassigned task ids (the request's order),
            ``(M, num_features) float32`` one row of the encoder's :attr:`features` each, and
            ``(num_context,) float32`` the :data:`CONTEXT_FEATURES`.
        """
        config, table, wmap = request.config, request.route_table, request.map
        free_at = free_times(request)
        free, free_cells = free_at.steps, free_at.cells
        speed, load, unload = float(config.speed_cells), config.load_steps, config.unload_steps
        tasks = request.tasks
        ids = tasks.ids.astype(np.int64)
        m, n, a = len(ids), len(request.cells), int(request.amr)
        height, width = wmap.shape
        pickups, drops = tasks.pickup_cells, tasks.dropoff_cells
        approach_cells = table.distances(pickups, int(request.cells[a]))  # (M,)
        carry_cells = table.distances(drops, pickups)  # (M,) elementwise: pickup j to drop-off j
        approach, carry = approach_cells / speed, carry_cells / speed
        rows = np.zeros((m, len(CANDIDATE_FEATURES)), np.float32)
        rows[:, _C["approach"]] = approach
        rows[:, _C["carry"]] = carry
        rows[:, _C["retrieval"]] = tasks.kinds == TaskKind.RETRIEVAL
        rows[:, _C["approach_regret"]] = approach - approach.min()
        rows[int(np.argmin(approach)), _C["is_nearest"]] = 1.0
        rows[:, _C["approach_rank"]] = _rank(approach)
        others = [k for k in range(n) if k != a]
        if others:
            near = table.distances(pickups[None, :], free_cells[others][:, None]) / speed  # (n - 1, M)
            reach = free[others][:, None] + near
            other_reach, other_nearest = reach.min(axis=0), near.min(axis=0)
            rows[:, _C["others_sooner"]] = (reach < approach).mean(axis=0)
            others_free = free[others]
        else:
            other_reach = other_nearest = np.full(m, NO_OTHER_STEPS)
            others_free = np.zeros(1)
        rows[:, _C["other_reach"]] = other_reach
        rows[:, _C["approach_minus_other"]] = approach - other_reach
        rows[:, _C["other_nearest"]] = other_nearest
        if m > 1:  # (M, M) steps from drop-off j (row) to pickup i (column), the diagonal left out
            onward = table.distances(pickups[None, :], drops[:, None]) / speed
            np.fill_diagonal(onward, np.inf)
            rows[:, _C["next_nearest"]] = onward.min(axis=1)
            np.fill_diagonal(onward, 0.0)
            rows[:, _C["next_mean"]] = onward.sum(axis=1) / (m - 1)
        rows[:, _C["carry_minus_max"]] = carry - carry.max()
        rows[:, _C["carry_rank"]] = _rank(-carry)
        finish = approach + load + carry + unload
        rows[:, _C["finish"]] = finish
        rows[:, _C["finish_minus_others"]] = finish - others_free.max()
        times = (_C["approach"], _C["carry"], _C["approach_regret"], _C["other_reach"], _C["approach_minus_other"],
                 _C["other_nearest"], _C["next_nearest"], _C["next_mean"], _C["carry_minus_max"], _C["finish"],
                 _C["finish_minus_others"])
        rows[:, times] /= TIME_UNIT
        pick_rc, drop_rc = tasks.pickups.astype(np.float32), tasks.dropoffs.astype(np.float32)
        if others:
            goals = []  # each other AMR's cell and next goal (pickup or drop-off), as (row, col)
            for k in others:
                goals.append(request.positions[k])
                if len(request.routes[k]):
                    goals.append(request.routes[k][-1])
            goals = np.asarray(goals, np.float32)  # (G, 2)
            r2 = BUSY_RADIUS**2
            busy_p = ((pick_rc[:, None, :] - goals[None]) ** 2).sum(-1) < r2  # (M, G)
            busy_d = ((drop_rc[:, None, :] - goals[None]) ** 2).sum(-1) < r2
            rows[:, _C["pickup_busy"]] = np.minimum(busy_p.sum(1) / len(others), 1.0)
            rows[:, _C["dropoff_busy"]] = np.minimum(busy_d.sum(1) / len(others), 1.0)
            near_route = np.zeros(m, np.float32)
            for k in others:
                route = request.routes[k]
                if len(route):
                    d2 = ((pick_rc[:, None, :] - route[None].astype(np.float32)) ** 2).sum(-1)  # (M, L)
                    near_route += d2.min(axis=1) < r2
            rows[:, _C["route_near_pickup"]] = near_route / len(others)
        rows[:, _C["pickup_row"]] = pick_rc[:, 0] / max(height - 1, 1)
        rows[:, _C["pickup_col"]] = pick_rc[:, 1] / max(width - 1, 1)
        rows[:, _C["dropoff_row"]] = drop_rc[:, 0] / max(height - 1, 1)
        rows[:, _C["dropoff_col"]] = drop_rc[:, 1] / max(width - 1, 1)

        context = np.zeros(self.num_context, np.float32)
        context[_X["unassigned_fraction"]] = m / config.num_tasks
        context[_X["tasks_per_amr"]] = m / n / 10.0
        context[_X["num_amrs"]] = n / 4.0
        context[_X["work_per_amr"]] = ((carry.sum() + m * (load + unload) + free[others].sum()) / n) / TIME_UNIT
        context[_X["others_free_min"]] = others_free.min() / TIME_UNIT
        context[_X["others_free_mean"]] = others_free.mean() / TIME_UNIT
        context[_X["others_free_max"]] = others_free.max() / TIME_UNIT
        context[_X["row"]] = request.positions[a, 0] / max(height - 1, 1)
        context[_X["col"]] = request.positions[a, 1] / max(width - 1, 1)
        context[_X["time"]] = request.time / TIME_UNIT
        if self._holds:
            rows[:, _HOLD_COLUMNS] = _hold_rows(request, approach_cells, carry_cells)
        return ids, rows[:, self._columns], context


__all__ = ["BUSY_RADIUS", "CANDIDATE_FEATURES", "CONTEXT_FEATURES", "NO_OTHER_STEPS", "TIME_UNIT",
           "CandidateEncoder"]
