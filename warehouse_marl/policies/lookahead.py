"""Look-ahead dispatch through the simulator: ``make_policy("rollout")`` and ``"rollout-flow"`` (ours).

Bertsekas' rollout: when an AMR asks for a task, every candidate task is
tried in a fork of the simulation (:meth:`DispatchRequest.fork`, built from the
request alone), the replication is finished under a base policy (STD by
default), and the candidate whose finished replication scores best is
dispatched. Because the simulator is deterministic and the base policy's own
choice is always a candidate, the cost of the best continuation can only
fall from one decision to the next: per seed, rollout's objective is never
worse than its base policy's (tested).

Objectives: ``"makespan"`` (the last delivery time, ties broken by the sum of
delivery times) or ``"flow"`` (the sum of delivery times, i.e. the mean flow
time times the task count; ties broken by makespan). Remaining ties go to the
base policy's choice, then to the lower task id.

It uses information a deployed rule or learned dispatcher does not have (the
simulator as a model of the future, the other AMRs' exact timers), so the
leaderboard marks it as a look-ahead entry (forks per decision).
"""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from warehouse_marl.core import DispatchRequest, Metrics, Simulation
from warehouse_marl.policies.registry import make_policy

OBJECTIVES = ("makespan", "flow")


def _cost(metrics: Metrics, objective: str, cap: int) -> tuple[int, int]:
    """The objective and its tie-breaker; an undelivered task counts as delivered at ``cap``."""
    flow = int(np.where(metrics.delivery_times >= 0, metrics.delivery_times, cap).sum())
    return (metrics.makespan, flow) if objective == "makespan" else (flow, metrics.makespan)


class Rollout:
    """Dispatch by rollout: try candidate tasks in forks, finish each under a base policy, keep the best.

    Args:
        base: The base policy: a registered name (``"std"``: the request-free
            fast path :meth:`Simulation.run_std`) or a policy object. A
            stateful base is ``reset`` at the start of every continuation.
        objective: ``"makespan"`` or ``"flow"`` (module docstring).
        candidates: Try only the ``candidates`` nearest pickups (grid steps
            from the requesting AMR) plus the base policy's choice; ``None``: every unassigned task.
        budget_s: Per-decision CPU budget in seconds (process time): candidates are
            tried nearest first after the base's choice, and the search stops once
            the budget is spent. ``None``: no budget. A decision cut short by the budget
            depends on the machine's speed; such decisions are counted in :attr:`budget_stops`.
        name: The policy's name in results (default ``"rollout"`` or ``"rollout-flow"``).

    Attributes:
        decisions: Requests answered this replication.
        forks: Forks made this replication (one of the request, then one per candidate tried).
        budget_stops: Decisions whose search the budget cut short, this replication.

    Raises:
        ValueError: An unknown objective, ``candidates < 1`` or a non-positive budget.
        KeyError: An unknown base policy name (the message lists the known ones).
    """

    def __init__(
        self,
        base: str | object = "std",
        objective: Literal["makespan", "flow"] = "makespan",
        candidates: int | None = None,
        budget_s: float | None = None,
        name: str | None = None,
    ):
        if objective not in OBJECTIVES:
            raise ValueError(f"rollout objective must be one of {OBJECTIVES}, got {objective!r}")
        if candidates is not None and (isinstance(candidates, bool) or not isinstance(candidates, int)
                                       or candidates < 1):
            raise ValueError(f"rollout candidates must be an integer >= 1 or None, got {candidates!r}")
        if budget_s is not None and not (isinstance(budget_s, (int, float)) and budget_s > 0):
            raise ValueError(f"rollout budget_s must be a number > 0 or None, got {budget_s!r}")
        if isinstance(base, str):
            self.base_name = base
            self.base = None if base == "std" else make_policy(base)
        else:
            if not callable(base):
                raise ValueError(f"rollout base must be a policy name or a callable policy, got {base!r}")
            self.base_name, self.base = getattr(base, "name", type(base).__name__), base
        self.objective = objective
        self.candidates = candidates
        self.budget_s = budget_s
        self.name = name or ("rollout" if objective == "makespan" else "rollout-flow")
        self.decisions = self.forks = self.budget_stops = 0

    def reset(self, rng: np.random.Generator) -> None:
        """Start a replication: the counters go back to zero (the policy is deterministic)."""
        self.decisions = self.forks = self.budget_stops = 0

    def _finish(self, sim: Simulation) -> Metrics:
        return sim.run_std() if self.base is None else sim.run(self.base)

    def candidate_tasks(self, request: DispatchRequest) -> list[int]:
        """The tasks to try, in the order tried: the base's choice first, then nearest pickup first."""
        ids = request.tasks.ids
        order = ids[np.argsort(request.distances_to_pickups(), kind="stable")].tolist()
        if self.base is None:  # STD's choice: the nearest pickup, ties to the lowest id (a stable sort keeps id order)
            first = order[0]
        else:
            choice = self.base(request)
            first = int(getattr(choice, "task", choice))
        if self.candidates is not None:
            order = order[: self.candidates]
        return [first] + [t for t in order if t != first]

    def _try(self, root: Simulation, task: int) -> Metrics:
        """The finished replication of a fork of ``root`` (the request's fork) after dispatching ``task``."""
        sim = root.fork()
        sim.dispatch(task)
        self.forks += 1
        return self._finish(sim)

    def candidate_metrics(self, request: DispatchRequest, tasks: list[int] | None = None) -> dict[int, Metrics]:
        """Every candidate's finished replication: the values the rollout compares, for all candidates at once.

        The hook for learning from the rollout (soft labels, :mod:`warehouse_marl.rl.distill`): each task is
        dispatched in a fork of the request and the replication finished under the base policy, as
        :meth:`__call__` does, but without the per-decision budget, and every outcome is returned. It does
        not count as a decision; the forks are counted in :attr:`forks`.

        Args:
            request: The dispatch request.
            tasks: The tasks to try; default :meth:`candidate_tasks` (the base's choice first).

        Returns:
            ``{task id: Metrics}`` in the order tried; :meth:`cost` turns one into the rollout's objective.
        """
        tasks = self.candidate_tasks(request) if tasks is None else list(tasks)
        root = request.fork()
        self.forks += 1
        return {task: self._try(root, task) for task in tasks}

    def cost(self, metrics: Metrics, request: DispatchRequest) -> tuple[int, int]:
        """The rollout's objective of a finished replication, then its tie-breaker (lower is better)."""
        return _cost(metrics, self.objective, request.config.max_steps)

    def __call__(self, request: DispatchRequest) -> int:
        self.decisions += 1
        tasks = self.candidate_tasks(request)
        if len(tasks) == 1:
            return tasks[0]
        start = time.process_time()
        root = request.fork()
        self.forks += 1
        cap = request.config.max_steps
        best, best_cost = tasks[0], None
        for k, task in enumerate(tasks):
            if self.budget_s is not None and k > 0 and time.process_time() - start > self.budget_s:
                self.budget_stops += 1
                break
            cost = _cost(self._try(root, task), self.objective, cap)
            if best_cost is None or cost < best_cost:
                best, best_cost = task, cost
        return best
