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

With ``jitter > 0`` a candidate's value is its mean over ``samples``
continuations whose timing is perturbed (every AMR held 0 to ``jitter`` steps at
the request's time): a rollout that cannot pick a candidate for what happens in
its one exact future (``benchmarks/rollout_sensitivity.py``), and a smoother
teacher for a learned dispatcher (``warehouse-marl train-dispatcher``).

Lifelong replications (``request.config.lifelong``). A fork knows only the tasks revealed so far and no
future arrival or incident (:meth:`Simulation.fork`), so a continuation ends once those tasks are delivered
(or at the horizon). Both objectives then score a candidate by the *total flow time of the revealed tasks*:
the sum over the fork's tasks of delivery minus release, a task still open at the horizon counted at the
horizon (censored as :mod:`~warehouse_marl.core.measures` censors it); ties go to the continuation that
ends first, then as above. It fits every lifelong primary measure: the mean flow time (Poisson arrivals
and traces) directly, and the pool's throughput, since emptying the revealed work sooner frees the AMRs
(and, in the pool, reveals the replacements) sooner. The candidates are the ``lifelong_candidates``
nearest visible pickups (STD's choice first) unless ``candidates`` is given. A batch request is scored
exactly as before.

It uses information a deployed rule or learned dispatcher does not have (the
simulator as a model of the future, the other AMRs' exact timers), so the
leaderboard marks it as a look-ahead entry (forks per decision).
"""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from warehouse_marl.core import DispatchRequest, Metrics, Simulation
from warehouse_marl.core.compiled import StdContinuations
from warehouse_marl.policies.registry import make_policy

OBJECTIVES = ("makespan", "flow")


DEFAULT_LIFELONG_CANDIDATES = 8
"""Candidates tried per lifelong decision by default: the nearest visible pickups (on 10 training seeds of an
S2A4-P85-like config as good as 16 and better than 2 or 4: ``python benchmarks/lifelong_rollout.py --tune``)."""


def _cost(metrics: Metrics, objective: str, cap: int) -> tuple[int, int]:
    """The objective and its tie-breaker; an undelivered task counts as delivered at ``cap``."""
    flow = int(np.where(metrics.delivery_times >= 0, metrics.delivery_times, cap).sum())
    return (metrics.makespan, flow) if objective == "makespan" else (flow, metrics.makespan)


def lifelong_cost(metrics: Metrics, release: np.ndarray, horizon: int) -> tuple[int, int]:
    """A lifelong continuation's value: the total flow time of the fork's tasks (those revealed at the request),
    an undelivered one counted as delivered at ``horizon``, then the boundary at which the continuation ended.

    Args:
        metrics: The finished fork's metrics.
        release: ``(R,)`` the release time of each revealed task (``request.release_times``).
        horizon: The replication's horizon.
    """
    delivery = metrics.delivery_times[: len(release)]
    flow = int((np.where(delivery >= 0, delivery, horizon) - release).sum())
    return flow, int(metrics.makespan)


class Rollout:
    """Dispatch by rollout: try candidate tasks in forks, finish each under a base policy, keep the best.

    Args:
        base: The base policy: a registered name (``"std"``: the request-free
            fast path :class:`~warehouse_marl.core.compiled.StdContinuations`) or a policy object. A
            stateful base is ``reset`` at the start of every continuation.
        objective: ``"makespan"`` or ``"flow"`` (module docstring).
        candidates: Try only the ``candidates`` nearest pickups (grid steps
            from the requesting AMR) plus the base policy's choice; ``None``: every unassigned task (in a
            lifelong request: ``lifelong_candidates``).
        budget_s: Per-decision CPU budget in seconds (process time): candidates are
            tried nearest first after the base's choice, and the search stops once
            the budget is spent. ``None``: no budget. A decision cut short by the budget
            depends on the machine's speed; such decisions are counted in :attr:`budget_stops`.
        name: The policy's name in results (default ``"rollout"`` or ``"rollout-flow"``).
        jitter: 0: each candidate's value is its one exact continuation. ``J > 0``: the mean of ``samples``
            continuations, in each of which every AMR makes no move for 0 to ``J`` steps from the request's
            time (uniform, each its own draw; STD base only). The draws come from a generator seeded by
            ``seed`` and the request (replication seed, time, AMR), so the policy stays deterministic.
        samples: Continuations per candidate with ``jitter > 0`` (1 without).
        seed: Seed of the jitter draws.
        lifelong_candidates: With ``candidates=None``, the candidates of a lifelong request: the
            ``lifelong_candidates`` nearest visible pickups plus the base's choice (``None``: every visible task).
            Batch requests ignore it.

    Attributes:
        decisions: Requests answered this replication.
        forks: Forks made this replication (one of the request, then one per continuation: per candidate tried,
            times ``samples``).
        budget_stops: Decisions whose search the budget cut short, this replication.
        continuation_steps: Time steps simulated in the continuations, this replication.

    Raises:
        ValueError: An unknown objective, ``candidates < 1`` or ``lifelong_candidates < 1``, a non-positive
            budget, a negative ``jitter``, ``samples < 1``, ``samples > 1`` without jitter, or jitter with a base
            other than STD.
        KeyError: An unknown base policy name (the message lists the known ones).
    """

    def __init__(
        self,
        base: str | object = "std",
        objective: Literal["makespan", "flow"] = "makespan",
        candidates: int | None = None,
        budget_s: float | None = None,
        name: str | None = None,
        jitter: int = 0,
        samples: int = 1,
        seed: int = 0,
        lifelong_candidates: int | None = DEFAULT_LIFELONG_CANDIDATES,
    ):
        if objective not in OBJECTIVES:
            raise ValueError(f"rollout objective must be one of {OBJECTIVES}, got {objective!r}")
        for label, value in (("candidates", candidates), ("lifelong_candidates", lifelong_candidates)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ValueError(f"rollout {label} must be an integer >= 1 or None, got {value!r}")
        if budget_s is not None and not (isinstance(budget_s, (int, float)) and budget_s > 0):
            raise ValueError(f"rollout budget_s must be a number > 0 or None, got {budget_s!r}")
        if isinstance(base, str):
            self.base_name = base
            self.base = None if base == "std" else make_policy(base)
        else:
            if not callable(base):
                raise ValueError(f"rollout base must be a policy name or a callable policy, got {base!r}")
            self.base_name, self.base = getattr(base, "name", type(base).__name__), base
        for label, value, low in (("jitter", jitter, 0), ("samples", samples, 1), ("seed", seed, 0)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"rollout {label} must be an integer >= {low}, got {value!r}")
        if samples > 1 and not jitter:
            raise ValueError(f"rollout samples={samples} needs jitter > 0 (unperturbed continuations are all alike)")
        if jitter and self.base is not None:
            raise ValueError(f"rollout jitter needs the STD base, got base {self.base_name!r}")
        self.jitter, self.samples, self.seed = jitter, samples, seed
        self.objective = objective
        self.candidates = candidates
        self.lifelong_candidates = lifelong_candidates
        self.budget_s = budget_s
        self.name = name or ("rollout" if objective == "makespan" else "rollout-flow")
        self.decisions = self.forks = self.budget_stops = self.continuation_steps = 0

    def reset(self, rng: np.random.Generator) -> None:
        """Start a replication: the counters go back to zero (the policy is deterministic)."""
        self.decisions = self.forks = self.budget_stops = self.continuation_steps = 0

    def candidate_tasks(self, request: DispatchRequest) -> list[int]:
        """The tasks to try, in the order tried: the base's choice first, then nearest pickup first."""
        ids = request.tasks.ids
        order = ids[np.argsort(request.distances_to_pickups(), kind="stable")].tolist()
        if self.base is None:  # STD's choice: the nearest pickup, ties to the lowest id (a stable sort keeps id order)
            first = order[0]
        else:
            choice = self.base(request)
            first = int(getattr(choice, "task", choice))
        limit = self.candidates
        if limit is None and request.config is not None and request.config.lifelong:
            limit = self.lifelong_candidates
        if limit is not None:
            order = order[:limit]
        return [first] + [t for t in order if t != first]

    def _values(self, request: DispatchRequest, root: Simulation):
        """``task -> (objective, tie-breaker)`` of the continuations of ``root`` (the request's fork) after
        dispatching ``task``; each continuation counts as a fork. Compiled (:class:`StdContinuations`) where the
        base is STD and the kernel runs."""
        fast = StdContinuations.of(root) if self.base is None else None
        config, t = request.config, root.time
        if config.lifelong:
            release, horizon = np.asarray(request.release_times, np.int64), config.horizon

            def cost(metrics: Metrics):
                return lifelong_cost(metrics, release, horizon)
        else:
            def cost(metrics: Metrics):
                return _cost(metrics, self.objective, config.max_steps)

        def finish(task: int, delays=None) -> Metrics:
            self.forks += 1
            if fast is not None:
                metrics = fast(task, delays)
            else:
                sim = root.fork()
                if delays is not None:  # the same holds as StdContinuations' delays (tested)
                    sim.hold_until = [max(h, t + int(d)) for h, d in zip(sim.hold_until, delays)]
                sim.dispatch(task)
                metrics = sim.run_std() if self.base is None else sim.run(self.base)
            self.continuation_steps += metrics.makespan - t
            return metrics

        if not self.jitter:
            return lambda task: cost(finish(task))
        rng = np.random.default_rng([self.seed, int(request.seed), int(request.time), int(request.amr)])
        num_amrs = len(request.cells)

        def mean(task: int) -> tuple[float, float]:
            costs = [cost(finish(task, rng.integers(0, self.jitter + 1, num_amrs))) for _ in range(self.samples)]
            return tuple(float(v) for v in np.mean(costs, axis=0))

        return mean

    def candidate_values(self, request: DispatchRequest, tasks: list[int] | None = None) -> dict[int, tuple]:
        """Every candidate's value, the objective then its tie-breaker (lower is better): what the rollout
        compares, for all candidates at once.

        The hook for learning from the rollout (soft labels, :mod:`warehouse_marl.rl.distill`): each task is
        tried as :meth:`__call__` tries it (the same values, so the rollout's choice is their first minimum in
        the order tried), but without the per-decision budget. It does not count as a decision; the forks are
        counted in :attr:`forks` and the steps simulated in :attr:`continuation_steps`.

        Args:
            request: The dispatch request.
            tasks: The tasks to try; default :meth:`candidate_tasks` (the base's choice first).

        Returns:
            ``{task id: (objective, tie-breaker)}`` in the order tried: integers, or with ``jitter`` the means
            over the samples.
        """
        tasks = self.candidate_tasks(request) if tasks is None else list(tasks)
        root = request.fork()
        self.forks += 1
        value = self._values(request, root)
        return {task: value(task) for task in tasks}

    def __call__(self, request: DispatchRequest) -> int:
        self.decisions += 1
        tasks = self.candidate_tasks(request)
        if len(tasks) == 1:
            return tasks[0]
        start = time.process_time()
        root = request.fork()
        self.forks += 1
        value = self._values(request, root)
        best, best_cost = tasks[0], None
        for k, task in enumerate(tasks):
            if self.budget_s is not None and k > 0 and time.process_time() - start > self.budget_s:
                self.budget_stops += 1
                break
            cost = value(task)
            if best_cost is None or cost < best_cost:
                best, best_cost = task, cost
        return best
