"""The ``warehouse-marl`` command line and the evaluation runner behind it.

Most tests run on a tiny custom map (registered for the test only) so they take
milliseconds; a few run the real paper scenarios when their maps exist.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import TINY_ROWS, map_text
from warehouse_marl import policies as policies_mod
from warehouse_marl.cli import main, resolve_scenarios
from warehouse_marl.core import scenarios as scenarios_mod
from warehouse_marl.evaluation import MEASURES, evaluate, seeds_for
from warehouse_marl.evaluation import bounds as bounds_mod
from warehouse_marl.evaluation.runner import gap_closed
from warehouse_marl.policies import registry as policy_registry

ROOT = Path(__file__).resolve().parents[1]
REAL_MAPS = all((ROOT / "maps" / name).is_file() for name in ("S1.txt", "S2.txt"))
needs_real_maps = pytest.mark.skipif(not REAL_MAPS, reason="maps/S1.txt and maps/S2.txt are not there yet")

TINY_MAP = map_text(*TINY_ROWS, name="tiny", source="tests/test_cli.py",
                    notes="a tiny map for fast CLI tests")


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
        assert list(result) == [*MEASURES, "lookahead", "per_replication"] == [
            "traffic", "distance", "makespan", "mft", "lookahead", "per_replication"]
        assert result["lookahead"] == 0.0  # neither STD nor random forks the simulator
        for measure in MEASURES:
            assert list(result[measure]) == ["mean", "std"]
            assert all(isinstance(v, float) for v in result[measure].values())
        reps = result["per_replication"]
        assert len(reps) == 3
        assert [r["seed"] for r in reps] == seeds
        for r in reps:
            assert list(r) == ["seed", "traffic", "distance", "makespan", "mft", "forks", "decisions"]
            assert all(type(r[k]) is int for k in ("seed", "traffic", "distance", "makespan", "forks", "decisions"))
            assert r["forks"] == 0 and r["decisions"] >= 1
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
    assert out.count("tinyA2-v0") == 5  # a row of each table, and the look-ahead line
    assert "tinyA2-v0: std none, random none." in out
    assert "lower bound" not in out  # no bounds are shipped for a custom map


def test_human_output_single_policy_has_no_diff(tiny, capsys):
    code, out, _ = run_cli(capsys, "evaluate", "--scenario", "tinyA2", "--replications", "1", "--no-progress")
    assert code == 0
    assert "Traffic" in out and "Diff." not in out


def test_human_output_three_policies(tiny, capsys, monkeypatch):
    monkeypatch.setitem(policy_registry._REGISTRY, "std2", (policies_mod.ShortestTravelDistance, {}))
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
        (["--policy", "dqn"], ["'dqn'", "random", "std"]),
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


def _subparsers():
    """``{name: subparser}`` of every ``warehouse-marl`` subcommand, from the parser itself."""
    import argparse

    from warehouse_marl.cli import build_parser

    (action,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return action.choices


SUBCOMMANDS = ("evaluate", "scenarios", "submit", "leaderboard", "verify", "render", "train", "soup", "train-dispatcher",
               "train-marl", "bounds", "best-known")


def test_the_subcommands_are_the_documented_ones():
    assert tuple(_subparsers()) == SUBCOMMANDS


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_every_subcommand_help_works_and_documents_every_option(capsys, command):
    code, out, err = run_cli(capsys, command, "--help")
    assert code == 0 and err == ""
    assert out.startswith(f"usage: warehouse-marl {command}")
    for action in _subparsers()[command]._actions:
        assert action.help, f"{command}: {action.option_strings or action.dest} has no help text"
        for name in action.option_strings or [action.metavar or action.dest]:
            assert name in out


def test_importing_the_cli_and_building_its_parser_loads_no_heavy_module():
    # A fresh interpreter: this one has long loaded everything. What cli adds is measured over what the package
    # root loads itself (which, for now, is the environments: gymnasium and pettingzoo).
    code = (
        "import json, sys\n"
        "import warehouse_marl\n"
        "before = set(sys.modules)\n"
        "import warehouse_marl.cli\n"
        "warehouse_marl.cli.build_parser()\n"
        "top = lambda names: sorted({n.split('.')[0] for n in names})\n"
        "print(json.dumps({'added': top(set(sys.modules) - before), 'all': top(sys.modules)}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 0, proc.stderr
    loaded = json.loads(proc.stdout)
    heavy = {"gymnasium", "pettingzoo", "torch", "matplotlib", "pygame"}
    assert not heavy & set(loaded["added"]), loaded["added"]
    assert not {"torch", "matplotlib", "pygame"} & set(loaded["all"]), loaded["all"]


# --------------------------------------------------------------------------- look-ahead and lower bounds
class TwoForks:
    """STD's choice, after forking the simulator twice: a stand-in for a look-ahead policy."""

    def __call__(self, request):
        request.fork().fork()
        return int(request.tasks.ids[np.argmin(request.distances_to_pickups())])


def test_evaluate_counts_forks_per_decision(tiny, capsys, monkeypatch):
    monkeypatch.setitem(policy_registry._REGISTRY, "twoforks", (TwoForks, {}))
    (result,) = evaluate([tiny], ["std", "twoforks"], 3, progress=False)
    std, two = result["policies"]["std"], result["policies"]["twoforks"]
    assert std["lookahead"] == 0.0 and all(r["forks"] == 0 for r in std["per_replication"])
    assert two["lookahead"] == 2.0
    for a, b in zip(std["per_replication"], two["per_replication"]):
        assert b["forks"] == 2 * b["decisions"] and b["decisions"] == a["decisions"]
        assert {k: b[k] for k in MEASURES} == {k: a[k] for k in MEASURES}  # forking changes nothing
    code, out, _ = run_cli(capsys, "evaluate", "--scenario", "tinyA2", "--policy", "std,twoforks",
                           "--replications", "3", "--no-progress")
    assert code == 0 and "tinyA2-v0: std none, twoforks 2.0 forks/decision." in out


def write_bounds(path: Path, scenario, bounds: dict[int, int], map_sha256: str | None = None) -> Path:
    """A bounds file (``maps/bounds.json`` layout) with ``{seed: bound}`` for one scenario."""
    rows = [{"seed": s, "work_bound": b, "bound": b, "optimum": b, "optimal": True, "seconds": 0.1}
            for s, b in bounds.items()]
    block = {"map_sha256": map_sha256 or scenario.map_sha256, "config": repr(scenario.config),
             "seed_set": "official", "seeds": rows}
    path.write_text(json.dumps({"note": "test", "solver": {"name": "test"}, "scenarios": {scenario.id: block}}))
    return path


def test_evaluate_reports_the_lower_bound_and_gap_closed(tiny, capsys, monkeypatch, tmp_path):
    seeds = list(seeds_for(tiny.id, "official", 3))
    path = write_bounds(tmp_path / "bounds.json", tiny, {seeds[0]: 20, seeds[1]: 25, seeds[2]: 36, 7: 1})
    monkeypatch.setattr(bounds_mod, "bounds_path", lambda: path)
    code, out, _ = run_cli(capsys, "evaluate", "--scenario", "tinyA2", "--policy", "std,random",
                           "--replications", "3", "--json", "--no-progress")
    assert code == 0
    (result,) = json.loads(out)["results"]
    assert list(result) == ["scenario", "seed_set", "replications", "policies", "lower_bound"]
    assert result["lower_bound"] == {"mean": 27.0, "per_seed": [20, 25, 36]}
    std, rnd = (result["policies"][p]["makespan"]["mean"] for p in ("std", "random"))
    closed = 100 * (std - rnd) / (std - 27.0)
    code, out, _ = run_cli(capsys, "evaluate", "--scenario", "tinyA2", "--policy", "std,random",
                           "--replications", "3", "--no-progress")
    assert code == 0
    makespan_table = out.split("Makespan (time steps)")[1].split("MFT")[0]
    assert (f"tinyA2-v0: lower bound (traffic-free optimum) 27.00, mean over the 3 seeds; gap closed = "
            f"(std - policy) / (std - bound): std 0.0%, random {closed:.1f}%.") in makespan_table


@pytest.mark.parametrize("case", ["no_file", "seed_missing", "other_map"])
def test_evaluate_without_shipped_bounds_shows_none(tiny, capsys, monkeypatch, tmp_path, case):
    seeds = list(seeds_for(tiny.id, "official", 2))
    path = tmp_path / "bounds.json"
    if case == "seed_missing":
        write_bounds(path, tiny, {seeds[0]: 20})
    elif case == "other_map":
        write_bounds(path, tiny, {s: 20 for s in seeds}, map_sha256="0" * 64)
    monkeypatch.setattr(bounds_mod, "bounds_path", lambda: path)
    code, out, _ = run_cli(capsys, "evaluate", "--scenario", "tinyA2", "--replications", "2", "--json",
                           "--no-progress")
    assert code == 0 and "lower_bound" not in json.loads(out)["results"][0]
    code, out, _ = run_cli(capsys, "evaluate", "--scenario", "tinyA2", "--replications", "2", "--no-progress")
    assert code == 0 and "lower bound" not in out


def test_evaluate_with_a_malformed_bounds_file_warns(tiny, capsys, monkeypatch, tmp_path):
    path = tmp_path / "bounds.json"
    path.write_text("{not json")
    monkeypatch.setattr(bounds_mod, "bounds_path", lambda: path)
    code, out, err = run_cli(capsys, "evaluate", "--scenario", "tinyA2", "--replications", "1", "--no-progress")
    assert code == 0 and "Makespan" in out
    assert err.count("\n") == 1 and "warning: no lower bounds shown" in err and "bounds.json" in err


def test_gap_closed_math():
    assert gap_closed(400.0, 400.0, 300.0) == 0.0
    assert gap_closed(400.0, 350.0, 300.0) == 0.5
    assert gap_closed(400.0, 300.0, 300.0) == 1.0
    assert gap_closed(400.0, 450.0, 300.0) == -0.5
    assert math.isnan(gap_closed(300.0, 300.0, 300.0))  # STD at the bound: no gap to close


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
        [sys.executable, str(ROOT / "benchmarks" / "sim_speed.py"), "--quick", "--baseline", "HEAD"],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # HEAD: a commit every clone has, checked out beside this one, side by side
    assert proc.returncode == 0, proc.stderr
    for sid in ("S1A2-v0", "S2A3-v0", "S2A4-v0"):
        assert sid in proc.stdout
    assert "every replication's metrics equal in both" in proc.stdout and "speed-up" in proc.stdout
    assert "python run(std)" in proc.stdout


# --------------------------------------------------------------------------- submit and leaderboard (tests/test_leaderboard.py has the rest)
def test_submit_and_leaderboard_help_document_every_flag(capsys):
    code, out, _ = run_cli(capsys, "submit", "--help")
    assert code == 0
    for flag in ("POLICY_FILE", "--name", "--weights", "--workers", "--overwrite", "--check", "--decision-timeout",
                 "--setup-timeout", "--time-limit", "--memory-limit", "--leaderboard-dir", "--no-progress"):
        assert flag in out
    code, out, _ = run_cli(capsys, "leaderboard", "--help")
    assert code == 0
    for flag in ("--leaderboard-dir", "--markdown", "--write", "--check-sample", "--full", "--workers"):
        assert flag in out
    code, out, _ = run_cli(capsys, "verify", "--help")
    assert code == 0
    for flag in ("entry", "--policy", "--weights", "--workers", "--sample", "--no-progress"):
        assert flag in out
    code, out, _ = run_cli(capsys, "--help")
    assert code == 0 and "submit" in out and "leaderboard" in out and "verify" in out


@pytest.mark.parametrize("text, value", [("4G", 4 * 1024**3), ("512m", 512 * 1024**2), ("none", None),
                                         ("1073741824", 1024**3)])
def test_memory_limit_flag_takes_bytes_with_a_suffix(text, value):
    from warehouse_marl.cli import build_parser

    args = build_parser().parse_args(["submit", "--check", "p.py", "--memory-limit", text])
    assert args.memory_limit == value


def test_submit_timeout_defaults_are_the_sandbox_defaults():
    from warehouse_marl.cli import build_parser
    from warehouse_marl.evaluation import Limits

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


def fake_run_folder(folder: Path, weights: bytes) -> Path:
    """A run folder whose config.json reads but whose model.pt is ``weights`` (not loadable)."""
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps({"dqn": {}, "scenario": "S1A2-v0"}))
    (folder / "model.pt").write_bytes(weights)
    return folder


def truncated_weights(tmp_path: Path) -> bytes:
    import torch

    torch.save({"w": torch.zeros(64)}, tmp_path / "whole.pt")
    data = (tmp_path / "whole.pt").read_bytes()
    return data[: len(data) // 2]


def test_soup_and_train_refuse_unloadable_weights_in_one_line(capsys, tmp_path):
    pytest.importorskip("torch")
    text = fake_run_folder(tmp_path / "text", b"hello, I am not weights\n")
    cut = fake_run_folder(tmp_path / "cut", truncated_weights(tmp_path))
    for sources in ([text, cut], [cut, text]):
        code, out, err = run_cli(capsys, "soup", *map(str, sources), "--out", str(tmp_path / "soup"))
        assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
        assert err.startswith(f"warehouse-marl soup: error: {sources[0] / 'model.pt'}: not a weights file"), err
    assert not (tmp_path / "soup").exists()
    for source in (text, cut):
        code, out, err = run_cli(capsys, "train", "--out", str(tmp_path / "run"), "--init-from", str(source),
                                 "--no-progress")
        assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
        assert f"--init-from {source}: {source / 'model.pt'}: not a weights file" in err
        assert not (tmp_path / "run").exists()  # nothing written


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--seed", "-1"], "argument --seed: must be an integer >= 0, got -1"),  # numpy's SeedSequence refuses it
        (["--seed", "one"], "argument --seed: must be an integer >= 0, got 'one'"),
        (["--fps", "0"], "argument --fps: must be a number of frames per second > 0, got 0"),  # not "seconds"
        (["--fps", "fast"], "argument --fps: must be a number of frames per second > 0, got 'fast'"),
    ],
)
def test_render_bad_seed_and_fps_exit_2_with_one_line(capsys, tmp_path, argv, message):
    code, out, err = run_cli(capsys, "render", "--out", str(tmp_path / "x.gif"), *argv, "--no-progress")
    assert code == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"warehouse-marl render: error: {message} ")
    assert not (tmp_path / "x.gif").exists()


def test_seconds_flags_still_say_seconds(capsys):
    code, _, err = run_cli(capsys, "submit", "x.py", "--decision-timeout", "-2")
    assert code == 2 and "argument --decision-timeout: must be a number of seconds > 0, got -2" in err
    code, _, err = run_cli(capsys, "train", "--out", "unused", "--seed", "-3")
    assert code == 2 and "argument --seed: must be an integer >= 0, got -3" in err


# --------------------------------------------------------------------------- the shared text-table renderer
def test_text_table_layout_with_a_group_label_wider_than_its_columns():
    from warehouse_marl.evaluation.text_table import text_table

    header = ["Scenario", "std", "Diff.", "Diff. %", "CI"]
    rows = [["S1", "1.00", "-2.50", "3.1", "[1, 2]"], ["", "(0.50)", "", "", ""]]
    groups = [("", 1), ("", 1), ("std - a-much-longer-name", 3)]  # 24 characters over 5 + 7 + 6 + 2 gaps = 22
    assert text_table(header, rows, groups=groups) == [
        " " * 18 + "std - a-much-longer-name",
        "Scenario     std  Diff.  Diff. %        CI",  # the last column widened by 2, to fit the label
        "--------  ------  -----  -------  --------",
        "S1          1.00  -2.50      3.1    [1, 2]",
        " " * 10 + "(0.50)",  # no trailing spaces
    ]


def test_text_table_alignment_and_its_errors():
    from warehouse_marl.evaluation.text_table import text_table

    assert text_table(["a", "bb", "c"], [["xyz", "1", "2"]], align="lcr") == ["a    bb  c", "---  --  -", "xyz  1   2"]
    assert text_table(["a", "b"], [["long", "x"]], align="ll") == ["a     b", "----  -", "long  x"]
    with pytest.raises(ValueError, match="align must be 2 letters"):
        text_table(["a", "b"], [], align="l")
    with pytest.raises(ValueError, match="align must be 2 letters"):
        text_table(["a", "b"], [], align="lx")
    with pytest.raises(ValueError, match="groups must cover the 2 columns"):
        text_table(["a", "b"], [], groups=[("g", 3)])
