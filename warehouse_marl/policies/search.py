"""Dispatch by a plan searched at every request: ``make_policy("search")`` (ours).

The policy keeps a plan of the tasks left (each AMR's task list, :mod:`warehouse_marl.core.plan_search`). At
every request it forks the simulation, improves the plan by simulated annealing, every candidate plan followed
to the replication's end in the fork (with traffic, on the compiled kernel), and dispatches the requesting AMR
the task the best plan gives it; the rest of the plan is carried to the next request, where the search goes
on from it. A candidate is simulated only from the first request at which it leaves the current plan. At the
first request the plan is STD's own (each AMR's tasks in the order STD would give them).

Because a batch replication is a pure function of its state and choices, the carried plan, followed from the
next request, gives exactly the makespan it was found with: the best makespan found can only fall from one
request to the next, and the replication ends at the last one's. So the policy is never worse than STD on a
seed (tested), and it is deterministic: the search's moves come from a generator seeded by the request
(replication seed, time, AMR), and its budget is an amount of simulation, not a time.

The budget is given in nominal milliseconds: ``opening_ms`` at each request at time 0 (every AMR's first,
where the whole plan is laid), ``budget_ms`` at each later one. A millisecond is
:data:`~warehouse_marl.core.plan_search.WORK_PER_MS` units of work (steps simulated times the AMRs plus their
pairs), about what the kernel simulates in a millisecond of CPU on the machine the defaults were set on: the
same budget gives the same dispatch on every machine, in more or less time (the leaderboard's compute column
is the time measured). ``time_limit_s`` caps a decision's CPU time as well (a decision cut short then depends
on the machine's speed: counted in :attr:`SearchDispatch.budget_stops`).

Like ``rollout`` it uses the simulator as a model of the future (the leaderboard marks it as a look-ahead
entry). A lifelong replication has no whole mission to plan: the policy refuses its requests.
"""

from __future__ import annotations

from warehouse_marl.core import DispatchRequest
from warehouse_marl.core.plan_search import WORK_PER_MS, PlanSearch, plan_choice

DEFAULT_OPENING_MS = 120.0
"""The budget of each request at time 0 by default, nominal milliseconds."""

DEFAULT_BUDGET_MS = 15.0
"""The budget of each later request by default, nominal milliseconds."""

DEFAULT_FLOW_WEIGHT = 0.05
"""The annealing's weight on the flow by default (chosen on 24 dev seeds of S2A4 among 0.0005 to 0.1:
``python benchmarks/search_dispatch.py --tune --seeds 24 --scenario S2A4-v0``)."""


class SearchDispatch:
    """Dispatch by the best plan an annealing search finds at each request (module docstring).

    Args:
        opening_ms: The search's budget at each request at time 0, nominal milliseconds (>= 0).
        budget_ms: Its budget at each later request, nominal milliseconds (>= 0).
        time_limit_s: A cap on a decision's CPU time in seconds (process time), checked about every millisecond;
            ``None``: none (the decision depends only on the request).
        start_temperature: The annealing's temperature at each request's start, in time steps of makespan.
        end_ratio: Its temperature at the end of each request's search, as a share of the start's.
        flow_weight: The annealing's weight on the flow (the sum of delivery times) beside the makespan.
        seed: Seed of the search's moves (with the request's replication seed, time and AMR).
        name: The policy's name in results.

    Attributes:
        decisions: Requests answered this replication.
        evaluations_made: Plans evaluated this replication.
        budget_stops: Decisions whose search ``time_limit_s`` cut short, this replication.
        planned: The best makespan found at each request, this replication (it never rises).

    Raises:
        ValueError: A negative budget, a time limit that is not > 0, a temperature <= 0, an end ratio outside
            (0, 1], a negative flow weight, or (at a request) a lifelong replication.
    """

    def __init__(self, opening_ms: float = DEFAULT_OPENING_MS, budget_ms: float = DEFAULT_BUDGET_MS,
                 time_limit_s: float | None = None, start_temperature: float = 3.0, end_ratio: float = 0.02,
                 flow_weight: float = DEFAULT_FLOW_WEIGHT, seed: int = 0, name: str = "search"):
        for label, value in (("opening_ms", opening_ms), ("budget_ms", budget_ms)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"search {label} must be a number >= 0, got {value!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"search seed must be an integer >= 0, got {seed!r}")
        if time_limit_s is not None and (isinstance(time_limit_s, bool) or not isinstance(time_limit_s, (int, float))
                                         or not time_limit_s > 0):
            raise ValueError(f"search time_limit_s must be a number > 0 or None, got {time_limit_s!r}")
        if not (isinstance(start_temperature, (int, float)) and start_temperature > 0):
            raise ValueError(f"search start_temperature must be > 0, got {start_temperature!r}")
        if not (isinstance(end_ratio, (int, float)) and 0 < end_ratio <= 1):
            raise ValueError(f"search end_ratio must be in (0, 1], got {end_ratio!r}")
        if not (isinstance(flow_weight, (int, float)) and flow_weight >= 0):
            raise ValueError(f"search flow_weight must be >= 0, got {flow_weight!r}")
        self.opening_ms, self.budget_ms, self.time_limit_s = opening_ms, budget_ms, time_limit_s
        self.start_temperature, self.end_ratio, self.seed, self.name = start_temperature, end_ratio, seed, name
        self.flow_weight = flow_weight
        self.reset(None)

    def reset(self, rng) -> None:
        """Start a replication: no plan yet, the counters at zero (the policy is deterministic)."""
        self._plan: list[list[int]] | None = None
        self.decisions = self.evaluations_made = self.budget_stops = 0
        self.planned: list[int] = []

    def _start(self, search: PlanSearch) -> list[list[int]]:
        """The carried plan (its dispatched tasks dropped) if it still holds exactly the tasks left, and STD's plan
        if that is better or there is none."""
        std = search.std_plan()
        if self._plan is None:
            return std
        left = set(search.unassigned)
        try:
            carried = search.check([[t for t in tasks if t in left] for tasks in self._plan])
        except ValueError:
            return std
        return min((carried, std), key=search.evaluate)

    def __call__(self, request: DispatchRequest) -> int:
        if request.config is not None and request.config.lifelong:
            raise ValueError("search plans batch replications only (a whole mission); a lifelong replication's "
                             "tasks keep arriving: use rollout there")
        self.decisions += 1
        ids = request.tasks.ids
        if len(ids) == 1:
            self._plan = None
            return int(ids[0])
        root = request.fork()
        search = PlanSearch(root)
        plan = self._start(search)
        work = round(WORK_PER_MS * (self.opening_ms if request.time == 0 else self.budget_ms))
        seed = (self.seed * 1_000_003 + int(request.seed)) * 1_000_003 + int(request.time) * 64 + int(request.amr)
        plan, cost, made, stopped = search.anneal(plan, work, seed, self.start_temperature, self.end_ratio,
                                                  self.flow_weight, budget_s=self.time_limit_s)
        self.evaluations_made += made
        self.budget_stops += stopped
        self.planned.append(cost[0])
        task = plan_choice(int(request.amr), plan, root.assigned)
        self._plan = [[t for t in tasks if t != task] for tasks in plan]
        return task
