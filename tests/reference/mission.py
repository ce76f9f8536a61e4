"""The traffic-free mission's optimum by brute force, for checking ``warehouse_marl.core.mission_solver.solve``."""

from __future__ import annotations

import itertools
import math

from warehouse_marl.core.mission import Mission


def sequence_end(mission: Mission, amr: int, order) -> int:
    """When ``amr`` delivers the last task of ``order`` (the reference's own timeline arithmetic)."""
    time, here = int(mission.avail[amr]), None
    for task in order:
        time += int(mission.lead[amr, task] if here is None else mission.between[here, task])
        time += int(mission.service[task])
        here = task
    return time


def brute_force_makespan(mission: Mission) -> int:
    """The least makespan over every assignment of tasks to AMRs and every order of each AMR's tasks."""
    num_amrs, num_tasks = mission.num_amrs, mission.num_tasks
    best_end = {}  # (amr, tasks) -> least end over the orders of those tasks
    for amr in range(num_amrs):
        for size in range(1, num_tasks + 1):
            for tasks in itertools.combinations(range(num_tasks), size):
                best_end[amr, tasks] = min(sequence_end(mission, amr, order) for order in itertools.permutations(tasks))
    best = math.inf
    for owners in itertools.product(range(num_amrs), repeat=num_tasks):
        ends = [mission.floor]
        for amr in range(num_amrs):
            tasks = tuple(j for j in range(num_tasks) if owners[j] == amr)
            if tasks:
                ends.append(best_end[amr, tasks])
        best = min(best, max(ends))
    return int(best) if num_tasks else mission.floor
