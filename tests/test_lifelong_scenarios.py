"""The lifelong track: its registered scenarios, the CLI's tables and JSON for them, the sandbox on them, and
bad lifelong input at the scenario level."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import TINY_ROWS, map_text
from warehouse_marl.cli import main, resolve_scenarios
from warehouse_marl.cli._common import UsageError
from warehouse_marl.core.config import Disruption, TaskStream
from warehouse_marl.core.scenarios import (
    LIFELONG_RATES,
    S1_SHA256,
    S2_SHA256,
    W500_SHA256,
    custom_scenario,
    get_scenario,
    lifelong_scenario_ids,
    paper_scenario_ids,
    scenario_ids,
)
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.evaluation import evaluate, run_policy_file, run_replication
from warehouse_marl.evaluation.runner import LIFELONG_MEASURES, MEASURES

ROOT = Path(__file__).resolve().parents[1]
LIFELONG_IDS = ["S1A3-P85-v0", "S2A4-P70-v0", "S2A4-P85-v0", "S2A4-P95-v0", "S2A8-K12-v0", "S2A8-P85B-v0",
                "W500A50-K75-v0", "W500A50-P85-v0", "W500A50-P85B-v0"]


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# --------------------------------------------------------------------------- the registry
def test_lifelong_ids_are_their_own_track():
    assert lifelong_scenario_ids() == LIFELONG_IDS == scenario_ids("lifelong")
    assert scenario_ids() == scenario_ids("paper") == paper_scenario_ids() == ["S1A2-v0", "S2A3-v0", "S2A4-v0"]
    assert scenario_ids(None) == sorted(LIFELONG_IDS + paper_scenario_ids())
    with pytest.raises(ValueError, match="unknown track 'nope'; valid: paper, lifelong"):
        scenario_ids("nope")
    assert get_scenario("s2a4-p85") is get_scenario("S2A4-P85-v0")
    assert get_scenario("S2A4") is get_scenario("S2A4-v0")  # a bare paper name still finds the paper's


def test_tracks_and_primary_measures():
    for sid in paper_scenario_ids():
        assert (get_scenario(sid).track, get_scenario(sid).primary) == ("paper", "makespan")
    assert get_scenario("W500A50-v0").track == "paper"  # the batch example
    for sid in LIFELONG_IDS:
        scenario = get_scenario(sid)
        assert scenario.track == "lifelong" and not scenario.paper
        assert scenario.primary == ("throughput" if "-K" in sid else "flow_mean")


@pytest.mark.parametrize("sid", LIFELONG_IDS)
def test_lifelong_parameters(sid):
    scenario = get_scenario(sid)
    config = scenario.config
    assert (config.horizon, config.warmup) == (5000, 500)
    assert config.max_visible == (100 if sid.startswith("W500") else 32)
    expected = {"S1.txt": S1_SHA256, "S2.txt": S2_SHA256, "W500.txt": W500_SHA256}[scenario.map_path]
    assert scenario.map_sha256 == expected
    disrupted = sid.endswith("B-v0")
    assert (config.breakdowns, config.delays) == ((Disruption(0.001, 15, 50), Disruption(0.002, 1, 10))
                                                  if disrupted else (None, None))
    assert config.on_breakdown == ("release" if disrupted else "resume")
    name = sid.rpartition("-v")[0]
    if "-K" in sid:
        assert config.stream == TaskStream("pool", pool_size=int(1.5 * config.num_amrs))
    else:
        assert config.stream == TaskStream("poisson", rate=LIFELONG_RATES[name])
        assert float(f"{LIFELONG_RATES[name]:.4g}") == LIFELONG_RATES[name]  # 4 significant digits


def test_rates_grow_with_the_target():
    assert LIFELONG_RATES["S2A4-P70"] < LIFELONG_RATES["S2A4-P85"] < LIFELONG_RATES["S2A4-P95"]


def test_paper_configs_keep_their_sha256():
    # The committed leaderboard entries record these (tests/test_leaderboard.py checks the entries themselves).
    for sid in paper_scenario_ids():
        entry = json.loads((ROOT / "leaderboard" / "entries" / "std.json").read_text())
        assert entry["simulator"]["scenarios"][sid]["config_sha256"] == get_scenario(sid).config_sha256


def test_calibrated_utilisation_is_near_the_target():
    # Two dev seeds only (the calibration used ten): a loose check that the rate is the calibrated one.
    scenario = get_scenario("S2A4-P85-v0")
    utilisation = [scenario.simulation(seed).run_std().lifelong.utilisation
                   for seed in seeds_for(scenario.id, "dev", 2)]
    assert 0.75 < sum(utilisation) / 2 < 0.95


# --------------------------------------------------------------------------- bad input at the scenario level
@pytest.fixture
def tiny_map(tmp_path):
    path = tmp_path / "tiny.txt"
    path.write_text(map_text(*TINY_ROWS, name="tiny", source="tests", notes="tiny"))
    return path


def test_custom_scenario_passes_config_errors_as_one_line(tiny_map):
    with pytest.raises(ValueError, match=r"^SimConfig.horizon is needed by a 'poisson' stream$"):
        custom_scenario(tiny_map, 2, stream=TaskStream("poisson", rate=0.1))
    with pytest.raises(ValueError, match=r"^SimConfig.warmup must be below the horizon \(100\), got 100$"):
        custom_scenario(tiny_map, 2, stream=TaskStream("poisson", rate=0.1), horizon=100, warmup=100)
    with pytest.raises(ValueError, match=r"^custom_scenario: SimConfig got an unexpected keyword argument 'horizn'$"):
        custom_scenario(tiny_map, 2, horizn=100)
    scenario = custom_scenario(tiny_map, 2, stream=TaskStream("pool", pool_size=2), horizon=200, warmup=20)
    assert (scenario.track, scenario.primary) == ("lifelong", "throughput")
    assert scenario.run(lambda request: int(request.tasks.ids[0]), 1).lifelong is not None


def test_a_pool_larger_than_the_shelves_is_refused(tiny_map):
    with pytest.raises(ValueError, match=r"^W500A50-v0: pool_size 3000 exceeds the 2000 shelf locations of W500$"):
        custom_scenario(get_scenario("W500A50").resolved_map_path(), 50, scenario_id="W500A50-v0",
                        stream=TaskStream("pool", pool_size=3000), horizon=100)
    shelves = len(custom_scenario(tiny_map, 1).load_map().shelf_cells)
    with pytest.raises(ValueError, match=rf"pool_size {shelves + 1} exceeds the {shelves} shelf locations of tiny"):
        custom_scenario(tiny_map, 1, stream=TaskStream("pool", pool_size=shelves + 1), horizon=100)


def test_load_refuses_a_pool_larger_than_the_shelves_before_any_replication(monkeypatch):
    import dataclasses

    from warehouse_marl.core import scenarios as scenarios_mod

    big = dataclasses.replace(get_scenario("S2A8-K12"), id="S2A8-K9999-v0",
                              config=get_scenario("S2A8-K12").config.replace(stream=TaskStream("pool", pool_size=9999)))
    scenarios_mod._MAPS.clear()
    with pytest.raises(ValueError, match=r"^S2A8-K9999-v0: pool_size 9999 exceeds the \d+ shelf locations of S2$"):
        big.simulation(1)
    with pytest.raises(ValueError, match="pool_size 9999 exceeds"):
        evaluate([big], ["std"], 1, progress=False)


# --------------------------------------------------------------------------- the CLI
def test_scenario_keyword_lifelong_and_refusals():
    assert resolve_scenarios("lifelong") == LIFELONG_IDS
    assert resolve_scenarios("all") == ["S1A2-v0", "S2A3-v0", "S2A4-v0"]
    assert resolve_scenarios("s2a4-p85,S2A4") == ["S2A4-P85-v0", "S2A4-v0"]
    with pytest.raises(UsageError, match="S2A4-P85-v0 is a lifelong scenario; this subcommand takes the paper's"):
        resolve_scenarios("S2A4-P85", lifelong=False)
    with pytest.raises(UsageError, match=r"unknown scenario 'S2A4-P99'.*S2A4-P85, .*lifelong"):
        resolve_scenarios("S2A4-P99")


def test_scenarios_listing_has_track_primary_stream_and_json(capsys):
    code, out, _ = run_cli(capsys, "scenarios")
    assert code == 0
    header = out.splitlines()[0].split()
    assert header[:8] == ["id", "track", "map", "AMRs", "tasks", "stream", "horizon", "primary"]
    row = next(line for line in out.splitlines() if line.startswith("S2A4-P85-v0 "))
    assert "lifelong" in row and "flow_mean" in row and "poisson 0.04876/step" in row and "5000 (warm-up 500)" in row
    assert "makespan" in next(line for line in out.splitlines() if line.startswith("S2A4-v0 "))
    code, out, _ = run_cli(capsys, "scenarios", "--json", "--track", "lifelong")
    records = json.loads(out)
    assert [r["id"] for r in records] == LIFELONG_IDS
    k12 = next(r for r in records if r["id"] == "S2A8-K12-v0")
    assert (k12["track"], k12["primary"], k12["config"]["stream"]["pool_size"]) == ("lifelong", "throughput", 12)
    assert k12["config_sha256"] == get_scenario("S2A8-K12").config_sha256


def test_evaluate_lifelong_tables_and_json(capsys):
    code, out, _ = run_cli(capsys, "evaluate", "--scenario", "S2A4-P85", "--policy", "std,random",
                           "--replications", "3", "--no-progress")
    assert code == 0
    for title in ("Traffic (events)", "Throughput (deliveries per 1,000 steps)", "Flow time, mean (time steps)",
                  "Flow time, 95th percentile", "Wait from arrival to dispatch", "Backlog at the end",
                  "Utilisation (share of AMR-time on a task)", "Lost to breakdowns and delays"):
        assert title in out
    assert "Makespan" not in out and "MFT" not in out
    flow = out[out.index("Flow time, mean"):out.index("Flow time, 95th")]
    assert "S2A4-P85-v0 *" in flow and "std - random" in flow and "95% CI of Diff." in flow
    assert "S2A4-P85-v0 *" not in out[out.index("Throughput"):out.index("Flow time, mean")]
    assert "flow_mean: lower is better" in out
    code, out, _ = run_cli(capsys, "evaluate", "--scenario", "S2A4-P85", "--policy", "std,random",
                           "--replications", "3", "--no-progress", "--json")
    (entry,) = json.loads(out)["results"]
    assert (entry["track"], entry["primary"]) == ("lifelong", "flow_mean")
    std = entry["policies"]["std"]
    assert set(MEASURES + LIFELONG_MEASURES) <= set(std)
    rows = std["per_replication"]
    assert [r["seed"] for r in rows] == list(seeds_for("S2A4-P85-v0", "official", 3))
    direct = get_scenario("S2A4-P85").simulation(rows[0]["seed"]).run_std().lifelong
    assert rows[0]["flow_mean"] == pytest.approx(direct.flow_mean)
    assert std["utilisation"]["mean"] == pytest.approx(sum(r["utilisation"] for r in rows) / 3)


def test_evaluate_mixes_tracks_and_keeps_the_paper_keys():
    results = evaluate(["S2A4", "S2A8-K12"], ["std"], 1, progress=False)
    assert "track" not in results[0] and set(results[0]["policies"]["std"]) == {*MEASURES, "lookahead",
                                                                                 "per_replication"}
    assert (results[1]["track"], results[1]["primary"]) == ("lifelong", "throughput")
    from warehouse_marl.cli.report import format_report

    text = format_report(results)
    assert text.index("Makespan") < text.index("Lifelong scenarios") < text.index("S2A8-K12-v0 *")


def test_bounds_refuses_lifelong(capsys):
    code, _, err = run_cli(capsys, "bounds", "--scenario", "S2A4-P85")
    assert code == 2 and "S2A4-P85-v0 is a lifelong scenario" in err


# --------------------------------------------------------------------------- the sandbox
POLICY = '''
def make_policy(weights_path):
    def policy(request):
        # the lifelong request fields crossed the wire, read-only, covering the revealed tasks
        n = len(request.all_tasks)
        assert len(request.release_times) == n and len(request.dispatch_times) == n
        assert not request.release_times.flags.writeable
        assert len(request.broken_until) == len(request.amr_idle_before)
        assert 1 <= len(request.tasks) <= 32
        return int(request.tasks.ids[0])
    return policy
'''


def test_sandbox_matches_in_process_on_a_lifelong_scenario(tmp_path):
    scenario = get_scenario("S2A4-P85-v0")
    seeds = seeds_for(scenario.id, "dev", 2)
    result = run_policy_file(ROOT / "leaderboard" / "baselines" / "std.py", [scenario], [seeds], progress=False)
    for seed, row in zip(seeds, result.per_replication[0]):
        mine, _ = run_replication(scenario, "std", seed)
        assert row == mine and "flow_mean" in row and "utilisation" in row


def test_lifelong_request_fields_cross_the_wire(tmp_path):
    scenario = get_scenario("S2A8-P85B-v0")
    path = tmp_path / "fields.py"
    path.write_text(POLICY)
    seed = seeds_for(scenario.id, "dev", 1)[0]
    result = run_policy_file(path, [scenario], [[seed]], progress=False)
    oldest = scenario.run(lambda request: int(request.tasks.ids[0]), seed).summary()
    row = result.per_replication[0][0]
    assert {k: row[k] for k in oldest} == oldest and row["lost_steps"] > 0


def test_submit_check_and_lifelong_entry(tmp_path, capsys):
    std = str(ROOT / "leaderboard" / "baselines" / "std.py")
    code, out, _ = run_cli(capsys, "submit", "--check", std, "--scenario", "S2A4-P85", "--no-progress")
    assert code == 0 and "flow_mean *" in out and "utilisation" in out
    code, _, err = run_cli(capsys, "submit", std, "--name", "x", "--scenario", "S2A4", "--no-progress",
                           "--leaderboard-dir", str(tmp_path))
    assert code == 2 and "the leaderboard scores every entry on S1A2, S2A3 and S2A4" in err
