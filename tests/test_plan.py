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

from tests.helpers import Deterministic
from tests.strategies import SETTINGS, configs, examples, fits, seeds, warehouse_maps
from warehouse_marl.core import SimConfig, Simulation
from warehouse_marl.core.mission import makespan_of, mission_at, work_bound
from warehouse_marl.core.mission_solver import solve
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.policies import PlanDispatch, ShortestTravelDistance, make_policy


def realised_plan(sim: Simulation, amrs, task_ids) -> list[list[int]]:
    """What each mission AMR did, in order, as indices into ``task_ids`` (after the run)."""
    index = {int(t): j for j, t in enumerate(task_ids)}
    plan = []
    for a in amrs:
        done = [t for t in np.argsort(sim.delivery_time, kind="stable") if sim.assigned[t] == a and t in index]
        plan.append([index[int(t)] for t in done])
    return plan


@settings(max_examples=examples(150), **SETTINGS)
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


@settings(max_examples=examples(100), **SETTINGS)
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


# --------------------------------------------------------------------------- bounds: the command and the shipped file
def test_bounds_command_writes_and_merges(capsys, monkeypatch, tmp_path):
    """``warehouse-marl bounds --write``: rows for each seed, merged into the file, each at most STD's makespan."""
    import json

    import warehouse_marl.evaluation.bounds as bounds
    from warehouse_marl.cli import main

    target = tmp_path / "bounds.json"
    monkeypatch.setattr(bounds, "bounds_path", lambda: target)
    argv = ["bounds", "--scenario", "S1A2", "--seed-set", "dev", "--replications", "2", "--no-progress"]
    assert main([*argv, "--write", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["S1A2-v0"]
    assert [r["seed"] for r in rows] == list(seeds_for("S1A2", "dev", 2))
    for r in rows:
        assert r["work_bound"] <= r["bound"] == r["optimum"] <= r["std_makespan"] and r["optimal"]
    assert bounds.mean_bound("S1A2", seeds_for("S1A2", "dev", 2)) == sum(r["bound"] for r in rows) / 2
    assert main([*argv[:5], "--replications", "3", "--write", "--no-progress"]) == 0  # merges the third seed
    assert "S1A2-v0 (dev seeds, 3)" in capsys.readouterr().out
    assert len(bounds.seed_bounds("S1A2")) == 3 and bounds.mean_bound("S1A2", [1, 2]) is None


def test_bounds_command_refuses_bad_arguments(capsys):
    from warehouse_marl.cli import main

    assert main(["bounds", "--scenario", "S9Z9"]) == 2
    assert main(["bounds", "--time-limit", "0"]) == 2
    assert main(["bounds", "--replications", "101", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all("error" in line for line in err)


def test_shipped_bounds_are_valid_for_the_committed_entries():
    """Every official seed of the paper's scenarios has a shipped bound, proven optimal, below every entry's makespan."""
    import json
    from pathlib import Path

    from warehouse_marl.evaluation.bounds import seed_bounds

    entries = [json.loads(p.read_text()) for p in (Path(__file__).parent.parent / "leaderboard" / "entries").glob("*.json")]
    for sid in ("S1A2-v0", "S2A3-v0", "S2A4-v0"):
        table = seed_bounds(sid)
        assert sorted(table) == sorted(seeds_for(sid, "official", 100))
        for row in table.values():
            assert row["work_bound"] <= row["bound"] == row["optimum"] and row["optimal"]
        for entry in entries:
            for rep in entry["scenarios"][sid]["per_replication"]:
                assert rep["makespan"] >= table[rep["seed"]]["bound"], (entry["name"], sid, rep["seed"])


def test_a_shipped_bound_matches_a_fresh_solve():
    from warehouse_marl.evaluation.bounds import seed_bound, seed_bounds

    sid = "S2A4-v0"
    seed = seeds_for(sid, "official", 1)[0]
    fresh = seed_bound(get_scenario(sid), seed, 60.0)
    shipped = seed_bounds(sid)[seed]
    assert {k: fresh[k] for k in ("work_bound", "bound", "optimum")} == {
        k: shipped[k] for k in ("work_bound", "bound", "optimum")}


def test_plan_and_bounds_handle_more_tasks_than_the_exact_solver_takes():
    """30 tasks: plan follows greedy plans (counted unproven) and never crashes; the bound row is the work bound."""
    from warehouse_marl.core.scenarios import Scenario
    from warehouse_marl.evaluation.bounds import seed_bound

    base = get_scenario("S2A4")
    big = Scenario("S2A4T30-v0", base.map_path, base.map_sha256, SimConfig(num_amrs=4, num_tasks=30,
                                                                            traffic=base.config.traffic))
    policy = PlanDispatch()
    metrics = big.run(policy, 3)
    assert metrics.delivered == 30 and policy.unproven >= 1 and policy.fallbacks == 0
    row = seed_bound(big, 3, 5.0)
    assert row["bound"] == row["work_bound"] <= metrics.makespan and not row["optimal"]


def test_a_held_amr_on_a_pickup_loads_at_once():
    """A traffic hold stops motion, not handling: found by Hypothesis (the bound once said 34 for a makespan of 33).

    At t = 19 AMR 2 asks while held until 20, standing on the last task's pickup; it loads at once (delivery at
    19 + 3 + 11 = 33), so the mission must not start it at 20.
    """
    from warehouse_marl.core import TrafficRules
    from warehouse_marl.core.grid import WarehouseMap

    kinds = np.array([[1, 1, 1, 1, 0, 1, 1, 0, 0, 1, 1],
                      [1, 1, 1, 1, 1, 1, 1, 1, 0, 1, 1],
                      [1, 0, 1, 1, 1, 1, 1, 0, 1, 0, 3],
                      [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
                      [1, 1, 1, 1, 0, 1, 0, 1, 1, 1, 1],
                      [1, 1, 2, 1, 1, 1, 1, 1, 1, 1, 1],
                      [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]], dtype=np.int8)
    wmap = WarehouseMap(name="held", header={"name": "held"}, kinds=kinds, sha256="held-amr-on-a-pickup")
    config = SimConfig(num_amrs=4, num_tasks=5, speed_cells=1, load_steps=3, unload_steps=0,
                       traffic=TrafficRules(radius_ft=1.5, hold_steps=1, holders="all", handling_contacts="hold",
                                            parked_contacts="count", event_unit="pair"))
    sim, std = Simulation(wmap, config, 1), ShortestTravelDistance()
    for _ in range(4):
        sim.dispatch(std(sim.request))
    request = sim.request
    assert (request.time, request.amr, int(request.hold_until[2])) == (19, 2, 20)  # the case: held, on a pickup
    mission, amrs, task_ids = mission_at(request)
    k = int(np.flatnonzero(amrs == 2)[0])
    assert mission.avail[k] == 19 and mission.lead[k].tolist() == [0]
    assert work_bound(mission) <= solve(mission).makespan <= sim.run(std).makespan == 33
