"""The ``"features"`` vector of a :class:`~warehouse_marl.core.compiled.CompiledRun`, compiled (numba).

:meth:`FeatureEncoder.encode <warehouse_marl.envs.aec_obs.FeatureEncoder.encode>` calls :func:`encode` for a
compiled run; it writes the same values, float for float, as the numpy encoder does for the equivalent
simulation (``tests/test_compiled.py``): each value is computed in float64, as there, and stored as float32.
Imported on first use only (numba is optional).
"""

from __future__ import annotations

import numba

from warehouse_marl.core import AmrState
from warehouse_marl.core.std_kernel import (
    CELL,
    HANDLE,
    HOLD,
    IDX,
    LENGTH,
    P_DELIVERED,
    P_DONE,
    P_SPEED,
    P_SUBSTEP,
    STATE,
    TASK,
)

# AmrState values as module constants (numba compiles globals in as constants).
_TO_PICKUP, _LOADING = int(AmrState.TO_PICKUP), int(AmrState.LOADING)
_CARRYING, _UNLOADING = int(AmrState.CARRYING), int(AmrState.UNLOADING)


@numba.njit(cache=True)
def encode(out, i, p, a, assigned, pickup_cells, dropoff_cells, target_index, target_dist, static_tasks, scales,
           layout):
    """Write AMR ``i``'s ``"features"`` vector now into ``out`` (float32, zeroed here) and return it.

    Args:
        p, a, assigned: The compiled run's scalars, per-AMR rows and task assignment (``std_kernel``).
        pickup_cells, dropoff_cells, target_index, target_dist: The tasks' cells and the dense route table.
        static_tasks: ``(num_tasks, task features)`` float32, the encoder's never-changing task features.
        scales: float64 ``(row, col, distance, handling, hold)`` scales (the encoder's), then ``TIME_SCALE`` (a divisor).
        layout: int64 ``(amr_start, task_start, amr_features, task_features, width)`` followed by the positions
            in a block of ``row, col, state_0, held, route_left, handling_left, hold_left, target_row,
            target_col`` (AMR block) and ``distance_to_pickup, age`` (task block).
    """
    row_s, col_s, dist_s, handling_s, hold_s, time_div = scales[0], scales[1], scales[2], scales[3], scales[4], scales[5]
    amr_start, task_start, na, nt, width = layout[0], layout[1], layout[2], layout[3], layout[4]
    f_row, f_col, f_state0, f_held, f_route, f_handling, f_hold, f_trow, f_tcol = (
        layout[5], layout[6], layout[7], layout[8], layout[9], layout[10], layout[11], layout[12], layout[13])
    f_dist, f_age = layout[14], layout[15]
    t = p[P_SUBSTEP] // p[P_SPEED]
    done = p[P_DONE] == 1
    num_delivered = p[P_DELIVERED]
    out[:] = 0.0
    m = assigned.shape[0]
    n = a.shape[1]
    free = 0
    if not done:
        for k in range(m):
            if assigned[k] < 0:
                free += 1
    out[0] = t / time_div
    out[1] = free / m
    out[2] = num_delivered / m
    for k in range(n):
        j = (i + k) % n
        base = amr_start + k * na
        cell = a[CELL, j]
        out[base + f_row] = (cell // width) * row_s
        out[base + f_col] = (cell % width) * col_s
        state = a[STATE, j]
        out[base + f_state0 + state] = 1.0
        hold_left = a[HOLD, j] - t
        out[base + f_held] = 1.0 if hold_left > 0 else 0.0
        out[base + f_route] = min((a[LENGTH, j] - a[IDX, j]) * dist_s, 1.0)
        if state == _LOADING or state == _UNLOADING:
            out[base + f_handling] = min((a[HANDLE, j] - t) * handling_s, 1.0)
        out[base + f_hold] = min(max(hold_left, 0) * hold_s, 1.0)
        task = a[TASK, j]
        target = cell
        if state == _TO_PICKUP:
            target = pickup_cells[task]
        elif state == _LOADING or state == _CARRYING or state == _UNLOADING:
            target = dropoff_cells[task]
        out[base + f_trow] = (target // width) * row_s
        out[base + f_tcol] = (target % width) * col_s
    if free:
        here = a[CELL, i]
        for k in range(m):
            if assigned[k] < 0:
                base = task_start + k * nt
                for f in range(nt):
                    out[base + f] = static_tasks[k, f]
                out[base + f_dist] = min(target_dist[target_index[pickup_cells[k]], here] * dist_s, 1.0)
                out[base + f_age] = t / time_div
    return out
