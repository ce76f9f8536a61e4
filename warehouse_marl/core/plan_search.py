"""Plans searched from one pending request: each AMR's task list, followed to the end and improved by annealing.

A plan (``list[list[int]]``: per AMR, the tasks it is to take, in order) is followed by :func:`plan_choice`'s
rule: a requesting AMR takes the first task of its list not yet assigned, and an AMR whose list is spent while
tasks are left takes the last unassigned task of the longest remaining list (the first such AMR on a tie).
:class:`PlanSearch` holds one request's state and follows or anneals plans from it: on the compiled kernel
(:mod:`.plan_kernel`) where :meth:`CompiledRun.supports <warehouse_marl.core.compiled.CompiledRun.supports>`
holds, else by the plain Python reference here (forks of the Python engine, the same moves and random numbers),
which finds the same plans (tested). A replication is a pure function of its state and choices, so a plan's
value from a request is exactly what dispatching by it from there gives. Each plan evaluated counts as a fork
in :func:`~warehouse_marl.core.forks.fork_count` (it continues a copy of the request's state, as a rollout's
continuation does).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from warehouse_marl.core.compiled import CompiledRun
from warehouse_marl.core.forks import count_fork
from warehouse_marl.core.kernel import compiled_kernel, kernel_state, plan_kernel
from warehouse_marl.core.kernel_layout import P_STATUS, STATUS_REQUEST, T_DISPATCH
from warehouse_marl.core.replication import open_replication
from warehouse_marl.core.sim import Simulation

MASK, MULTIPLIER = (1 << 64) - 1, 2685821657736338717  # xorshift64*'s, as plan_kernel draws it
MOVES = 4  # plan_kernel.MOVES (imported here without numba)
WORK_PER_MS = 25_000
"""Units of the annealing's work (steps simulated times AMRs plus pairs of AMRs) the compiled kernel does in a
millisecond of CPU on the machine the defaults were set on (27,000-31,000 on the paper's three scenarios, with
what it does besides): the conversion of a budget in nominal milliseconds into work."""
CHUNK = 25_000
"""Units of work between two reads of the clock under a time budget (about a millisecond)."""


def plan_choice(amr: int, plan: Sequence[Sequence[int]], assigned: np.ndarray) -> int:
    """The task ``plan`` gives ``amr`` now (module docstring), ``assigned`` being each task's AMR (-1: none);
    -1 if no list holds an unassigned task."""
    for task in plan[amr]:
        if assigned[task] < 0:
            return int(task)
    left = [[t for t in tasks if assigned[t] < 0] for tasks in plan]
    longest = max(range(len(plan)), key=lambda b: (len(left[b]), -b))
    return int(left[longest][-1]) if left[longest] else -1


def follow_plan(replication, plan: Sequence[Sequence[int]]) -> list[int]:
    """Dispatch ``replication`` (an open :class:`~warehouse_marl.core.replication.Replication`) by ``plan`` to its
    end; the tasks dispatched, in order.

    Raises:
        ValueError: A request finds no unassigned task in the plan (the plan does not hold every task left).
    """
    sequence = []
    while (amr := replication.requesting_amr) is not None:
        task = plan_choice(amr, plan, replication.assigned)
        if task < 0:
            raise ValueError(f"the plan {plan!r} holds no unassigned task for AMR {amr}'s request at time "
                             f"{replication.time}")
        sequence.append(task)
        replication.dispatch(task)
    return sequence


class _Random:
    """xorshift64*, as :func:`warehouse_marl.core.plan_kernel.next_random` draws it."""

    def __init__(self, seed: int):
        self.state = seed & MASK or 1

    def next(self) -> int:
        x = self.state
        x ^= x >> 12
        x ^= (x << 25) & MASK
        x ^= x >> 27
        self.state = x
        return (x * MULTIPLIER) & MASK

    def below(self, m: int) -> int:
        return (self.next() >> 11) % m

    def uniform(self) -> float:
        return float(self.next() >> 11) * (1.0 / 9007199254740992.0)


def _neighbour(plan: list[list[int]], rng: _Random) -> None:
    """:func:`warehouse_marl.core.plan_kernel.neighbour` on lists, in place, with the same draws."""
    n = len(plan)
    total = sum(len(p) for p in plan)
    kind, first, second = rng.below(MOVES), rng.below(total), rng.below(total - 1)
    second += second >= first

    def where(k):
        a = 0
        while k >= len(plan[a]):
            k -= len(plan[a])
            a += 1
        return a, k

    (a, i), (b, j) = where(first), where(second)
    if kind == 0:
        task = plan[a].pop(i)
        target = rng.below(n)
        plan[target].insert(rng.below(len(plan[target]) + 1), task)
    elif kind == 1 or (kind == 3 and a == b):
        plan[a][i], plan[b][j] = plan[b][j], plan[a][i]
    elif kind == 2:
        lo, hi = sorted((i, rng.below(len(plan[a]))))
        plan[a][lo:hi + 1] = plan[a][lo:hi + 1][::-1]
    else:
        plan[a], plan[b] = plan[a][:i] + plan[b][j:], plan[b][:j] + plan[a][i:]


class PlanSearch:
    """Plans followed and annealed from the pending request of ``sim`` (a fork at a request: it is not changed).

    Args:
        sim: A :class:`~warehouse_marl.core.sim.Simulation` with a pending request (a batch replication's).
        compiled: ``None``: the compiled kernel where it can run, else the Python reference; ``False``: the
            Python reference.

    Attributes:
        compiled: Whether the kernel runs the plans.
        unassigned: The task ids not yet assigned at the request (a plan holds each exactly once).
    """

    def __init__(self, sim: Simulation, compiled: bool | None = None):
        if sim.requesting_amr is None:
            raise ValueError("PlanSearch needs a simulation at a pending request")
        self._sim = sim
        self.num_amrs = len(sim.state)
        self.unassigned = [int(t) for t in np.flatnonzero(sim.assigned < 0)]
        self.compiled = compiled is not False and CompiledRun.supports(sim)
        if self.compiled:
            self._engine = compiled_kernel()
            state = kernel_state(sim, self._engine)
            state.forget_future()
            state.p[P_STATUS] = STATUS_REQUEST
            args = state._args
            self._kernel = plan_kernel()
            self._root = (args[0], *args[2:8])
            self._fixed = (args[1], *args[8:])
            self._work = tuple(x.copy() for x in self._root)

    def _arrays(self, plan: Sequence[Sequence[int]]) -> tuple[np.ndarray, np.ndarray]:
        plans = np.zeros((self.num_amrs, max(len(self.unassigned), 1)), np.int64)
        lengths = np.zeros(self.num_amrs, np.int64)
        for amr, tasks in enumerate(plan):
            plans[amr, : len(tasks)] = tasks
            lengths[amr] = len(tasks)
        return plans, lengths

    def check(self, plan: Sequence[Sequence[int]]) -> list[list[int]]:
        """``plan`` as lists of ints, one per AMR.

        Raises:
            ValueError: Not one list per AMR, or not every unassigned task exactly once.
        """
        plan = [[int(t) for t in tasks] for tasks in plan]
        if len(plan) != self.num_amrs or sorted(t for tasks in plan for t in tasks) != self.unassigned:
            raise ValueError(f"a plan needs one list per AMR ({self.num_amrs}) holding every unassigned task "
                             f"{self.unassigned} once, got {plan!r}")
        return plan

    def std_plan(self) -> list[list[int]]:
        """The plan STD dispatches from the request: each AMR's tasks in the order STD gives them (followed, it
        gives STD's replication)."""
        count_fork()
        if self.compiled:
            work = tuple(x.copy() for x in self._root)
            p, a, routes, queue, close, assigned, per_task = work
            self._engine.run(p, self._fixed[0], a, routes, queue, close, assigned, per_task,
                                        *self._fixed[1:], -1)
            dispatch = per_task[T_DISPATCH]
        else:
            fork = self._sim._copy()
            fork.run_std()
            assigned, dispatch = fork.assigned, fork.dispatch_time
        plan: list[list[int]] = [[] for _ in range(self.num_amrs)]
        for task in sorted(self.unassigned, key=lambda t: (dispatch[t], t)):
            plan[int(assigned[task])].append(task)
        return plan

    def evaluate(self, plan: Sequence[Sequence[int]]) -> tuple[int, int]:
        """``(makespan, flow)`` of following ``plan`` from the request (flow: the sum of the delivery times)."""
        plan = self.check(plan)
        count_fork()
        if self.compiled:
            plans, lengths = self._arrays(plan)
            makespan, flow, _ = self._kernel.evaluate(self._root, self._work, self._fixed, plans, lengths,
                                                      np.zeros(self.num_amrs, np.int64))
            return int(makespan), int(flow)
        return self._python_evaluate(plan)

    def _python_evaluate(self, plan: list[list[int]]) -> tuple[int, int]:
        return self._python_trajectory(plan)[:2]

    def _python_trajectory(self, plan: list[list[int]]):
        """``(makespan, flow, requests, end)`` of following ``plan`` on a copy of the request's state (Python
        engine): ``requests`` is each request's ``(AMR, task, time)``, ``end`` the time the replication ended."""
        run = open_replication(self._sim._copy())
        requests = []
        while (amr := run.requesting_amr) is not None:
            task = plan_choice(amr, plan, run.assigned)
            requests.append((amr, task, run.time))
            run.dispatch(task)
        metrics = run.metrics()
        return int(metrics.makespan), int(np.asarray(metrics.delivery_times).sum()), requests, run.time

    def anneal(self, plan: Sequence[Sequence[int]], work: int, seed: int, start_temperature: float = 3.0,
               end_ratio: float = 0.02, flow_weight: float = 0.0, stop_at: int = -1,
               budget_s: float | None = None):
        """Simulated annealing from ``plan`` for ``work`` units of simulation: ``(best plan, (makespan, flow),
        evaluations, stopped)``.

        Each candidate is a random neighbour of the current plan (a task moved, two swapped, a stretch of one
        list reversed, or two lists' tails exchanged), accepted by the Metropolis rule on the makespan plus
        ``flow_weight`` times the flow, at a temperature falling geometrically from ``start_temperature`` to
        ``end_ratio`` of it as the budget is spent. A candidate is simulated from the first request at which
        it dispatches otherwise than the current plan, and costs the steps from there to its end times the
        AMRs plus their pairs (:func:`warehouse_marl.core.plan_kernel.work_per_step`): a budget about
        proportional to the CPU time it takes (:data:`WORK_PER_MS`) that depends on nothing but the request
        and the seed. The best plan is the one of least (makespan, flow) met (``plan`` itself first). The moves come
        from xorshift64* seeded by ``seed``. It stops early once the best makespan is at most ``stop_at``, or
        (``stopped`` True) once ``budget_s`` CPU seconds are spent, checked every :data:`CHUNK` units of work (the
        search up to there is that of the whole budget).
        """
        plan = self.check(plan)
        clock = time.process_time
        start = clock()
        makespan, flow = self.evaluate(plan)
        costs = np.array([makespan, flow, makespan + flow_weight * flow], np.float64)
        spent = np.zeros(1, np.int64)
        if sum(map(len, plan)) < 2 or work <= 0:
            return plan, (makespan, flow), 1, False
        if self.compiled:
            current, current_lengths = self._arrays(plan)
            best, best_lengths = current.copy(), current_lengths.copy()
            state = np.array([seed & MASK or 1], np.uint64)

            def run(until):
                return self._kernel.anneal(self._root, self._work, self._fixed, current, current_lengths, best,
                                           best_lengths, costs, spent, until, work, float(start_temperature),
                                           float(end_ratio), float(flow_weight), int(stop_at), state)
        else:
            rng, lists = _Random(seed), {"current": plan, "best": plan}

            def run(until):
                return self._python_steps(lists, costs, spent, until, work, start_temperature, end_ratio,
                                          flow_weight, stop_at, rng)
        evaluations, stopped = 1, False
        while spent[0] < work and costs[0] > stop_at:
            evaluations += run(work if budget_s is None else min(work, int(spent[0]) + CHUNK))
            if budget_s is not None and spent[0] < work and clock() - start > budget_s:
                stopped = True
                break
        count_fork(evaluations - 1)  # the first is evaluate's
        if self.compiled:
            result = [best[a, : best_lengths[a]].tolist() for a in range(self.num_amrs)]
        else:
            result = lists["best"]
        return result, (int(costs[0]), int(costs[1])), evaluations, stopped

    def _python_steps(self, lists, costs, spent, until, limit, start_temperature, end_ratio, flow_weight, stop_at,
                      rng) -> int:
        """:func:`warehouse_marl.core.plan_kernel.anneal` in plain Python (each plan followed from the request on
        the Python engine, its cost counted from the request at which it leaves the current plan)."""
        evaluations = 0
        root_assigned = self._sim.assigned
        _, _, requests, _ = self._python_trajectory(lists["current"])
        while spent[0] < until and costs[0] > stop_at:
            temperature = start_temperature * end_ratio ** (spent[0] / limit)
            candidate = [list(p) for p in lists["current"]]
            _neighbour(candidate, rng)
            assigned, diverge = root_assigned.copy(), len(requests)
            for r, (amr, task, _) in enumerate(requests):
                if plan_choice(amr, candidate, assigned) != task:
                    diverge = r
                    break
                assigned[task] = amr
            makespan, flow, trial_requests, trial_end = self._python_trajectory(candidate)
            steps = 1 if diverge == len(requests) else max(trial_end - requests[diverge][2], 1)
            spent[0] += steps * self.num_amrs * (self.num_amrs + 1) // 2
            evaluations += 1
            draw = rng.uniform()
            energy = makespan + flow_weight * flow
            if energy <= costs[2] or draw < math.exp((costs[2] - energy) / temperature):
                lists["current"], costs[2], requests = candidate, energy, trial_requests
                if (makespan, flow) < (costs[0], costs[1]):
                    costs[0], costs[1] = makespan, flow
                    lists["best"] = candidate
        return evaluations
