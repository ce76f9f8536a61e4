"""Provenance: `warehouse-marl verify` re-scores an entry from its files; `leaderboard --check-sample` refuses a
board whose entries the current simulator does not reproduce."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest

from tests.helpers import snapshot
from warehouse_marl.cli import main
from warehouse_marl.core import scenarios as scenarios_mod
from warehouse_marl.evaluation import Limits, run_policy_file, seeds_for, submission
from warehouse_marl.evaluation import leaderboard as lb

ROOT = Path(__file__).resolve().parents[1]
STD_FILE = ROOT / "leaderboard" / "baselines" / "std.py"
RANDOM_FILE = ROOT / "leaderboard" / "baselines" / "random.py"
FAST = Limits(decision_s=5.0, setup_s=30.0, total_s=120.0)
N = 3

TINY_NAME = "verifytiny"  # the conftest fixtures' scenario here: verifytinyA2-v0


@pytest.fixture
def tiny(tiny, monkeypatch):
    """conftest's registered tiny scenario, with a stand-in for the leaderboard chart."""
    for owner in (lb, lb.chart):  # submit draws through lb.render_chart, leaderboard --write through lb.chart's
        monkeypatch.setattr(owner, "render_chart", lambda entries: b"\x89PNG\r\n\x1a\n(stand-in)")
    return tiny


@pytest.fixture
def board(tiny, tmp_path):
    """A board with the tiny STD and random entries, and their policy files in baselines/."""
    folder = tmp_path / "board"
    for file, name in ((STD_FILE, "std"), (RANDOM_FILE, "random")):
        submission.submit(file, name, directory=folder, scenarios=[tiny], replications=N, limits=FAST,
                          progress=False)
    (folder / "baselines").mkdir()
    for file in (STD_FILE, RANDOM_FILE):
        shutil.copy(file, folder / "baselines" / file.name)
    return folder


def forge(board: Path, tiny, name: str = "std") -> Path:
    """A schema-valid entry for std.py whose first replication claims 5 time steps less than std.py gives."""
    seeds = [list(seeds_for(tiny.id, "official", N))]
    result = run_policy_file(STD_FILE, [tiny], seeds, limits=FAST, progress=False)
    rows = [dict(r) for r in result.per_replication[0]]
    rows[0]["makespan"] -= 5
    forged = dataclasses.replace(result, per_replication=[rows])
    std_rows = [r for r in result.per_replication]
    entry = submission.build_entry(name, STD_FILE, None, [tiny], "official", N, forged, std_rows, 1, FAST)
    lb.validate_entry(entry)
    return submission.write_entry(entry, lb.entry_path(board, name))


def test_verify_reproduces(board, capsys):
    code = main(["verify", str(board / "entries" / "random.json"), "--policy", str(RANDOM_FILE), "--no-progress"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert out.count("\n") == 1 and out.startswith("random: reproduces: 3 replications on verifytinyA2-v0")


def test_verify_reports_every_difference_of_a_forged_entry(board, tiny, capsys):
    path = forge(board, tiny)
    code = main(["verify", str(path), "--policy", str(STD_FILE), "--no-progress"])
    out, err = capsys.readouterr()
    assert code == 1
    first = seeds_for(tiny.id, "official", 1)[0]
    lines = out.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"makespan, scenario {tiny.id}, seed {first}: entry ")
    assert "does not reproduce: 1 difference(s)" in err


def test_verify_with_another_file_reports_its_hash_and_its_numbers(board, capsys):
    code = main(["verify", str(board / "entries" / "random.json"), "--policy", str(STD_FILE), "--no-progress",
                 "--sample", "1"])
    out, _ = capsys.readouterr()
    assert code == 1
    assert out.splitlines()[0].startswith("policy_sha256: entry '")
    assert "distance, scenario" in out


def test_entries_record_the_simulator(board, tiny):
    entry = lb.load_entry(board / "entries" / "std.json")
    assert entry["schema_version"] == lb.SCHEMA_VERSION == 4 and entry["track"] == "paper"
    assert entry["simulator"]["scenarios"] == {tiny.id: {"map_sha256": tiny.load_map().sha256,
                                                         "config_sha256": tiny.config_sha256}}


def test_leaderboard_check_sample_writes_a_board_that_reproduces(board, capsys):
    code = main(["leaderboard", "--leaderboard-dir", str(board), "--write", "--check-sample", "2"])
    _, err = capsys.readouterr()
    assert code == 0, err
    assert "random: 2 replications re-run, 0 differences" in err


def test_leaderboard_check_sample_refuses_a_forged_entry(board, tiny, capsys):
    forge(board, tiny)
    before = snapshot(board)
    code = main(["leaderboard", "--leaderboard-dir", str(board), "--write", "--check-sample", "1"])
    _, err = capsys.readouterr()
    assert code == 1 and "std: makespan, scenario" in err and "nothing was written" in err
    assert snapshot(board) == before


def test_leaderboard_check_refuses_entries_of_another_simulator(board, tiny, capsys, monkeypatch):
    """STD's numbers change with the rules: every entry's STD baseline is then stale."""
    slower = dataclasses.replace(tiny, config=dataclasses.replace(tiny.config, load_steps=tiny.config.load_steps + 1))
    monkeypatch.setitem(scenarios_mod._SCENARIOS, tiny.id, slower)
    code = main(["leaderboard", "--leaderboard-dir", str(board), "--check-sample", "0"])
    _, err = capsys.readouterr()
    assert code == 1
    assert "config_sha256" in err  # the validator sees the rules changed before anything is re-run
