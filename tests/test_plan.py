"""The traffic-free mission of a live request, its bound, and the ``plan`` dispatcher.

The bound must hold for every policy: no simulated replication may finish
before the optimum of its traffic-free mission, from t = 0 or from any later
request. And the time model must be exact: with a single AMR (no traffic),
the simulator's makespan equals the mission's makespan of the plan it ran.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from warehouse_marl.core import SimConfig, Simulation
from warehouse_marl.core.mission import makespan_of, mission_at, solve, work_bound
from warehouse_marl.evaluation.seeds import seeds_for
from warehouse_marl.policies import PlanDispatch, ShortestTravelDistance, make_policy
from warehouse_marl.scenarios import get_scenario

try:
    from test_fork import Deterministic
    from test_reference import SETTINGS, configs, fits, seeds, warehouse_maps
except ImportError:  # tests/ imported as a package
    from tests.test_fork import Deterministic
    from tests.test_reference import SETTINGS, configs, fits, seeds, warehouse_maps


def realised_plan(sim: Simulation, amrs, task_ids) -> list[list[int]]:
    """What each mission AMR did, in order, as indices into ``task_ids`` (after the run)."""
    index = {int(t): j for j, t in enumerate(task_ids)}
    plan = []
    for a in amrs:
        done = [t for t in np.argsort(sim.delivery_time, kind="stable") if sim.assigned[t] == a and t in index]
        plan.append([index[int(t)] for t in done])
    return plan


@settings(max_examples=150, **SETTINGS)
@given(warehouse_maps(), configs(), seeds, st.sampled_from(["std", "other"]), st.integers(0, 6))
def test_no_replication_beats_its_traffic_free_optimum(wmap, config, seed, policy_name, at):
    """From the ``at``-th request on: work bound <= optimum <= the realised plan's traffic-free makespan <= makespan."""
    assume(fits(wmap, config))
    sim = Simulation(wmap, config, seed)
    policy = ShortestTravelDistance() if policy_name == "std" else Deterministic()
    for _ in range(at):
        if sim.request is None:
            break
        sim.dispatch(policy(sim.request))
    assume(sim.request is not None)
    mission, amrs, task_ids = mission_at(sim.request)
    optimum = solve(mission)
    metrics = sim.run(policy)
    assume(not metrics.truncated)
    realised = makespan_of(mission, realised_plan(sim, amrs, task_ids))
    assert work_bound(mission) <= optimum.bound <= optimum.makespan <= realised <= metrics.makespan


@settings(max_examples=100, **SETTINGS)
@given(warehouse_maps(), configs(), seeds)
def test_one_amr_has_no_traffic_so_the_model_is_exact(wmap, config, seed):
    """A single AMR meets nobody: on shortest routes, the simulator's makespan is the mission's makespan of its plan."""
    config = SimConfig(**{**config.__dict__, "num_amrs": 1})
    assume(fits(wmap, config))
    sim = Simulation(wmap, config, seed)
    mission, amrs, task_ids = mission_at(sim.request)
    deterministic = Deterministic()
    metrics = sim.run(lambda request: getattr(choice := deterministic(request), "task", choice))  # no waypoints
    assert not metrics.truncated
    assert makespan_of(mission, realised_plan(sim, amrs, task_ids)) == metrics.makespan


@pytest.mark.parametrize("scenario", ["S1A2", "S2A3", "S2A4"])
def test_no_policy_beats_the_bound(scenario):
    """STD, random, rollout and plan on dev seeds: never below the seed's traffic-free optimum."""
    sc = get_scenario(scenario)
    for seed in seeds_for(scenario, "dev", 2):
        bound = solve(mission_at(sc.simulation(seed).request)[0]).bound
        for name in ("std", "random", "rollout", "plan"):
            assert sc.run(make_policy(name), seed).makespan >= bound, (name, seed)


def test_plan_follows_its_plan_and_counts_its_solves():
    sc = get_scenario("S2A4")
    seed = seeds_for("S2A4", "dev", 1)[0]
    policy = make_policy("plan")
    first = sc.run(policy, seed)
    assert policy.decisions == 20 and policy.fallbacks == 0 and 1 <= policy.solves <= policy.decisions
    again = sc.run(policy, seed)
    assert first.delivery_times.tolist() == again.delivery_times.tolist()


def test_plan_without_traffic_is_optimal():
    """One AMR: the plan is followed exactly and the replication ends at the optimum (solved once)."""
    sc = get_scenario("S1A2")
    config = SimConfig(num_amrs=1, num_tasks=8, traffic=sc.config.traffic)
    sim = Simulation(sc.load_map(), config, 5)
    optimum = solve(mission_at(sim.request)[0]).makespan
    policy = PlanDispatch()
    assert sim.run(policy).makespan == optimum
    assert policy.solves == 1


def test_plan_falls_back_to_std_when_the_solver_times_out(monkeypatch):
    """No plan in the time limit: STD answers, counted in fallbacks; never a crash."""
    import warehouse_marl.policies.plan as plan_module

    def out_of_time(mission, time_limit=None):
        raise TimeoutError("no plan")

    monkeypatch.setattr(plan_module, "solve", out_of_time)
    sc = get_scenario("S2A3")
    seed = seeds_for("S2A3", "dev", 1)[0]
    policy = PlanDispatch()
    ours = sc.run(policy, seed)
    std = sc.run(ShortestTravelDistance(), seed)
    assert ours.delivery_times.tolist() == std.delivery_times.tolist()
    assert policy.fallbacks == policy.decisions == 20


@pytest.mark.parametrize("limit", [0, -1, "5", True])
def test_plan_refuses_a_bad_time_limit(limit):
    with pytest.raises(ValueError, match="time_limit_s must be a number > 0"):
        PlanDispatch(time_limit_s=limit)
