"""The plan search (core.plan_search, core.plan_kernel) and the ``search`` dispatcher built on it.

The compiled kernel's plan follower and annealing are held to the plain Python reference (forks of the Python
engine, the same moves and random numbers); the dispatcher to its guarantees (never worse than STD, its best
makespan never rising, deterministic).
"""

from __future__ import annotations

import numpy as np
import pytest

from warehouse_marl.core import plan_search
from warehouse_marl.core.forks import fork_count
from warehouse_marl.core.kernel import JIT_VARIABLE, plan_kernel
from warehouse_marl.core.plan_search import PlanSearch, follow_plan
from warehouse_marl.core.replication import open_replication, run_policy
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation.best_known import follow
from warehouse_marl.policies import make_policy
from warehouse_marl.policies.search import SearchDispatch

pytestmark = pytest.mark.skipif(plan_kernel() is None, reason="needs numba and the compiled engine")


def random_plan(tasks, num_amrs: int, rng: np.random.Generator, empty_list: bool = False) -> list[list[int]]:
    """The tasks in a random order, cut at random into one list per AMR (the first one empty if asked)."""
    order = [int(t) for t in rng.permutation(tasks)]
    cuts = sorted(int(c) for c in rng.integers(0, len(order) + 1, num_amrs - 1))
    plan = [order[lo:hi] for lo, hi in zip([0, *cuts], [*cuts, len(order)])]
    if empty_list:
        plan[1] = plan[0] + plan[1]
        plan[0] = []
    return plan


def midway(scenario, seed: int, requests: int):
    """A fork of the seed's replication after STD answered ``requests`` requests (a request pending)."""
    run = open_replication(scenario.simulation(seed))
    for _ in range(requests):
        run.dispatch(run.std_choice())
    return run.request.fork()


def reference(sim, monkeypatch) -> PlanSearch:
    """The Python reference for ``sim`` (its replications on the Python engine)."""
    monkeypatch.setenv(JIT_VARIABLE, "0")
    return PlanSearch(sim, compiled=False)


@pytest.mark.parametrize("scenario_id", ["S1A2-v0", "S2A3-v0", "S2A4-v0"])
@pytest.mark.parametrize("requests", [0, 7])
def test_the_kernel_follows_a_plan_as_the_python_engine_does(scenario_id, requests, monkeypatch):
    scenario = get_scenario(scenario_id)
    rng = np.random.default_rng(requests)
    for seed in (3, 11):
        sim = midway(scenario, seed, requests)
        compiled = PlanSearch(sim)
        assert compiled.compiled
        plans = [random_plan(compiled.unassigned, compiled.num_amrs, rng, empty_list=k == 0) for k in range(4)]
        values = [compiled.evaluate(plan) for plan in plans]
        python = reference(sim, monkeypatch)
        assert [python.evaluate(plan) for plan in plans] == values
        monkeypatch.setenv(JIT_VARIABLE, "1")
        if requests == 0:  # best_known.follow, on the compiled engine, from the start
            assert [follow(scenario, seed, plan)[0].makespan for plan in plans] == [v[0] for v in values]


@pytest.mark.parametrize("scenario_id", ["S1A2-v0", "S2A4-v0"])
def test_stds_plan_gives_stds_replication(scenario_id, monkeypatch):
    scenario = get_scenario(scenario_id)
    sim = midway(scenario, 5, 4)
    search = PlanSearch(sim)
    metrics = sim._copy().run_std()
    assert search.evaluate(search.std_plan()) == (metrics.makespan, int(metrics.delivery_times.sum()))
    assert reference(sim, monkeypatch).std_plan() == search.std_plan()


@pytest.mark.parametrize("scenario_id", ["S1A2-v0", "S2A4-v0"])
def test_the_kernels_annealing_finds_the_references_plan(scenario_id, monkeypatch):
    """The same best plan, value and evaluations after the same work, from the start and midway; in chunks under a
    time budget too. The kernel resumes candidates from the current plan's recorded states, the reference
    replays each from the request: their agreement checks the resumption. The start is a random plan, which
    the search improves on."""
    scenario = get_scenario(scenario_id)
    rng = np.random.default_rng(0)
    for requests in (0, 6):
        sim = midway(scenario, 2, requests)
        compiled = PlanSearch(sim)
        start = random_plan(compiled.unassigned, compiled.num_amrs, rng)
        found = compiled.anneal(start, 60_000, seed=9, start_temperature=4.0, flow_weight=0.01)
        assert found[0] != start and found[1] < compiled.evaluate(start) and found[2] > 10
        assert compiled.evaluate(found[0]) == found[1]
        assert compiled.anneal(start, 60_000, seed=9, start_temperature=4.0, flow_weight=0.01, budget_s=1e6) == found
        monkeypatch.setenv(JIT_VARIABLE, "1")
        python = reference(sim, monkeypatch)
        assert python.anneal(start, 60_000, seed=9, start_temperature=4.0, flow_weight=0.01) == found
        monkeypatch.setenv(JIT_VARIABLE, "1")


def test_the_annealing_stops_at_a_value_reached_and_under_its_time_budget():
    search = PlanSearch(get_scenario("S2A4-v0").simulation(1))
    start = search.std_plan()
    _, (makespan, _), evaluations, stopped = search.anneal(start, 10_000, seed=1, stop_at=10_000)
    assert (makespan, evaluations, stopped) == (search.evaluate(start)[0], 1, False)
    _, _, evaluations, stopped = search.anneal(start, 10**8, seed=1, budget_s=0.05)
    assert stopped and evaluations > 1


def test_plans_and_counts_are_checked():
    search = PlanSearch(get_scenario("S1A2-v0").simulation(1))
    plan = search.std_plan()
    for bad in ([plan[0]], [plan[0] + [plan[0][0]], plan[1]], [plan[0][1:], plan[1]], [plan[0], plan[1] + [99]]):
        with pytest.raises(ValueError, match="one list per AMR"):
            search.evaluate(bad)
    before = fork_count()
    _, _, evaluations, _ = search.anneal(plan, 30_000, seed=3)
    assert fork_count() - before == evaluations > 5  # each plan evaluated is a continuation of the request
    assert plan_search.MOVES == plan_kernel().MOVES


def test_follow_plan_names_a_request_the_plan_cannot_answer():
    scenario = get_scenario("S1A2-v0")
    run = open_replication(scenario.simulation(1))
    with pytest.raises(ValueError, match="holds no unassigned task for AMR"):
        follow_plan(run, [[0, 1], [2]])


def small_search(**kwargs) -> SearchDispatch:
    return SearchDispatch(**{"opening_ms": 5.0, "budget_ms": 1.0, **kwargs})


@pytest.mark.parametrize("scenario_id", ["S1A2-v0", "S2A3-v0", "S2A4-v0"])
def test_search_is_never_worse_than_std_and_its_best_makespan_never_rises(scenario_id):
    scenario = get_scenario(scenario_id)
    gains = []
    for seed in (1, 2, 3):
        policy = small_search()
        metrics = run_policy(scenario.simulation(seed), policy)
        std = scenario.simulation(seed).run_std().makespan
        assert metrics.makespan <= std
        assert policy.planned == sorted(policy.planned, reverse=True)
        assert metrics.makespan == policy.planned[-1]  # the last plan is followed to the end
        assert policy.decisions == scenario.config.num_tasks and policy.budget_stops == 0
        gains.append(std - metrics.makespan)
    assert sum(gains) > 0


def test_search_is_deterministic_and_the_same_on_both_engines(monkeypatch):
    scenario = get_scenario("S1A2-v0")
    first, second = small_search(opening_ms=1.5, budget_ms=0.25), small_search(opening_ms=1.5, budget_ms=0.25)
    metrics = run_policy(scenario.simulation(4), first)
    again = run_policy(scenario.simulation(4), second)
    assert (again.makespan, again.mft, again.traffic) == (metrics.makespan, metrics.mft, metrics.traffic)
    assert np.array_equal(again.delivery_times, metrics.delivery_times) and first.planned == second.planned
    monkeypatch.setenv(JIT_VARIABLE, "0")
    python = small_search(opening_ms=1.5, budget_ms=0.25)
    assert run_policy(scenario.simulation(4), python).makespan == metrics.makespan
    assert python.planned == first.planned


def test_a_time_budget_cuts_decisions_short_and_says_so():
    policy = small_search(opening_ms=10**6, budget_ms=10**6, time_limit_s=0.02)
    scenario = get_scenario("S1A2-v0")
    metrics = run_policy(scenario.simulation(1), policy)
    assert metrics.delivered == scenario.config.num_tasks
    assert policy.budget_stops == policy.decisions - 1  # every decision but the last (one task left: no search)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"opening_ms": -1}, "opening_ms must be a number >= 0"),
    ({"budget_ms": "5"}, "budget_ms must be a number >= 0"),
    ({"time_limit_s": 0}, "time_limit_s must be a number > 0 or None"),
    ({"seed": -2}, "seed must be an integer >= 0"),
    ({"start_temperature": 0}, "start_temperature must be > 0"),
    ({"end_ratio": 1.5}, r"end_ratio must be in \(0, 1\]"),
    ({"flow_weight": -1}, "flow_weight must be >= 0"),
])
def test_bad_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SearchDispatch(**kwargs)


def test_a_lifelong_request_is_refused_in_one_line():
    scenario = get_scenario("S2A4-P85-v0")
    with pytest.raises(ValueError, match="batch replications only"):
        run_policy(scenario.simulation(1), make_policy("search"))
