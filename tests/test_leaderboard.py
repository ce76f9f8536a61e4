"""The leaderboard: submissions in a sandbox, entries, the schema check, tables and the committed entries.

Most tests score on a tiny custom map with a few replications and write to a
temporary leaderboard folder; the repository's ``leaderboard/`` is only read.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.helpers import snapshot
from warehouse_marl.cli import main
from warehouse_marl.evaluation import Limits, SubmissionRejected, evaluate, run_policy_file, seeds_for, submission
from warehouse_marl.evaluation import bounds as bounds_mod
from warehouse_marl.evaluation import leaderboard as lb
from warehouse_marl.evaluation.leaderboard import tables as tables_mod
from warehouse_marl.policies import registry as policy_registry

ROOT = Path(__file__).resolve().parents[1]
BOARD = ROOT / "leaderboard"
STD_FILE = BOARD / "baselines" / "std.py"
RANDOM_FILE = BOARD / "baselines" / "random.py"
EXAMPLE_FILE = BOARD / "examples" / "nearest_idle_aware.py"
FAST = Limits(decision_s=5.0, setup_s=30.0, total_s=120.0)

TINY_NAME = "lbtiny"  # the conftest fixtures' scenario here: lbtinyA2-v0


PNG_STUB = b"\x89PNG\r\n\x1a\n(a stand-in chart)"


@pytest.fixture
def real_chart():
    """Request it to draw the real chart (see ``fast_chart``)."""


def stub_chart(monkeypatch) -> None:
    """A stand-in PNG on both ways to the chart: ``submit`` draws with ``lb.render_chart``, ``regenerate`` with
    ``lb.chart.render_chart``."""
    monkeypatch.setattr(lb, "render_chart", lambda entries: PNG_STUB)
    monkeypatch.setattr(lb.chart, "render_chart", lambda entries: PNG_STUB)
    monkeypatch.setattr(lb.chart, "render_compute_chart", lambda ranked, track: PNG_STUB)


@pytest.fixture(autouse=True)
def fast_chart(request, monkeypatch):
    """Matplotlib takes about a second per chart: tests that do not ask for ``real_chart`` get a stand-in PNG."""
    if "real_chart" not in request.fixturenames:
        stub_chart(monkeypatch)


def policy_file(tmp_path: Path, body: str, name: str = "my_policy.py") -> Path:
    """A submission file with ``body`` (dedented) written to ``tmp_path``."""
    path = tmp_path / name
    path.write_text(textwrap.dedent(body))
    return path


def submit_tiny(tiny, board: Path, path: Path, name: str = "mine", replications: int = 3, **kwargs):
    kwargs.setdefault("limits", FAST)
    return submission.submit(path, name, directory=board, scenarios=[tiny], replications=replications,
                             progress=False, **kwargs)


@pytest.fixture(scope="module")
def template_board(tiny_scenario, tmp_path_factory):
    """A leaderboard folder holding a valid 'std' entry (its policy file committed in baselines/) and a README with a
    hand-written part (made once)."""
    folder = tmp_path_factory.mktemp("template") / "board"
    (folder / "baselines").mkdir(parents=True)
    shutil.copy(STD_FILE, folder / "baselines" / STD_FILE.name)
    (folder / "README.md").write_text(f"# My board\n\nHand-written text.\n\n{lb.GENERATED_MARKER}\n\nold tables\n")
    with pytest.MonkeyPatch.context() as mp:
        stub_chart(mp)
        submission.submit(STD_FILE, "std", directory=folder, scenarios=[tiny_scenario], replications=3,
                          limits=FAST, progress=False)
    return folder


@pytest.fixture
def board(tiny, template_board, tmp_path):
    """A fresh copy of the template leaderboard folder for one test."""
    folder = tmp_path / "board"
    shutil.copytree(template_board, folder)
    return folder


# --------------------------------------------------------------------------- a good submission
def test_good_submission_writes_entry_readme_and_chart(tiny, board, real_chart):
    path = Path(board).parent / "good.py"
    path.write_text(EXAMPLE_FILE.read_text())
    weights = Path(board).parent / "w.json"
    weights.write_text('{"penalty_steps": 30.0, "radius_ft": 6.0}')
    result = submit_tiny(tiny, board, path, "good", weights=weights)
    entry = json.loads((board / "entries" / "good.json").read_text())
    assert entry == result.entry
    assert lb.load_entry(board / "entries" / "good.json") == entry  # the schema accepts what submit writes
    assert entry["name"] == "good" and entry["policy_file"] == "good.py" and entry["weights_file"] == "w.json"
    assert entry["seed_set"] == "official" and entry["replications"] == 3
    block = entry["scenarios"][tiny.id]
    assert [r["seed"] for r in block["per_replication"]] == list(seeds_for(tiny.id, "official", 3))
    assert block["map_sha256"] == tiny.map_sha256
    std_block = json.loads((board / "entries" / "std.json").read_text())["scenarios"][tiny.id]
    for m in ("traffic", "distance", "makespan", "mft"):  # paired difference = STD - entry, seed by seed
        diffs = [s[m] - r[m] for s, r in zip(std_block["per_replication"], block["per_replication"])]
        assert block["vs_std"][m]["mean"] == pytest.approx(sum(diffs) / 3)
        assert block["vs_std"][m]["std_mean"] == pytest.approx(std_block["metrics"][m]["mean"])
    readme = (board / "README.md").read_text()
    assert readme.startswith("# My board\n\nHand-written text.\n")
    assert "old tables" not in readme and readme.count(lb.GENERATED_MARKER) == 1
    mark = lb.UNCOMMITTED_MARK  # good.py is not in the board's baselines/, std.py is
    assert f"| good {mark} |" in readme and "| std |" in readme and f"### {tiny.id}" in readme
    assert readme.count(f"{mark} The entry's policy file") == 1 and "## Lifelong track\n\nNo entries yet." in readme
    assert (board / "chart.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (board / "compute-paper.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "(compute-paper.png)" in readme
    assert not (board / "compute-lifelong.png").exists()  # no lifelong entries: no chart, no link
    assert entry["track"] == "paper" and block["compute"]["decisions"] == block["lookahead"]["decisions"] > 0
    assert result.num_entries == 2 and result.rank in (1, 2)
    assert not list(board.rglob("*.tmp"))


def test_weights_change_the_policy(tiny, tmp_path):
    weights = tmp_path / "huge.json"
    weights.write_text('{"penalty_steps": 1000.0, "radius_ft": 20.0}')
    plain = submit_tiny(tiny, tmp_path / "b", EXAMPLE_FILE, "plain", replications=6).entry
    heavy = submit_tiny(tiny, tmp_path / "b", EXAMPLE_FILE, "heavy", replications=6, weights=weights).entry
    assert plain["weights_sha256"] is None and heavy["weights_sha256"] is not None
    assert plain["scenarios"][tiny.id]["per_replication"] != heavy["scenarios"][tiny.id]["per_replication"]


# --------------------------------------------------------------------------- bad submissions
BAD_POLICIES = {
    "import_error": (
        """
        import a_module_that_does_not_exist_xyz

        def make_policy(weights_path):
            return None
        """,
        ["could not be imported", "ModuleNotFoundError", "a_module_that_does_not_exist_xyz", "my_policy.py:2"],
    ),
    "syntax_error": ("def make_policy(weights_path:\n", ["could not be imported", "SyntaxError"]),
    "no_factory": ("x = 1\n", ["defines no make_policy(weights_path)"]),
    "factory_signature": ("def make_policy():\n    return None\n", ["must accept one argument"]),
    "not_callable": ("def make_policy(weights_path):\n    return 42\n", ["returned 42 (int)", "not callable",
                                                                         "before decision 1"]),
    "factory_raises": (
        "def make_policy(weights_path):\n    raise RuntimeError('no weights here')\n",
        ["make_policy(None) raised RuntimeError: no weights here", "my_policy.py:2"],
    ),
    "reset_raises": (
        """
        class P:
            def reset(self, rng):
                raise KeyError('boom')
            def __call__(self, request):
                return int(request.tasks.ids[0])

        def make_policy(weights_path):
            return P()
        """,
        ["policy.reset(rng) raised KeyError", "before decision 1"],
    ),
    "exception": (
        """
        def make_policy(weights_path):
            def policy(request):
                if request.time > 0:
                    return 1 / 0
                return int(request.tasks.ids[0])
            return policy
        """,
        ["the policy raised ZeroDivisionError: division by zero", "my_policy.py:5, in policy", "decision 3 (t="],
    ),
    "invalid_choice": (
        "def make_policy(weights_path):\n    return lambda request: 0\n",  # task 0 is taken after decision 1
        ["decision 2 (t=0, amr_1)", "returned 0 (int)", "task 0 is not unassigned"],
    ),
    "out_of_range": (
        "def make_policy(weights_path):\n    return lambda request: 999\n",
        ["decision 1 (t=0, amr_0)", "returned 999 (int)", "task 999 is not unassigned"],
    ),
    "wrong_type": (
        "def make_policy(weights_path):\n    return lambda request: 'the nearest one'\n",
        ["decision 1 (t=0, amr_0)", "returned 'the nearest one' (str)", "expected a task id (int) or Decision"],
    ),
    "float_id": (
        "def make_policy(weights_path):\n    return lambda request: 1.0\n",
        ["returned 1.0 (float)", "expected a task id"],
    ),
    "waypoint_obstacle": (
        """
        from warehouse_marl.core import Decision

        def make_policy(weights_path):
            return lambda request: Decision(int(request.tasks.ids[0]), waypoints=[(0, 0)])
        """,
        ["decision 1 (t=0, amr_0)", "waypoint (0, 0) is an obstacle", "Decision(task=0, waypoints=[(0, 0)])"],
    ),
    "waypoint_outside": (
        """
        from warehouse_marl.core import Decision

        def make_policy(weights_path):
            return lambda request: Decision(int(request.tasks.ids[0]), waypoints=[(2, 3), (40, 2)])
        """,
        ["decision 1", "waypoint (40, 2) is not a (row, col) inside the map"],
    ),
    "waypoint_shape": (
        """
        from warehouse_marl.core import Decision

        def make_policy(weights_path):
            return lambda request: Decision(int(request.tasks.ids[0]), waypoints=[(2, 3, 4)])
        """,
        ["decision 1", "waypoint (2, 3, 4) is not a (row, col)"],
    ),
    "waypoints_not_a_sequence": (
        """
        from warehouse_marl.core import Decision

        def make_policy(weights_path):
            return lambda request: Decision(int(request.tasks.ids[0]), waypoints=5)
        """,
        ["decision 1", "waypoints must be a sequence of (row, col), got 5"],
    ),
    # BaseExceptions from the policy's own objects while its choice is applied (outside the policy(request) call).
    "choice_index_raises_keyboard_interrupt": (
        """
        class Sneaky(int):
            def __int__(self):
                raise KeyboardInterrupt
            __index__ = __int__

        def make_policy(weights_path):
            return lambda request: Sneaky(int(request.tasks.ids[0]))
        """,
        ["decision 1 (t=0, amr_0)", "returned 0 (Sneaky), which could not be applied",
         "KeyboardInterrupt (at my_policy.py:4, in __int__)"],
    ),
    "waypoints_iteration_raises_system_exit": (
        """
        from warehouse_marl.core import Decision

        class Points:
            def __iter__(self):
                raise SystemExit(4)

        def make_policy(weights_path):
            return lambda request: Decision(int(request.tasks.ids[0]), waypoints=Points())
        """,
        ["decision 1 (t=0, amr_0)", "which could not be applied", "SystemExit: 4 (at my_policy.py:6, in __iter__)"],
    ),
    "worker_exits": (
        """
        import os

        def make_policy(weights_path):
            def policy(request):
                os._exit(3)
            return policy
        """,
        ["decision 1 (t=0, amr_0)", "the worker process died (exit code 3)"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_POLICIES))
def test_bad_policy_is_rejected_and_board_unchanged(tiny, board, case):
    body, mentions = BAD_POLICIES[case]
    path = policy_file(board.parent, body)
    before = snapshot(board)
    with pytest.raises(SubmissionRejected) as info:
        submit_tiny(tiny, board, path, "bad")
    message = str(info.value)
    assert "\n" not in message and message.startswith("my_policy.py: ")
    for text in mentions:
        assert text in message, message
    if "decision" in " ".join(mentions):
        assert f"scenario {tiny.id}, seed {seeds_for(tiny.id, 'official', 1)[0]}" in message
    assert snapshot(board) == before


def test_hang_is_stopped_by_the_decision_limit(tiny, board):
    path = policy_file(board.parent, """
        import time

        def make_policy(weights_path):
            def policy(request):
                if request.amr == 1:
                    time.sleep(60)
                return int(request.tasks.ids[0])
            return policy
        """)
    before = snapshot(board)
    limits = Limits(decision_s=0.3, setup_s=30.0, total_s=60.0)
    with pytest.raises(SubmissionRejected, match=r"decision 2 \(t=0, amr_1\): policy\(request\) ran past its time "
                                                 r"limit of 0.3 s; the worker was stopped"):
        submit_tiny(tiny, board, path, "slow", limits=limits)
    assert snapshot(board) == before


def test_busy_loop_at_import_is_stopped_by_the_setup_limit(tiny, tmp_path):
    path = policy_file(tmp_path, "while True:\n    pass\n")
    limits = Limits(decision_s=1.0, setup_s=0.5, total_s=60.0)
    with pytest.raises(SubmissionRejected, match="while importing the file .*importing the file ran past its time "
                                                 "limit of 0.5 s"):
        run_policy_file(path, [tiny], [[1, 2]], limits=limits, progress=False)


def test_total_time_limit(tiny, tmp_path):
    path = policy_file(tmp_path, """
        import time

        def make_policy(weights_path):
            def policy(request):
                time.sleep(0.05)
                return int(request.tasks.ids[0])
            return policy
        """)
    limits = Limits(decision_s=5.0, setup_s=30.0, total_s=1.0)
    with pytest.raises(SubmissionRejected, match=r"total time limit of 1 s after \d+ of 40 replications"):
        run_policy_file(path, [tiny], [list(seeds_for(tiny.id, "official", 40))], limits=limits, progress=False)


# --------------------------------------------------------------------------- determinism, STD
def test_identical_results_with_one_and_two_workers(tiny, tmp_path):
    seeds = [list(seeds_for(tiny.id, "official", 8))]
    one = run_policy_file(RANDOM_FILE, [tiny], seeds, workers=1, limits=FAST, progress=False)
    two = run_policy_file(RANDOM_FILE, [tiny], seeds, workers=2, limits=FAST, progress=False)
    assert one.per_replication == two.per_replication
    reference = evaluate([tiny], ["random"], 8, progress=False)[0]["policies"]["random"]["per_replication"]
    assert one.per_replication[0] == reference  # the sandbox runs exactly what Simulation.run runs
    # Whole entries agree too, except the fields that describe the run rather than the policy.
    a = submit_tiny(tiny, tmp_path / "a", RANDOM_FILE, "random", replications=8, workers=1).entry
    b = submit_tiny(tiny, tmp_path / "b", RANDOM_FILE, "random", replications=8, workers=2).entry
    for key in ("date", "wall_time_s", "workers"):
        a.pop(key), b.pop(key)
    for entry in (a, b):  # the compute per decision is the machine's, not the policy's
        compute = entry["scenarios"][tiny.id].pop("compute")
        assert compute["decisions"] == entry["scenarios"][tiny.id]["lookahead"]["decisions"]
    assert a == b


def test_std_entry_equals_evaluate_policy_std(tmp_path, capsys):
    """The sandboxed STD submission gives exactly `warehouse-marl evaluate --policy std` on the same seeds."""
    result = submission.submit(STD_FILE, "std", directory=tmp_path, replications=3, limits=FAST, progress=False)
    code = main(["evaluate", "--scenario", "S1A2,S2A3,S2A4", "--policy", "std", "--replications", "3", "--json",
                 "--no-progress"])
    assert code == 0
    evaluated = json.loads(capsys.readouterr().out)["results"]
    assert list(result.entry["scenarios"]) == [r["scenario"] for r in evaluated] == ["S1A2-v0", "S2A3-v0", "S2A4-v0"]
    for r in evaluated:
        block, std = result.entry["scenarios"][r["scenario"]], r["policies"]["std"]
        assert block["per_replication"] == std["per_replication"]
        for m in ("traffic", "distance", "makespan", "mft"):
            assert block["metrics"][m] == std[m]
            assert block["vs_std"][m]["mean"] == 0.0 and block["vs_std"][m]["ci_low"] == 0.0
    assert result.score == 1.0


# --------------------------------------------------------------------------- atomic writes, overwrite
def test_entry_write_failing_midway_leaves_no_partial_file(tiny, board, monkeypatch):
    entry = json.loads((board / "entries" / "std.json").read_text())
    target = board / "entries" / "std.json"
    old = target.read_bytes()
    broken = copy.deepcopy(entry)
    broken["scenarios"][tiny.id]["per_replication"][-1]["mft"] = float("nan")  # JSON cannot hold it: fails late
    written = []
    real_write = lb.atomic_write

    def spy(path, chunks):
        def counting():
            for chunk in chunks:
                written.append(chunk)
                yield chunk
        return real_write(path, counting())

    monkeypatch.setattr(lb.store, "atomic_write", spy)
    with pytest.raises(ValueError, match="not JSON compliant"):
        submission.write_entry(broken, target)
    assert '"per_replication"' in "".join(written)  # it failed midway: most of the file had gone to the temporary file
    with pytest.raises(ValueError):
        submission.write_entry(broken, board / "entries" / "new.json")
    assert target.read_bytes() == old
    assert not (board / "entries" / "new.json").exists()
    assert sorted(p.name for p in (board / "entries").iterdir()) == ["std.json"]  # no temporary file left


def test_failed_rename_leaves_old_file(tmp_path, monkeypatch):
    target = tmp_path / "x.json"
    target.write_text("old")

    def refuse(src, dst):
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(OSError, match="disk on fire"):
        lb.atomic_write(target, "new")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["x.json"]


def test_existing_name_needs_overwrite(tiny, board):
    before = snapshot(board)
    with pytest.raises(submission.SubmissionError, match="'std' already exists.*--overwrite"):
        submit_tiny(tiny, board, RANDOM_FILE, "std")
    assert snapshot(board) == before
    result = submit_tiny(tiny, board, RANDOM_FILE, "std", overwrite=True)
    assert result.entry["policy_file"] == "random.py" and result.num_entries == 1


@pytest.mark.parametrize("name", ["", "My-Team", "a/b", "../up", ".hidden", "-x", "x" * 65, "a b"])
def test_bad_names(name):
    with pytest.raises(submission.SubmissionError, match="--name"):
        submission.validate_name(name)


# --------------------------------------------------------------------------- the schema check
def _edit(entry: dict, sid: str, case: str):
    e = copy.deepcopy(entry)
    s = e["scenarios"][sid]
    if case == "missing":
        del e["package_version"]
    elif case == "extra":
        e["comment"] = "hi"
    elif case == "version":
        e["schema_version"] = 1  # an entry written before the look-ahead count
    elif case == "lookahead_ratio":
        e["lookahead"]["forks_per_decision"] = 2.0  # std forks 0 times
    elif case == "lookahead_sum":
        s["lookahead"]["forks"] = 3
    elif case == "lookahead_missing":
        del s["lookahead"]
    elif case == "rep_forks":
        s["per_replication"][2]["forks"] = -1
    elif case == "mean_edited":
        s["metrics"]["makespan"]["mean"] -= 10
    elif case == "rep_edited":
        s["per_replication"][0]["makespan"] = "fast"
    elif case == "seed_edited":
        s["per_replication"][1]["seed"] += 1
    elif case == "diff_edited":
        s["vs_std"]["traffic"]["mean"] = 99.0
    elif case == "date":
        e["date"] = "yesterday"
    elif case == "seed_set":
        e["seed_set"] = "dev"
    elif case == "map":
        s["map_sha256"] = "0" * 64
    elif case == "short":
        s["per_replication"].pop()
    elif case == "simulator_missing":
        del e["simulator"]
    elif case == "simulator_map":
        e["simulator"]["scenarios"][sid]["map_sha256"] = "1" * 64
    elif case == "simulator_config":
        e["simulator"]["scenarios"][sid]["config_sha256"] = "2" * 64
    elif case == "simulator_version":
        e["simulator"]["package_version"] = "0.0.0"
    return e


SCHEMA_CASES = {
    "missing": "field package_version: missing",
    "extra": "field comment: unknown field",
    "version": "field schema_version: expected 4 (the entry was written by an older version: score it again)",
    "simulator_missing": "field simulator: missing",
    "simulator_map": "field simulator.scenarios.{sid}.map_sha256: is not scenarios.{sid}.map_sha256",
    "simulator_config": "field simulator.scenarios.{sid}.config_sha256: 222222222222... is not the rules of the registered",
    "simulator_version": "field simulator.package_version: expected",
    "lookahead_ratio": "field lookahead.forks_per_decision: 2.0 is not forks / decisions (0.0)",
    "lookahead_sum": "field scenarios.{sid}.lookahead.forks: 3 is not the sum of per_replication[*].forks (0)",
    "lookahead_missing": "field scenarios.{sid}.lookahead: missing",
    "rep_forks": "field scenarios.{sid}.per_replication[2].forks: expected an integer >= 0, got -1",
    "mean_edited": "field scenarios.{sid}.metrics.makespan.mean:",
    "rep_edited": "field scenarios.{sid}.per_replication[0].makespan: expected an integer >= 0, got \"fast\"",
    "seed_edited": "field scenarios.{sid}.per_replication[1].seed:",
    "diff_edited": "field scenarios.{sid}.vs_std.traffic.mean: 99.0 is not std_mean - metrics.traffic.mean",
    "date": "field date: expected a UTC date",
    "seed_set": "field seed_set: expected \"official\"",
    "map": "field scenarios.{sid}.map_sha256: 000000000000... is not the map of the registered",
    "short": "field scenarios.{sid}.per_replication: expected a list of 3 replications",
}


@pytest.mark.parametrize("case", sorted(SCHEMA_CASES))
def test_hand_edited_entry_is_rejected_naming_file_and_field(tiny, board, capsys, case):
    path = board / "entries" / "std.json"
    path.write_text(json.dumps(_edit(json.loads(path.read_text()), tiny.id, case)))
    expected = f"{path}: " + SCHEMA_CASES[case].format(sid=tiny.id)
    with pytest.raises(lb.EntryError) as info:
        lb.load_entries(board)
    assert str(info.value).startswith(expected), str(info.value)
    before = snapshot(board)
    code = main(["leaderboard", "--leaderboard-dir", str(board), "--write"])
    out, err = capsys.readouterr()
    assert code == 1 and out == "" and err.count("\n") == 1 and expected in err
    assert snapshot(board) == before  # --write wrote nothing


def test_invalid_json_and_wrong_file_name(tiny, board):
    good = (board / "entries" / "std.json").read_text()
    other = board / "entries" / "other.json"
    other.write_text(good)
    with pytest.raises(lb.EntryError, match=r"other\.json: field name: 'std' is not the file's name \('other'\)"):
        lb.load_entries(board)
    other.write_text(good[: len(good) // 2])
    with pytest.raises(lb.EntryError, match=r"other\.json: not valid JSON: .* at line \d+, column \d+"):
        lb.load_entries(board)
    assert '"mft": ' in good
    other.write_text(good.replace('"mft": ', '"mft": NaN, "x": ', 1))
    with pytest.raises(lb.EntryError, match=r"other\.json: not valid JSON: NaN is not allowed"):
        lb.load_entries(board)


def test_submit_refuses_other_replications_before_scoring(tiny, board, monkeypatch):
    monkeypatch.setattr(submission, "run_policy_file", pytest.fail)  # never reached
    with pytest.raises(lb.LeaderboardError, match="std.json: field replications: 3 differs from this run's 4"):
        submit_tiny(tiny, board, RANDOM_FILE, "random", replications=4)


def test_submit_refuses_to_run_on_a_broken_board(tiny, board):
    (board / "entries" / "zz.json").write_text("{}")
    before = snapshot(board)
    with pytest.raises(lb.EntryError, match="zz.json: field schema_version: missing"):
        submit_tiny(tiny, board, RANDOM_FILE, "random")
    assert snapshot(board) == before


def test_entries_with_different_std_baselines_cannot_share_a_table(tiny, board):
    entry = json.loads((board / "entries" / "std.json").read_text())
    block = entry["scenarios"][tiny.id]
    block["vs_std"]["makespan"]["std_mean"] += 1.0  # a different simulator would give a different STD
    block["vs_std"]["makespan"]["mean"] += 1.0
    block["vs_std"]["makespan"]["percent"] = 100 * block["vs_std"]["makespan"]["mean"] / block["vs_std"]["makespan"][
        "std_mean"]
    block["vs_std"]["makespan"]["ci_low"] += 1.0
    block["vs_std"]["makespan"]["ci_high"] += 1.0
    entry["name"] = "other"
    lb.validate_entry(entry)
    submission.write_entry(entry, board / "entries" / "other.json")
    with pytest.raises(lb.LeaderboardError, match="std_mean: .* differs from .*different simulator versions"):
        lb.load_entries(board)


# --------------------------------------------------------------------------- the CLI
def test_cli_check_writes_nothing(tmp_path, capsys):
    code = main(["submit", "--check", str(RANDOM_FILE), "--leaderboard-dir", str(tmp_path / "lb"), "--no-progress"])
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    assert "Check passed: 5 dev replications" in out and "S2A4-v0" in out
    assert not (tmp_path / "lb").exists()


def test_cli_rejection_is_one_line_exit_1(tmp_path, capsys):
    path = policy_file(tmp_path, "def make_policy(weights_path):\n    return lambda request: -1\n")
    board = tmp_path / "lb"
    code = main(["submit", "--check", str(path), "--leaderboard-dir", str(board), "--no-progress"])
    out, err = capsys.readouterr()
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and err.startswith("warehouse-marl submit: rejected: my_policy.py: scenario S1A2-v0, "
                                                    f"seed {seeds_for('S1A2', 'dev', 1)[0]}, decision 1 (t=0, amr_0)")
    assert "returned -1 (int)" in err and "nothing was written" in err
    assert not board.exists()


@pytest.mark.parametrize(
    ("argv", "mentions"),
    [
        (["{std}"], ["--name NAME is required"]),
        (["{std}", "--name", "Bad Name"], ["--name 'Bad Name'"]),
        (["nope.py", "--name", "x"], ["'nope.py' does not exist"]),
        (["{readme}", "--name", "x"], ["must be a Python file ending in .py"]),
        (["{std}", "--name", "x", "--weights", "nope.bin"], ["--weights 'nope.bin': no such file"]),
        (["{std}", "--name", "x", "--decision-timeout", "0"], ["--decision-timeout", "> 0"]),
        (["{std}", "--name", "x", "--workers", "0"], ["--workers"]),
    ],
)
def test_cli_bad_arguments_exit_2(tmp_path, capsys, argv, mentions):
    argv = [a.format(std=STD_FILE, readme=BOARD / "examples" / "nearest_idle_aware.json") for a in argv]
    code = main(["submit", *argv, "--leaderboard-dir", str(tmp_path), "--no-progress"])
    out, err = capsys.readouterr()
    assert code == 2 and out == "" and err.count("\n") == 1
    for text in mentions:
        assert text in err


def test_cli_submit_refuses_a_leaderboard_dir_that_is_a_file_before_scoring(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(submission, "score_policy", pytest.fail)  # it used to score for a minute, then crash
    (tmp_path / "board.txt").write_text("not a folder\n")
    (tmp_path / "lb").mkdir()
    (tmp_path / "lb" / "entries").write_text("not a folder either\n")
    for given, says in (("board.txt", "'board.txt': is not a folder"),
                        ("board.txt/lb", "'board.txt/lb': 'board.txt' is not a folder"),
                        ("lb", "'lb': 'lb/entries' is not a folder")):
        monkeypatch.chdir(tmp_path)
        before = snapshot(tmp_path)
        code = main(["submit", str(STD_FILE), "--name", "x", "--leaderboard-dir", given, "--no-progress"])
        out, err = capsys.readouterr()
        assert code == 2 and out == "" and err.count("\n") == 1, err
        assert err == f"warehouse-marl submit: error: --leaderboard-dir {says}\n"
        assert snapshot(tmp_path) == before


def test_cli_leaderboard_refuses_a_missing_folder(tmp_path, capsys):
    for path, says in ((tmp_path / "nope", "no such folder"), (STD_FILE, "is not a folder")):
        code = main(["leaderboard", "--leaderboard-dir", str(path)])
        out, err = capsys.readouterr()
        assert code == 2 and out == "", out  # not "No entries yet."
        assert err == f"warehouse-marl leaderboard: error: --leaderboard-dir {str(path)!r}: {says}\n"
    assert not (tmp_path / "nope").exists()
    (tmp_path / "empty").mkdir()  # a folder without entries is an empty leaderboard
    assert main(["leaderboard", "--leaderboard-dir", str(tmp_path / "empty")]) == 0
    assert capsys.readouterr().out.startswith("No entries yet.")


def test_cli_leaderboard_prints_tables(tiny, board, capsys):
    submit_tiny(tiny, board, RANDOM_FILE, "random")
    code = main(["leaderboard", "--leaderboard-dir", str(board)])
    out, _ = capsys.readouterr()
    assert code == 0
    assert out.index(" std ") < out.index(" random ")  # STD makespans beat random's on this map
    assert "Score" in out and tiny.id in out and "Diff. %" in out
    code = main(["leaderboard", "--leaderboard-dir", str(board), "--markdown"])
    out, _ = capsys.readouterr()
    assert code == 0 and out == lb.render_markdown(lb.load_entries(board), lifelong=[], board_dir=board,
                                                   compute_charts=True, lifelong_chart_name=lb.LIFELONG_CHART)
    assert "## Paper track" in out and "## Lifelong track\n\nNo entries yet." in out and "ms/decision" in out


def test_checkout_script_runs_check(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(BOARD / "submit.py"), "--check", str(STD_FILE), "--no-progress"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Check passed" in proc.stdout and list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- look-ahead
TWO_FORKS = """
    import numpy as np


    class TwoForks:
        \"\"\"STD's choice, after forking the simulator twice: a stand-in for a look-ahead policy.\"\"\"

        def __call__(self, request):
            request.fork().fork()
            return int(request.tasks.ids[np.argmin(request.distances_to_pickups())])


    def make_policy(weights_path):
        return TwoForks()
"""


def test_sandbox_counts_forks_per_decision_as_evaluate_does(tiny, board, monkeypatch):
    path = policy_file(board.parent, TWO_FORKS, "two_forks.py")
    entry = submit_tiny(tiny, board, path, "two-forks").entry
    block = entry["scenarios"][tiny.id]
    decisions = sum(r["decisions"] for r in block["per_replication"])
    assert decisions >= 3 * 2 and all(r["forks"] == 2 * r["decisions"] for r in block["per_replication"])
    assert block["lookahead"] == entry["lookahead"] == {"forks": 2 * decisions, "decisions": decisions,
                                                        "forks_per_decision": 2.0}
    std = lb.load_entry(board / "entries" / "std.json")
    assert std["lookahead"] == {"forks": 0, "decisions": decisions, "forks_per_decision": 0.0}
    assert block["metrics"] == std["scenarios"][tiny.id]["metrics"]  # it dispatches as STD does
    # The same policy, registered, through warehouse-marl evaluate: the same rows, forks included.
    namespace: dict = {}
    exec(textwrap.dedent(TWO_FORKS), namespace)
    monkeypatch.setitem(policy_registry._REGISTRY, "two-forks", (namespace["TwoForks"], {}))
    (result,) = evaluate([tiny], ["two-forks"], 3, progress=False)
    assert result["policies"]["two-forks"]["per_replication"] == block["per_replication"]
    assert result["policies"]["two-forks"]["lookahead"] == 2.0
    text = lb.render_text(lb.load_entries(board))
    assert "2.0 forks/decision" in text and "none" in text


def test_lookahead_cell():
    assert lb.format_lookahead({"forks": 0, "decisions": 9, "forks_per_decision": 0.0}) == "none"
    assert lb.format_lookahead({"forks": 113, "decisions": 10, "forks_per_decision": 11.3}) == "11.3 forks/decision"
    assert lb.format_lookahead({"forks": 1, "decisions": 200, "forks_per_decision": 0.005}) == "0.005 forks/decision"


# --------------------------------------------------------------------------- the lower bound and the gap closed
def write_bounds(path: Path, scenario, bounds: dict[int, int]) -> Path:
    """A bounds file (``maps/bounds.json`` layout) with ``{seed: bound}`` for one scenario."""
    rows = [{"seed": s, "work_bound": b, "bound": b, "optimum": b, "optimal": True, "seconds": 0.1}
            for s, b in bounds.items()]
    block = {"map_sha256": scenario.map_sha256, "config": repr(scenario.config), "seed_set": "official",
             "seeds": rows}
    path.write_text(json.dumps({"note": "test", "solver": {"name": "test"}, "scenarios": {scenario.id: block}}))
    return path


def test_board_shows_the_lower_bound_row_and_the_gap_closed(tiny, board, capsys, monkeypatch):
    submit_tiny(tiny, board, RANDOM_FILE, "random")
    entries = lb.load_entries(board)
    seeds = list(seeds_for(tiny.id, "official", 3))
    path = write_bounds(board.parent / "bounds.json", tiny, dict(zip(seeds, (20, 26, 35))))
    bound = 27.0
    std_mean = entries[1]["scenarios"][tiny.id]["metrics"]["makespan"]["mean"]
    rnd_mean = entries[0]["scenarios"][tiny.id]["metrics"]["makespan"]["mean"]
    closed = 100 * (std_mean - rnd_mean) / (std_mean - bound)
    assert lb.lower_bounds(entries, path) == {tiny.id: bound}
    assert lb.entry_gap_closed(entries[1]["scenarios"][tiny.id], bound) == 0.0
    assert lb.entry_gap_closed(entries[0]["scenarios"][tiny.id], bound) == pytest.approx(closed / 100)

    md = lb.render_markdown(entries, None, bounds_path=path)
    ratio = f"{bound / std_mean:.3f}"
    assert "| Rank | Entry | Look-ahead | Score | " + tiny.id + " | gap closed | ms/decision | Package | Date |" in md
    assert f"| - | {lb.BOUND_LABEL} | - | {ratio} | {ratio} | 100.0% | - | - | - |" in md  # first, unranked
    assert "| 1 | std | none | 1.000 | 1.000 [1.000, 1.000] | 0.0% |" in md
    assert "| 2 | random | none | " in md and f"| {closed:.1f}% |" in md
    row = next(line for line in md.splitlines() if line.startswith(f"| {lb.BOUND_LABEL} |"))  # the scenario table
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:8] == ["-"] * 7  # look-ahead, traffic and distance
    assert cells[8:12] == [f"{bound:.2f}", f"{std_mean - bound:.2f}", f"{100 * (std_mean - bound) / std_mean:.2f}",
                           "100.0%"]
    assert cells[12:] == ["-"] * 5  # the gap closed against the best-known (none here), mft and the compute
    assert md.index(f"| - | {lb.BOUND_LABEL} |") < md.index("| 1 | std |")
    assert lb.BEST_KNOWN_LABEL not in md  # no best-known solutions for this scenario

    text = lb.render_text(entries, path, lifelong=[], board_dir=board)
    assert lb.BOUND_LABEL in text and f"{closed:.1f}%" in text and "0.0%" in text
    assert f"random {lb.UNCOMMITTED_MARK}" in text and f"std {lb.UNCOMMITTED_MARK}" not in text
    monkeypatch.setattr(bounds_mod, "bounds_path", lambda: path)  # the shipped file, as the CLI reads it
    assert main(["leaderboard", "--leaderboard-dir", str(board)]) == 0
    assert capsys.readouterr().out == text
    lb.regenerate(board)
    assert f"| - | {lb.BOUND_LABEL} |" in (board / "README.md").read_text()


def test_board_shows_the_best_known_row_and_the_gap_closed_against_it(tiny, board, monkeypatch):
    submit_tiny(tiny, board, RANDOM_FILE, "random")
    entries = lb.load_entries(board)
    seeds = list(seeds_for(tiny.id, "official", 3))
    path = write_bounds(board.parent / "bounds.json", tiny, dict(zip(seeds, (20, 26, 35))))
    bound, best = 27.0, 28.5
    monkeypatch.setattr(tables_mod, "best_known_means", lambda entries: {tiny.id: best})
    std_mean = entries[1]["scenarios"][tiny.id]["metrics"]["makespan"]["mean"]
    rnd_mean = entries[0]["scenarios"][tiny.id]["metrics"]["makespan"]["mean"]
    md = lb.render_markdown(entries, None, bounds_path=path)
    ratio, closed = f"{best / std_mean:.3f}", 100 * (std_mean - best) / (std_mean - bound)
    assert f"| - | {lb.BEST_KNOWN_LABEL} | - | {ratio} | {ratio} | {closed:.1f}% | - | - | - |" in md
    assert md.index(f"| - | {lb.BOUND_LABEL} |") < md.index(f"| - | {lb.BEST_KNOWN_LABEL} |") < md.index("| 1 | std |")
    row = next(line for line in md.splitlines() if line.startswith(f"| {lb.BEST_KNOWN_LABEL} |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[8:13] == [f"{best:.2f}", f"{std_mean - best:.2f}", f"{100 * (std_mean - best) / std_mean:.2f}",
                           f"{closed:.1f}%", "100.0%"]
    row = next(line for line in md.splitlines() if line.startswith("| random"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[12] == f"{100 * (std_mean - rnd_mean) / (std_mean - best):.1f}%"
    assert "Gap closed (best-known)" in md and "maps/best_known.json" in md


def test_board_without_bounds_has_no_row_and_no_gap(tiny, board, capsys, monkeypatch):
    entries = lb.load_entries(board)
    missing = board.parent / "no-bounds.json"
    partial = write_bounds(board.parent / "partial.json", tiny, {seeds_for(tiny.id, "official", 1)[0]: 20})
    for path in (missing, partial):
        md = lb.render_markdown(entries, None, bounds_path=path)
        assert lb.BOUND_LABEL not in md and "| 1 | std | none | 1.000 | 1.000 [1.000, 1.000] | - |" in md
        assert lb.BOUND_LABEL not in lb.render_text(entries, path)
    broken = board.parent / "broken.json"
    broken.write_text("[]")
    monkeypatch.setattr(bounds_mod, "bounds_path", lambda: broken)
    code = main(["leaderboard", "--leaderboard-dir", str(board)])
    out, err = capsys.readouterr()
    assert code == 1 and out == "" and err.count("\n") == 1 and "broken.json" in err


# --------------------------------------------------------------------------- the package's layout
def _package_imports() -> dict[str, set[str]]:
    """``{module: modules of the leaderboard package it imports}``, at the top or inside a function."""
    import ast

    folder = Path(lb.__file__).parent
    prefix = "warehouse_marl.evaluation.leaderboard."
    graph = {}
    for path in sorted(folder.glob("*.py")):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                names.add(node.module)
                names.update(f"{node.module}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
        graph[path.stem] = {n[len(prefix):].split(".")[0] for n in names if n.startswith(prefix)} | (
            {"matplotlib"} if any(n.split(".")[0] == "matplotlib" for n in names) else set())
    return graph


def test_leaderboard_modules_import_one_way_and_only_chart_imports_matplotlib():
    graph = _package_imports()
    assert {m for m, deps in graph.items() if "matplotlib" in deps} == {"chart"}
    order = ["schema", "store", "ranking", "tracks", "pareto", "tables", "chart", "readme"]  # each imports only
    # modules before it
    assert sorted(graph) == sorted([*order, "__init__"])
    for i, module in enumerate(order):
        assert graph[module] - {"matplotlib"} <= set(order[:i]), (module, graph[module])
    assert graph["__init__"] == set(order)


def test_importing_the_leaderboard_does_not_load_matplotlib():
    code = "import sys; import warehouse_marl.evaluation.leaderboard; print('matplotlib' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "False", proc.stderr


# --------------------------------------------------------------------------- the committed leaderboard
def test_committed_entries_are_valid_and_the_readme_is_current():
    entries = lb.load_entries(BOARD)
    names = [e["name"] for e in entries]
    assert {"std", "random"} <= set(names)
    for e in entries:
        assert list(e["scenarios"]) == ["S1A2-v0", "S2A3-v0", "S2A4-v0"] and e["replications"] == 100
    readme = (BOARD / "README.md").read_text()
    stale = "leaderboard/README.md is stale: run warehouse-marl leaderboard --write"
    lifelong = lb.load_track(BOARD, "lifelong")
    assert readme == lb.readme_text(readme, entries, lifelong=lifelong, board_dir=BOARD), stale
    assert (BOARD / "chart.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_committed_std_and_random_entries_match_evaluate():
    """If this fails the simulator's numbers changed: score the baselines again (leaderboard/README.md)."""
    results = evaluate(["S1A2", "S2A3", "S2A4"], ["std", "random"], 100, progress=False)
    for name in ("std", "random"):
        entry = lb.load_entry(BOARD / "entries" / f"{name}.json")
        for r in results:
            assert entry["scenarios"][r["scenario"]]["per_replication"] == r["policies"][name]["per_replication"], (
                f"leaderboard/entries/{name}.json is stale for {r['scenario']}"
            )
