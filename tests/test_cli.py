"""The ``warehouse-marl`` command line and the evaluation runner behind it.

Most tests run on a tiny custom map (registered for the test only) so they take
milliseconds; a few run the real paper scenarios when their maps exist.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from warehouse_marl import policies as policies_mod
from warehouse_marl import scenarios as scenarios_mod
from warehouse_marl.cli import main, resolve_scenarios
from warehouse_marl.evaluation import MEASURES, evaluate, seeds_for

ROOT = Path(__file__).resolve().parents[1]
REAL_MAPS = all((ROOT / "maps" / name).is_file() for name in ("S1.txt", "S2.txt"))
needs_real_maps = pytest.mark.skipif(not REAL_MAPS, reason="maps/S1.txt and maps/S2.txt are not there yet")

TINY_MAP = """\
name: tiny
source: tests/test_cli.py
notes: a tiny map for fast CLI tests

##########
#S..S..S.#
#........#
#.##..##.#
#........#
#D......D#
##########
"""


@pytest.fixture
def tiny(tmp_path, monkeypatch):
    """A 2-AMR scenario on the tiny map, registered as ``tinyA2-v0`` for this test only."""
    path = tmp_path / "tiny.txt"
    path.write_text(TINY_MAP)
    scenario = scenarios_mod.custom_scenario(path, 2)
    assert scenario.id == "tinyA2-v0"
    monkeypatch.setitem(scenarios_mod._SCENARIOS, scenario.id, scenario)
    return scenario


def run_cli(capsys, *argv):
    """``main(argv)`` in this process: (exit status, stdout, stderr)."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


# --------------------------------------------------------------------------- JSON
def test_json_structure_exact(tiny, capsys):
    code, out, err = run_cli(
        capsys, "evaluate", "--scenario", "tinya2", "--policy", "std,random", "--replications", "3", "--json"
    )
    assert code == 0
    data = json.loads(out, parse_constant=pytest.fail)  # stdout is strict JSON and nothing else
    assert list(data) == ["results"]
    assert len(data["results"]) == 1
    entry = data["results"][0]
    assert list(entry) == ["scenario", "seed_set", "replications", "policies"]
    assert entry["scenario"] == "tinyA2-v0"
    assert entry["seed_set"] == "official"
    assert entry["replications"] == 3
    assert list(entry["policies"]) == ["std", "random"]
    seeds = list(seeds_for("tinyA2-v0", "official", 3))
    for result in entry["policies"].values():
        assert list(result) == [*MEASURES, "per_replication"] == ["traffic", "distance", "makespan", "mft",
                                                                   "per_replication"]
        for measure in MEASURES:
            assert list(result[measure]) == ["mean", "std"]
            assert all(isinstance(v, float) for v in result[measure].values())
        reps = result["per_replication"]
        assert len(reps) == 3
        assert [r["seed"] for r in reps] == seeds
        for r in reps:
            assert list(r) == ["seed", "traffic", "distance", "makespan", "mft"]
            assert all(type(r[k]) is int for k in ("seed", "traffic", "distance", "makespan"))
            assert type(r["mft"]) is float
        for measure in MEASURES:
            assert result[measure]["mean"] == pytest.approx(sum(r[measure] for r in reps) / 3)
    assert "replications" in err  # the progress bar goes to stderr


def test_json_seed_set_dev(tiny, capsys):
    code, out, _ = run_cli(
        capsys, "evaluate", "--scenario", "tinyA2-v0", "--replications", "2", "--seed-set", "dev", "--json",
        "--no-progress",
    )
    assert code == 0
    entry = json.loads(out)["results"][0]
    assert entry["seed_set"] == "dev"
    assert [r["seed"] for r in entry["policies"]["std"]["per_replication"]] == list(seeds_for("tinyA2", "dev", 2))


# --------------------------------------------------------------------------- human output
def test_human_output_has_the_four_tables(tiny, capsys):
    code, out, err = run_cli(
        capsys, "evaluate", "--scenario", "TINYA2", "--policy", "std,random", "--replications", "4", "--no-progress"
    )
    assert code == 0 and err == ""
    for title in ("Traffic (events)", "Distance (ft)", "Makespan (time steps)", "MFT"):
        assert title in out
    assert "Seed set: official; 4 replications" in out
    assert "std - random" in out and "Diff. %" in out and "95% CI of Diff." in out
    assert out.count("tinyA2-v0") == 4


def test_human_output_single_policy_has_no_diff(tiny, capsys):
    code, out, _ = run_cli(capsys, "evaluate", "--scenario", "tinyA2", "--replications", "1", "--no-progress")
    assert code == 0
    assert "Traffic" in out and "Diff." not in out


def test_human_output_three_policies(tiny, capsys, monkeypatch):
    monkeypatch.setitem(policies_mod._REGISTRY, "std2", policies_mod.ShortestTravelDistance)
    code, out, _ = run_cli(
        capsys, "evaluate", "--scenario", "tinyA2", "--policy", "std,random,std2", "--replications", "3",
        "--no-progress",
    )
    assert code == 0
    assert "std - random" in out and "std - std2" in out
    assert "[0.00, 0.00]" in out  # std2 is std: zero paired difference


# --------------------------------------------------------------------------- bad arguments
@pytest.mark.parametrize(
    ("argv", "mentions"),
    [
        (["--scenario", "S9"], ["'S9'", "S1A2", "S2A4", "all"]),
        (["--scenario", "S2A4,nope"], ["'nope'", "S2A3"]),
        (["--scenario", "S2A4,"], ["empty scenario", "S2A4"]),
        (["--policy", "dqn"], ["'dqn'", "random, std"]),
        (["--policy", "std,"], ["empty policy", "std"]),
        (["--replications", "0"], ["--replications", "0"]),
        (["--replications", "-3"], ["--replications", "-3"]),
        (["--replications", "ten"], ["--replications", "'ten'"]),
        (["--replications", "101"], ["101", "100 seeds", "1..100"]),
        (["--workers", "0"], ["--workers", "0"]),
        (["--seed-set", "test"], ["'test'", "official", "dev"]),
        (["--frobnicate"], ["--frobnicate"]),
    ],
)
def test_bad_arguments_exit_2_with_one_line(capsys, argv, mentions):
    code, out, err = run_cli(capsys, "evaluate", *argv, "--no-progress")
    assert code == 2
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err and "error:" in err
    for text in mentions:
        assert text in err


def test_no_command_exits_2(capsys):
    code, _, err = run_cli(capsys)
    assert code == 2 and err.count("\n") == 1


def test_missing_map_exits_1_with_one_line(capsys, monkeypatch, tmp_path):
    scenario = scenarios_mod.Scenario("ghostA1-v0", str(tmp_path / "ghost.txt"), None,
                                      scenarios_mod.SimConfig(num_amrs=1))
    monkeypatch.setitem(scenarios_mod._SCENARIOS, scenario.id, scenario)
    code, out, err = run_cli(capsys, "evaluate", "--scenario", "ghostA1", "--replications", "1", "--no-progress")
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and "cannot read map file" in err


def test_truncated_replications_warn(capsys, monkeypatch, tmp_path):
    path = tmp_path / "tiny.txt"
    path.write_text(TINY_MAP)
    scenario = scenarios_mod.custom_scenario(path, 2, scenario_id="capA2-v0", max_steps=5)
    monkeypatch.setitem(scenarios_mod._SCENARIOS, scenario.id, scenario)
    code, out, err = run_cli(capsys, "evaluate", "--scenario", "capA2", "--replications", "2", "--json",
                             "--no-progress")
    assert code == 0
    std = json.loads(out, parse_constant=pytest.fail)["results"][0]["policies"]["std"]  # strict JSON: no NaN
    assert std["makespan"]["mean"] == 5.0
    assert std["mft"]["mean"] is None and std["per_replication"][0]["mft"] is None  # nothing delivered
    assert "warning: 2 replication(s) hit max_steps" in err


def test_help_documents_every_flag(capsys):
    code, out, _ = run_cli(capsys, "evaluate", "--help")
    assert code == 0
    for flag in ("--scenario", "--policy", "--replications", "--seed-set", "--workers", "--json", "--no-progress"):
        assert flag in out
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0 and "evaluate" in out and "scenarios" in out


# --------------------------------------------------------------------------- scenarios and names
def test_resolve_scenarios_names_ids_and_all():
    assert resolve_scenarios("all") == ["S1A2-v0", "S2A3-v0", "S2A4-v0"]
    assert resolve_scenarios("ALL") == ["S1A2-v0", "S2A3-v0", "S2A4-v0"]
    assert resolve_scenarios("s2a4") == ["S2A4-v0"]
    assert resolve_scenarios("S2A4-V0") == ["S2A4-v0"]
    assert resolve_scenarios(" S2A4 , s1a2-v0,S2A4-v0") == ["S2A4-v0", "S1A2-v0"]


def test_scenarios_subcommand_lists_registry(capsys):
    code, out, _ = run_cli(capsys, "scenarios")
    assert code == 0
    for text in ("S1A2-v0", "S2A3-v0", "S2A4-v0", "S1.txt", "S2.txt", "AMRs", "sha256"):
        assert text in out


# --------------------------------------------------------------------------- runner
def test_results_identical_for_one_and_two_workers(tiny):
    one = evaluate([tiny], ["std", "random"], 6, "official", workers=1, progress=False)
    two = evaluate([tiny], ["std", "random"], 6, "official", workers=2, progress=False)
    assert one == two
    assert [r["seed"] for r in one[0]["policies"]["random"]["per_replication"]] == list(
        seeds_for(tiny.id, "official", 6)
    )


def test_evaluate_validates_arguments(tiny):
    with pytest.raises(KeyError, match="unknown policy"):
        evaluate([tiny], ["nope"], 1, progress=False)
    with pytest.raises(ValueError, match="workers"):
        evaluate([tiny], ["std"], 1, workers=0, progress=False)
    with pytest.raises(ValueError, match="has 100 seeds"):
        evaluate([tiny], ["std"], 101, progress=False)


# --------------------------------------------------------------------------- real maps, entry points
@needs_real_maps
def test_all_paper_scenarios_json(capsys):
    code, out, _ = run_cli(
        capsys, "evaluate", "--scenario", "all", "--policy", "std,random", "--replications", "2", "--json",
        "--no-progress",
    )
    assert code == 0
    results = json.loads(out)["results"]
    assert [r["scenario"] for r in results] == ["S1A2-v0", "S2A3-v0", "S2A4-v0"]
    for entry in results:
        assert entry["replications"] == 2
        assert list(entry["policies"]) == ["std", "random"]
        assert all(len(p["per_replication"]) == 2 for p in entry["policies"].values())


def test_python_dash_m_entry_point():
    proc = subprocess.run(
        [sys.executable, "-m", "warehouse_marl", "evaluate", "--replications", "0"],
        capture_output=True, text=True, cwd=ROOT, timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stdout == "" and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


@needs_real_maps
def test_sim_speed_benchmark_quick():
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "sim_speed.py"), "--quick"],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    for sid in ("S1A2-v0", "S2A3-v0", "S2A4-v0"):
        assert sid in proc.stdout
    assert "reps/s" in proc.stdout and "route table" in proc.stdout


# --------------------------------------------------------------------------- submit and leaderboard (tests/test_leaderboard.py has the rest)
def test_submit_and_leaderboard_help_document_every_flag(capsys):
    code, out, _ = run_cli(capsys, "submit", "--help")
    assert code == 0
    for flag in ("POLICY_FILE", "--name", "--weights", "--workers", "--overwrite", "--check", "--decision-timeout",
                 "--setup-timeout", "--time-limit", "--leaderboard-dir", "--no-progress"):
        assert flag in out
    code, out, _ = run_cli(capsys, "leaderboard", "--help")
    assert code == 0
    for flag in ("--leaderboard-dir", "--markdown", "--write"):
        assert flag in out
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0 and "submit" in out and "leaderboard" in out


def test_submit_timeout_defaults_are_the_sandbox_defaults():
    from warehouse_marl.cli import build_parser
    from warehouse_marl.evaluation.sandbox import Limits

    args = build_parser().parse_args(["submit", "x.py"])
    assert (args.decision_timeout, args.setup_timeout, args.time_limit) == (
        Limits().decision_s, Limits().setup_s, Limits().total_s)


@pytest.mark.parametrize(
    ("argv", "mentions"),
    [
        (["--init-from", "/nowhere"], ["--init-from /nowhere", "no model.pt"]),
        (["--exploration-initial-eps", "1.5"], ["--exploration-initial-eps", "1.5"]),
        (["--learning-rate", "0"], ["--learning-rate", "> 0"]),
        (["--route-horizon", "40"], ["route_horizon", "31"]),
    ],
)
def test_train_bad_arguments_exit_2_with_one_line(capsys, tmp_path, argv, mentions):
    pytest.importorskip("torch")
    code, out, err = run_cli(capsys, "train", "--out", str(tmp_path / "run"), *argv, "--no-progress")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for text in mentions:
        assert text in err
    assert not (tmp_path / "run").exists()  # nothing half-written


def test_train_flags_reach_the_config(capsys, monkeypatch, tmp_path):
    pytest.importorskip("torch")
    import warehouse_marl.rl.train as train_module

    seen = {}

    def fake_train(config, out, **kwargs):
        seen.update(config=config, out=out, **kwargs)
        return {"timesteps": 7, "success": 1.0, "conflict": 0.0, "timeout": 0.0, "requests": 1}

    monkeypatch.setattr(train_module, "train", fake_train)
    code, out, err = run_cli(capsys, "train", "--out", str(tmp_path / "run"), "--learning-rate", "5e-5",
                             "--exploration-initial-eps", "0.05", "--keep-best", "--no-progress")
    assert code == 0, err
    assert seen["config"].dqn.learning_rate == 5e-5 and seen["config"].dqn.exploration_initial_eps == 0.05
    assert seen["keep_best"] and "the best model (at 7 steps)" in out


def test_soup_command_averages_and_reports(capsys, monkeypatch, tmp_path):
    pytest.importorskip("torch")
    import warehouse_marl.rl.soup as soup_module

    seen = {}

    def fake_soup(sources, out, **kwargs):
        seen.update(sources=sources, out=out, **kwargs)
        return {"requests": 4, "success": 0.75, "conflict": 0.25, "timeout": 0.0}

    monkeypatch.setattr(soup_module, "make_soup", fake_soup)
    code, out, err = run_cli(capsys, "soup", "a", "b/best.pt", "--out", str(tmp_path / "s"), "--eval-seeds", "3")
    assert code == 0, err
    assert seen["sources"] == ["a", "b/best.pt"] and seen["eval_seeds"] == 3
    assert "held-out success 75.0%" in out and "4 live requests of 3 dev seeds" in out
    monkeypatch.undo()  # the real make_soup: its errors reach the command line as one line
    code, out, err = run_cli(capsys, "soup", str(tmp_path / "nowhere"), str(tmp_path), "--out", str(tmp_path / "s"))
    assert code == 2 and out == "" and err.count("\n") == 1 and "no weights file" in err
