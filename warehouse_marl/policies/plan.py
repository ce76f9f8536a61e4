"""Dispatch by an optimal traffic-free plan: ``make_policy("plan")`` (ours).

Every task is known at t = 0, so the whole mission can be optimised offline.
At the first request the policy solves the traffic-free mission
(:func:`~warehouse_marl.core.mission.mission_at`) to optimality
(:func:`~warehouse_marl.core.mission_solver.solve`: which AMR does which tasks, in
which order, to minimise the makespan), then dispatches each requesting AMR
the next task on its list. Traffic makes the realised state drift from the
plan; at every later request the rest of the plan is re-scored on the mission
as it now stands, and the mission is solved again when the plan no longer
reaches that mission's optimum (a plan that still does is optimal, since
traffic only delays: re-solving could not do better). The re-solves are small:
fewer tasks are left each time.

The simulator has no "wait" decision: an AMR whose list is empty while tasks
are left takes the task whose move to the front of its list raises the plan's
makespan least (the other AMRs' lists are then re-planned at their requests).

A solve stopped by ``time_limit_s`` returns its best plan so far (at worst a
greedy list-scheduling plan), which is used and counted in
:attr:`PlanDispatch.unproven`; so is the greedy plan for a mission with more
tasks than the exact solver takes (``MAX_SOLVE_TASKS``, 22). Should the solver
ever raise ``TimeoutError`` (it does not today), the request is answered by
STD and counted in :attr:`PlanDispatch.fallbacks` (``fallback_rate`` in results).

A lifelong replication has no whole mission to plan (tasks keep arriving): the policy refuses its requests.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core import DispatchRequest
from warehouse_marl.core.mission import Mission, greedy_plan, makespan_of, mission_at
from warehouse_marl.core.mission_solver import MAX_SOLVE_TASKS, solve

DEFAULT_TIME_LIMIT_S = 8.0
"""Solver seconds per solve by default (below the leaderboard's 10 s per decision)."""


class PlanDispatch:
    """Follow an optimal traffic-free plan, re-solved when traffic makes it drift.

    Args:
        time_limit_s: Solver time limit per solve, seconds (> 0).
        name: The policy's name in results.

    Raises:
        ValueError: At a request of a lifelong replication (module docstring).

    Attributes:
        decisions: Requests answered, this replication.
        fallbacks: Requests answered by STD because the solver found no plan, this replication.
        solves: Missions solved, this replication.
        unproven: Solves that did not prove their plan optimal (time limit, or too many tasks), this replication.
        solve_s: Wall seconds spent in the solver, this replication.
    """

    name = "plan"

    def __init__(self, time_limit_s: float = DEFAULT_TIME_LIMIT_S, name: str = "plan"):
        if isinstance(time_limit_s, bool) or not isinstance(time_limit_s, (int, float)) or not time_limit_s > 0:
            raise ValueError(f"plan time_limit_s must be a number > 0, got {time_limit_s!r}")
        self.time_limit_s = float(time_limit_s)
        self.name = name
        self.reset(None)

    def reset(self, rng) -> None:
        """Start a replication: forget the plan, zero the counters (the policy is deterministic)."""
        self.decisions = self.fallbacks = self.solves = self.unproven = 0
        self.solve_s = 0.0
        self._lists: dict[int, list[int]] = {}  # simulation AMR -> task ids still to do, in order
        self._target = -1  # the makespan the lists reach, on the mission they were planned for

    def __call__(self, request: DispatchRequest) -> int:
        if request.config is not None and request.config.lifelong:
            raise ValueError("plan dispatches batch replications only (it plans the whole mission); "
                             "this request is from a lifelong one")
        self.decisions += 1
        mission, amrs, task_ids = mission_at(request)
        plan, target = self._remaining(amrs, task_ids), self._target
        if plan is None or makespan_of(mission, plan) != target:
            self.solves += 1
            if mission.num_tasks > MAX_SOLVE_TASKS:  # too many for the exact solver: the greedy plan until then
                self.unproven += 1
                plan = [list(p) for p in greedy_plan(mission)]
                target = makespan_of(mission, plan)
            else:
                try:
                    solution = solve(mission, time_limit=self.time_limit_s)
                except TimeoutError:
                    self.fallbacks += 1
                    self._lists = {}
                    return int(request.tasks.ids[np.argmin(request.distances_to_pickups())])
                self.solve_s += solution.seconds
                self.unproven += not solution.optimal
                plan, target = [list(p) for p in solution.plan], solution.makespan
        k = int(np.flatnonzero(amrs == request.amr)[0])
        if not plan[k]:
            plan = self._insert_front(mission, plan, k)
            target = makespan_of(mission, plan)
        self._store(amrs, task_ids, plan, target)
        return self._lists[int(request.amr)].pop(0)

    # ----------------------------------------------------------------- internals
    def _store(self, amrs, task_ids, plan, target: int) -> None:
        self._lists = {int(a): [int(task_ids[j]) for j in plan[k]] for k, a in enumerate(amrs)}
        self._target = int(target)

    def _remaining(self, amrs: np.ndarray, task_ids: np.ndarray) -> list[list[int]] | None:
        """The stored lists as a plan of the current mission (indices into ``task_ids``), or ``None``."""
        if not self._lists or any(int(a) not in self._lists for a in amrs):
            return None
        index = {int(t): j for j, t in enumerate(task_ids)}
        plan = [[index[t] for t in self._lists[int(a)] if t in index] for a in amrs]
        if sum(map(len, plan)) != len(task_ids):  # some unassigned task is on no list
            return None
        return plan

    @staticmethod
    def _insert_front(mission: Mission, plan: list[list[int]], k: int) -> list[list[int]]:
        """Move to the front of AMR ``k``'s empty list the task whose move raises the makespan least."""
        best, best_cost = None, None
        for owner, tasks in enumerate(plan):
            for pos, j in enumerate(tasks):
                trial = [list(p) for p in plan]
                del trial[owner][pos]
                trial[k] = [j]
                cost = makespan_of(mission, trial)
                if best_cost is None or cost < best_cost:
                    best, best_cost = trial, cost
        return best
