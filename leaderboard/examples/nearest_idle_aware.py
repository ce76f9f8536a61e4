"""Example submission: nearest task, avoiding pickups other AMRs are at or heading to.

A complete leaderboard submission (format: ``leaderboard/README.md``). The
rule is STD (the task whose pickup is the fewest grid steps away) plus a
penalty for every other AMR that is near the pickup now, or whose remaining
route ends near it: traffic events happen when AMRs come within 4 ft, so a
pickup crowded by others costs holds.

The two numbers of the rule live in a small JSON "weights" file, to show how a
submission loads its own weights: the harness passes the file's path to
``make_policy`` and never opens it itself. Without ``--weights`` the defaults
below are used. Try it::

    warehouse-marl submit --check leaderboard/examples/nearest_idle_aware.py
    warehouse-marl submit leaderboard/examples/nearest_idle_aware.py --name nearest-idle-aware \\
        --weights leaderboard/examples/nearest_idle_aware.json
"""

from __future__ import annotations

import json

import numpy as np

from warehouse_marl.core import Decision, DispatchRequest

# Chosen on 50 dev seeds per scenario (never the official ones) from penalty 4, 12, 30 x radius 4, 6, 10.
DEFAULTS = {"penalty_steps": 4.0, "radius_ft": 6.0}


class NearestIdleAware:
    """STD with a crowding penalty.

    Args:
        penalty_steps: Grid steps added to a task's distance per other AMR
            near its pickup.
        radius_ft: How near counts as near (Euclidean, cell centres).
    """

    def __init__(self, penalty_steps: float, radius_ft: float):
        self.penalty_steps = float(penalty_steps)
        self.radius2 = float(radius_ft) ** 2

    def __call__(self, request: DispatchRequest) -> Decision:
        distances = request.distances_to_pickups().astype(np.float64)  # (num_tasks,)
        others = [i for i in range(len(request.positions)) if i != request.amr]
        # Where each other AMR is now and where its current route ends: (2 * len(others), 2) (row, col).
        spots = [request.positions[i] for i in others]
        spots += [request.routes[i][-1] if len(request.routes[i]) else request.positions[i] for i in others]
        if spots:
            spots = np.asarray(spots, dtype=np.float64)
            pickups = request.tasks.pickups.astype(np.float64)  # (num_tasks, 2)
            gaps2 = ((pickups[:, None, :] - spots[None, :, :]) ** 2).sum(axis=2)  # (num_tasks, num_spots)
            distances += self.penalty_steps * (gaps2 < self.radius2).sum(axis=1)
        best = int(np.argmin(distances))  # ties: the lowest task id, as STD
        return Decision(task=int(request.tasks.ids[best]))  # no waypoints: the shortest route


def make_policy(weights_path: str | None) -> NearestIdleAware:
    """The submission's entry point: a fresh policy, configured from the weights file if one is given."""
    params = dict(DEFAULTS)
    if weights_path is not None:
        with open(weights_path, encoding="utf-8") as f:
            params.update(json.load(f))
    return NearestIdleAware(params["penalty_steps"], params["radius_ft"])
