"""The rollout dispatcher: never worse than its base per seed, deterministic, clear errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tests.strategies import SETTINGS, configs, examples, fits, seeds, warehouse_maps
from warehouse_marl.core import Simulation, fork_count
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.policies import Rollout, ShortestTravelDistance, make_policy


def flow(metrics) -> int:
    return int(metrics.delivery_times.sum())


@pytest.mark.parametrize("scenario", ["S1A2", "S2A3", "S2A4"])
def test_rollout_beats_or_ties_std_on_every_seed(scenario):
    """Makespan objective: per seed, never above STD's makespan; better on average."""
    sc = get_scenario(scenario)
    gains = []
    for seed in seeds_for(scenario, "dev", 4):
        base = sc.run(ShortestTravelDistance(), seed)
        ours = sc.run(make_policy("rollout"), seed)
        assert ours.makespan <= base.makespan, seed
        gains.append(base.makespan - ours.makespan)
    assert sum(gains) > 0


def test_rollout_flow_never_worse_on_flow():
    sc = get_scenario("S2A4")
    for seed in seeds_for("S2A4", "dev", 4):
        base = sc.run(ShortestTravelDistance(), seed)
        ours = sc.run(make_policy("rollout-flow"), seed)
        assert ours.delivered == base.delivered == len(base.delivery_times)
        assert flow(ours) <= flow(base), seed


@settings(max_examples=examples(60), **SETTINGS)
@given(warehouse_maps(), configs(), seeds, st.sampled_from(["makespan", "flow"]), st.sampled_from([None, 1, 2]))
def test_rollout_never_worse_than_its_base_on_random_warehouses(wmap, config, seed, objective, candidates):
    """The cost-improvement property, on random maps, fleets and traffic rules, with and without a candidate limit."""
    assume(fits(wmap, config))
    base = Simulation(wmap, config, seed).run(ShortestTravelDistance())
    ours = Simulation(wmap, config, seed).run(Rollout(objective=objective, candidates=candidates))
    key = (lambda m: (m.makespan, flow(m))) if objective == "makespan" else (lambda m: (flow(m), m.makespan))
    assert key(ours) <= key(base)


def test_std_fast_path_equals_a_std_object_base():
    """``base="std"`` (request-free continuations) decides exactly as a STD object base."""
    sc = get_scenario("S2A3")
    seed = seeds_for("S2A3", "dev", 1)[0]
    fast = sc.run(Rollout(), seed)
    slow = sc.run(Rollout(base=ShortestTravelDistance()), seed)
    assert fast.delivery_times.tolist() == slow.delivery_times.tolist()
    assert (fast.traffic, fast.distance) == (slow.traffic, slow.distance)


def test_rollout_is_deterministic_and_counts_its_forks():
    sc = get_scenario("S1A2")
    seed = seeds_for("S1A2", "dev", 1)[0]
    policy = make_policy("rollout")
    before = fork_count()
    first = sc.run(policy, seed)
    forks = policy.forks
    assert fork_count() - before == forks
    second = sc.run(policy, seed)
    assert first.delivery_times.tolist() == second.delivery_times.tolist()
    assert policy.forks == forks > 0


def test_budget_keeps_the_base_choice():
    """A tiny budget stops after the base's choice: the result is STD's replication, the stops are counted."""
    sc = get_scenario("S2A4")
    seed = seeds_for("S2A4", "dev", 1)[0]
    policy = Rollout(budget_s=1e-9)
    ours = sc.run(policy, seed)
    base = sc.run(ShortestTravelDistance(), seed)
    assert ours.delivery_times.tolist() == base.delivery_times.tolist()
    assert policy.budget_stops > 0


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"base": "no-such-policy"}, KeyError, "unknown policy 'no-such-policy'"),
        ({"candidates": 0}, ValueError, "candidates must be an integer >= 1"),
        ({"candidates": True}, ValueError, "candidates must be an integer >= 1"),
        ({"budget_s": 0}, ValueError, "budget_s must be a number > 0"),
        ({"budget_s": -1.0}, ValueError, "budget_s must be a number > 0"),
        ({"objective": "speed"}, ValueError, "objective must be one of"),
        ({"base": 3}, ValueError, "base must be a policy name or a callable"),
    ],
)
def test_bad_arguments_are_one_line_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        Rollout(**kwargs)


def test_candidates_start_with_the_base_choice():
    sim = get_scenario("S2A4").simulation(7)
    request = sim.request
    tasks = Rollout(candidates=3).candidate_tasks(request)
    assert tasks[0] == ShortestTravelDistance()(request)
    assert 3 <= len(tasks) <= 4 and len(set(tasks)) == len(tasks)
    assert np.isin(tasks, request.tasks.ids).all()


def test_lookahead_speed_benchmark_quick():
    """The benchmark runs and prints a row per scenario (its numbers are not checked: no timings in tests)."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, str(root / "benchmarks" / "lookahead_speed.py"), "--quick"],
                          capture_output=True, text=True, cwd=root, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert all(sid in proc.stdout for sid in ("S1A2-v0", "S2A3-v0", "S2A4-v0")) and "fork us" in proc.stdout
