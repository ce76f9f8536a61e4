"""Replays: the choices a sandboxed policy made, played back in-process, give the sandboxed run's measures.

On each scenario's first official seed: STD and the rollout baseline on S2A4-v0 (a batch), STD on S2A4-P85-v0 (a
lifelong scenario).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from warehouse_marl.core import Decision
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.evaluation import Limits, run_policy_file
from warehouse_marl.evaluation.harness import PolicyHarness
from warehouse_marl.evaluation.replay import ReplayExhausted, ReplayPolicy, record_replication

BASELINES = Path(__file__).resolve().parents[1] / "leaderboard" / "baselines"
FAST = Limits(decision_s=10.0, setup_s=60.0, total_s=300.0)


@pytest.mark.parametrize("baseline, scenario_id", [("std", "S2A4-v0"), ("rollout", "S2A4-v0"),
                                                   ("std", "S2A4-P85-v0")])
def test_a_replay_gives_the_sandboxed_measures(baseline, scenario_id):
    scenario, seed = get_scenario(scenario_id), seeds_for(scenario_id)[0]
    policy_file = BASELINES / f"{baseline}.py"
    row = run_policy_file(policy_file, [scenario], [[seed]], limits=FAST, progress=False).per_replication[0][0]
    choices = record_replication(policy_file, scenario, seed, limits=FAST)
    assert len(choices) == row["decisions"]
    assert all(type(c) is int or isinstance(c, Decision) for c in choices)
    metrics = scenario.simulation(seed).run(ReplayPolicy(choices))
    assert {**metrics.summary(), "seed": seed} == {k: v for k, v in row.items() if k not in ("forks", "decisions")}


def test_a_replay_that_runs_out_of_choices_says_so():
    scenario, seed = get_scenario("S2A4-v0"), seeds_for("S2A4-v0")[0]
    choices = record_replication(BASELINES / "std.py", scenario, seed, limits=FAST)
    with pytest.raises(ReplayExhausted, match=f"holds {len(choices) - 1} choices .* asked for choice {len(choices)}"):
        scenario.simulation(seed).run(ReplayPolicy(choices[:-1]))


def test_recording_is_off_by_default():
    scenario = get_scenario("S1A2-v0")
    source = BASELINES / "std.py"
    with PolicyHarness(source.name, source.read_bytes(), None, None, [scenario], 1, FAST) as harness:
        rows, _ = harness.run([(0, 1)])
        assert harness.choices is None
        assert len(harness.times[0][0]) == rows[0]["decisions"]


def test_a_replay_of_decisions_with_waypoints(tmp_path):
    policy_file = tmp_path / "via_pickup.py"
    policy_file.write_text(
        "from warehouse_marl.core import Decision\n\n\n"
        "def make_policy(weights_path=None):\n"
        "    def policy(request):\n"
        "        r, c = (int(v) for v in request.tasks.pickups[0])\n"
        "        return Decision(int(request.tasks.ids[0]), [(r, c)])\n"
        "    return policy\n")
    scenario, seed = get_scenario("S1A2-v0"), 1
    row = run_policy_file(policy_file, [scenario], [[seed]], limits=FAST, progress=False).per_replication[0][0]
    choices = record_replication(policy_file, scenario, seed, limits=FAST)
    assert all(isinstance(c, Decision) and len(c.waypoints) == 1 for c in choices)
    metrics = scenario.simulation(seed).run(ReplayPolicy(choices))
    assert metrics.summary()["makespan"] == row["makespan"] and metrics.summary()["distance"] == row["distance"]
