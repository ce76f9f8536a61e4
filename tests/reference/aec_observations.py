"""The AEC env's observations, built from their documented layout with plain Python.

``reference_features`` writes the feature vector entry by entry and
``reference_image`` the image cell by cell, from the env's live simulation;
``tests/test_aec.py`` compares them with the fast builders at every decision.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core import AmrState, TaskKind
from warehouse_marl.envs.aec import IMAGE_CHANNELS, TASK_FEATURES


def reference_features(env, i):
    """The documented feature vector, built entry by entry with plain Python."""
    u = env.unwrapped
    sim, wmap, cfg = u.sim, u.map, u.scenario.config
    height, width = wmap.shape
    t, m, n = sim.time, cfg.num_tasks, cfg.num_amrs
    goals = list(wmap.shelf_cells) + list(wmap.dock_cells)
    dist_scale = max(int(u.routes.field(g).max()) for g in goals)
    unassigned = [not sim.done and sim.assigned[k] < 0 for k in range(m)]
    values = [t / 1000.0, sum(unassigned) / m, sim.num_delivered / m]
    for k in range(n):
        j = (i + k) % n
        row, col = divmod(int(sim.cells[j]), width)
        state = sim.state[j]
        onehot = [1.0 if state == s else 0.0 for s in AmrState if s != AmrState.BROKEN]  # batch: never broken
        held = 1.0 if sim.hold_until[j] > t else 0.0
        route_left = min((len(sim.route[j]) - sim.route_idx[j]) / dist_scale, 1.0)
        handling = max(cfg.load_steps, cfg.unload_steps)
        handling_left = (sim.handling_until[j] - t) / handling if state in (AmrState.LOADING, AmrState.UNLOADING) else 0
        hold_left = min(max(sim.hold_until[j] - t, 0) / cfg.traffic.hold_steps, 1.0)
        task = sim.task_of[j]
        if state == AmrState.TO_PICKUP:
            target = int(sim.tasks.pickup_cells[task])
        elif state in (AmrState.LOADING, AmrState.CARRYING, AmrState.UNLOADING):
            target = int(sim.tasks.dropoff_cells[task])
        else:
            target = int(sim.cells[j])
        trow, tcol = divmod(target, width)
        values += [row / (height - 1), col / (width - 1), *onehot, held, route_left, handling_left, hold_left,
                   trow / (height - 1), tcol / (width - 1)]
    for k in range(u.max_tasks):
        if k >= m or not unassigned[k]:
            values += [0.0] * len(TASK_FEATURES)
            continue
        pickup, drop = int(sim.tasks.pickup_cells[k]), int(sim.tasks.dropoff_cells[k])
        prow, pcol = divmod(pickup, width)
        drow, dcol = divmod(drop, width)
        values += [
            1.0, 1.0 if sim.tasks.kinds[k] == TaskKind.RETRIEVAL else 0.0,
            prow / (height - 1), pcol / (width - 1), drow / (height - 1), dcol / (width - 1),
            u.routes.distance(int(sim.cells[i]), pickup) / dist_scale, u.routes.distance(pickup, drop) / dist_scale,
            t / 1000.0,
        ]
    return np.array(values)


def reference_image(env, i):
    """The documented image, cell by cell."""
    u = env.unwrapped
    sim, wmap = u.sim, u.map
    height, width = wmap.shape
    image = np.zeros((len(IMAGE_CHANNELS), height, width), np.uint8)
    kinds = {"obstacle": 0, "shelf": 2, "dock": 3}
    for r in range(height):
        for c in range(width):
            for name, kind in kinds.items():
                if wmap.kinds[r, c] == kind:
                    image[IMAGE_CHANNELS.index(name), r, c] = 255

    def put(name, cell):
        image[(IMAGE_CHANNELS.index(name), *divmod(int(cell), width))] = 255

    for k in range(len(sim.tasks)):
        if not sim.done and sim.assigned[k] < 0:
            put("waiting_pickup", sim.tasks.pickup_cells[k])
            put("waiting_dropoff", sim.tasks.dropoff_cells[k])
    for j in range(u.num_amrs):
        if j == i:
            put("self", sim.cells[j])
            continue
        put("other_amr", sim.cells[j])
        for cell in sim.remaining_route(j):
            put("other_route", cell)
    return image
