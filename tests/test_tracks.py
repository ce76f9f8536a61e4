"""The board's two tracks: schema 4 (track, compute, lifelong blocks), ranking per track, the Pareto front, the
committed-file check and the README with both tracks.

Entries here are built by ``submission.build_entry`` from made-up replications (no policy runs), so every number
is known and the tests take well under a second each.
"""

from __future__ import annotations

import copy
import json
import math
import shutil
from pathlib import Path

import pytest

from warehouse_marl.core.lifelong_bounds import scenario_bounds
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.evaluation import leaderboard as lb
from warehouse_marl.evaluation import submission
from warehouse_marl.evaluation.harness import SandboxResult
from warehouse_marl.evaluation.leaderboard import tracks as tracks_mod
from warehouse_marl.evaluation.limits import Limits

ROOT = Path(__file__).resolve().parents[1]
STD_FILE = ROOT / "leaderboard" / "baselines" / "std.py"
PAPER = list(lb.TRACK_SCENARIOS["paper"])
LIFELONG = list(lb.TRACK_SCENARIOS["lifelong"])
N = 4
PNG_STUB = b"\x89PNG\r\n\x1a\n(a stand-in chart)"


def fake_rows(sid: str, scale: float, n: int = N) -> list[dict]:
    """Replications on the official seeds: makespan and flow times times ``scale``, throughput divided by it."""
    lifelong = get_scenario(sid).track == "lifelong"
    rows = []
    for i, seed in enumerate(seeds_for(sid, "official", n)):
        row = {"seed": seed, "traffic": 10 + i, "distance": 500 + 7 * i, "makespan": round((300 + 9 * i * i) * scale),
               "mft": (50.0 + i) * scale, "forks": 0, "decisions": 20 + i}
        if lifelong:
            row.update(makespan=5000, throughput=(40.0 + i * i) / scale, flow_mean=(100.0 + 3 * i * i) * scale,
                       flow_p95=(200.0 + i) * scale, wait_mean=30.0 + i, backlog=3, utilisation=0.9, lost_steps=0,
                       arrivals=100 + i, deliveries=99 + i)
        rows.append(row)
    return rows


def compute(rows: list[dict], cpu_ms: float) -> dict:
    return {"decisions": sum(r["decisions"] for r in rows), "cpu_ms_median": cpu_ms, "cpu_ms_p99": 4 * cpu_ms,
            "wall_ms_median": cpu_ms + 0.2, "wall_ms_p99": 4 * cpu_ms + 0.5}


def make_entry(name: str, sids: list[str], scale: float, cpu_ms: float = 0.5, policy: Path = STD_FILE) -> dict:
    """An entry whose replications are STD's (scale 1) scaled by ``scale``, paired with STD's (scale 1)."""
    scenarios = [get_scenario(sid) for sid in sids]
    rows = [fake_rows(sid, scale) for sid in sids]
    result = SandboxResult(rows, [0] * len(sids), 1.5, submission._sha256(policy), None, 1,
                           [compute(r, cpu_ms) for r in rows])
    std = [fake_rows(sid, 1.0) for sid in sids]
    return submission.build_entry(name, policy, None, scenarios, "official", N, result, std, 1, Limits())


def write(folder: Path, entry: dict) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    return submission.write_entry(entry, folder / f"{entry['name']}.json")


@pytest.fixture(autouse=True)
def stub_charts(monkeypatch):
    monkeypatch.setattr(lb.chart, "render_chart", lambda entries: PNG_STUB)
    monkeypatch.setattr(lb.chart, "render_compute_chart", lambda ranked, track: PNG_STUB)


@pytest.fixture(scope="module")
def lifelong_entry() -> dict:
    return make_entry("fast", LIFELONG, 0.9)


@pytest.fixture(scope="module")
def paper_entry() -> dict:
    return make_entry("quick", PAPER, 0.95)


# --------------------------------------------------------------------------- schema 4
def test_built_entries_carry_their_track_and_compute(lifelong_entry, paper_entry):
    assert lifelong_entry["schema_version"] == lb.SCHEMA_VERSION == 4
    assert list(lifelong_entry)[:3] == ["schema_version", "track", "name"]
    assert lifelong_entry["track"] == "lifelong" and paper_entry["track"] == "paper"
    block = lifelong_entry["scenarios"]["S2A8-K12-v0"]
    assert tuple(block) == lb.LIFELONG_SCENARIO_FIELDS and block["primary"] == "throughput"
    assert tuple(paper_entry["scenarios"]["S2A4-v0"]) == lb.SCENARIO_FIELDS
    assert block["compute"]["decisions"] == block["lookahead"]["decisions"] == sum(20 + i for i in range(N))
    assert lb.validate_entry(lifelong_entry, "fast.json", track="lifelong") is lifelong_entry
    assert lb.validate_entry(paper_entry, "quick.json", track="paper") is paper_entry


def test_build_entry_refuses_scenarios_of_both_tracks():
    with pytest.raises(ValueError, match="one track's scenarios"):
        make_entry("mixed", ["S2A4-v0", "S2A8-K12-v0"], 1.0)


def _edited(entry: dict, case: str) -> dict:
    e = copy.deepcopy(entry)
    sid = next(iter(e["scenarios"]))
    block = e["scenarios"][sid]
    if case == "track_unknown":
        e["track"] = "marathon"
    elif case == "track_missing":
        del e["track"]
    elif case == "compute_missing":
        del block["compute"]
    elif case == "compute_decisions":
        block["compute"]["decisions"] += 1
    elif case == "compute_negative":
        block["compute"]["wall_ms_p99"] = -1.0
    elif case == "compute_order":
        block["compute"]["cpu_ms_median"] = block["compute"]["cpu_ms_p99"] + 1.0
    elif case == "compute_extra":
        block["compute"]["gpu_ms"] = 1.0
    elif case == "version_3":
        e["schema_version"] = 3
    elif case == "primary":
        e["scenarios"]["S2A8-K12-v0"]["primary"] = "flow_mean"
    elif case == "block_track":
        block["track"] = "paper"
    elif case == "rep_lifelong_field":
        del block["per_replication"][1]["arrivals"]
    elif case == "rep_lifelong_value":
        block["per_replication"][2]["throughput"] = -3.0
    elif case == "metric_lifelong":
        block["metrics"]["flow_mean"]["mean"] += 1.0
    elif case == "diff_lifelong":
        block["vs_std"]["throughput"]["mean"] += 1.0
    return e


LIFELONG_CASES = {
    "track_unknown": 'field track: expected "paper" or "lifelong", got "marathon"',
    "track_missing": "field track: missing",
    "compute_missing": "field scenarios.{sid}.compute: missing",
    "compute_decisions": "field scenarios.{sid}.compute.decisions: 87 is not the scenario's lookahead.decisions (86)",
    "compute_negative": "field scenarios.{sid}.compute.wall_ms_p99: expected a number of milliseconds >= 0, got -1.0",
    "compute_order": "field scenarios.{sid}.compute.cpu_ms_median: 3.0 is above cpu_ms_p99 (2.0)",
    "compute_extra": "field scenarios.{sid}.compute.gpu_ms: unknown field",
    "version_3": "field schema_version: expected 4 (the entry was written by an older version: score it again), got 3",
    "primary": 'field scenarios.S2A8-K12-v0.primary: expected "throughput" (the primary measure of S2A8-K12-v0)',
    "block_track": 'field scenarios.{sid}.track: expected "lifelong", got "paper"',
    "rep_lifelong_field": "field scenarios.{sid}.per_replication[1].arrivals: missing",
    "rep_lifelong_value": "field scenarios.{sid}.per_replication[2].throughput: expected a number >= 0",
    "metric_lifelong": "field scenarios.{sid}.metrics.flow_mean.mean:",
    "diff_lifelong": "field scenarios.{sid}.vs_std.throughput.mean:",
}


@pytest.mark.parametrize("case", sorted(LIFELONG_CASES))
def test_a_bad_lifelong_entry_is_refused_in_one_line_naming_file_and_field(lifelong_entry, tmp_path, case):
    folder = lb.track_dir(tmp_path, "lifelong") / "entries"
    path = folder / "fast.json"
    folder.mkdir(parents=True)
    path.write_text(json.dumps(_edited(lifelong_entry, case)))
    with pytest.raises(lb.EntryError) as info:
        lb.load_track(tmp_path, "lifelong")
    message = str(info.value)
    assert message.startswith(f"{path}: " + LIFELONG_CASES[case].format(sid=LIFELONG[0])), message
    assert "\n" not in message


def test_an_entry_in_the_other_tracks_folder_is_refused(lifelong_entry, paper_entry, tmp_path):
    write(tmp_path / "entries", lifelong_entry)
    with pytest.raises(lb.EntryError, match=r"fast\.json: field track: 'lifelong' is not the track of the folder"):
        lb.load_track(tmp_path, "paper")
    board = tmp_path / "other"
    write(lb.track_dir(board, "lifelong") / "entries", paper_entry)
    with pytest.raises(lb.EntryError, match=r"quick\.json: field track: 'paper' is not the track of the folder"):
        lb.load_track(board, "lifelong")


def test_a_scenario_of_the_other_track_is_refused(paper_entry):
    forged = copy.deepcopy(paper_entry)
    forged["track"] = "lifelong"
    with pytest.raises(lb.EntryError, match=r"^x\.json: field scenarios\.S1A2-v0: a scenario of the paper track, in "
                                            r"an entry of the lifelong track"):
        lb.validate_entry(forged, "x.json")


def test_load_track_without_a_folder_is_empty_and_entries_share_one_track(tmp_path, lifelong_entry, paper_entry):
    assert lb.load_track(tmp_path, "lifelong") == [] and lb.load_track(tmp_path / "none", "paper") == []
    assert lb.track_dir(tmp_path, "paper") == tmp_path and lb.track_dir(tmp_path, "lifelong") == tmp_path / "lifelong"
    with pytest.raises(ValueError, match="unknown track 'x'"):
        lb.track_dir(tmp_path, "x")
    with pytest.raises(lb.LeaderboardError, match="field track: 'paper' differs"):
        lb.check_compatible([lifelong_entry, paper_entry])


def test_rescoring_compares_lifelong_fields_and_stds_lifelong_means(lifelong_entry):
    sid = "S2A8-K12-v0"
    block = lifelong_entry["scenarios"][sid]
    std_rows = fake_rows(sid, 1.0)
    assert submission.std_mean_differences(sid, std_rows, block["vs_std"]) == []
    moved = [{**r, "throughput": r["throughput"] + 1.0} for r in std_rows]
    fields = [d.field for d in submission.std_mean_differences(sid, moved, block["vs_std"])]
    assert fields == ["std_mean.throughput"]
    assert set(lb.replication_fields(True)) == set(block["per_replication"][0])


# --------------------------------------------------------------------------- ranking
def test_rank_track_lifelong_ratios_intervals_and_inverted_throughput(lifelong_entry, monkeypatch):
    monkeypatch.setattr(tracks_mod, "_lifelong_bound_mean", lambda sid, sha, seeds: None)  # bounds: next test
    std = make_entry("std", LIFELONG, 1.0, cpu_ms=0.2)
    slow = make_entry("slow", LIFELONG[:3], 1.2)  # incomplete: ranks last though its score is defined
    ranked = lb.rank_track([slow, std, lifelong_entry], "lifelong")
    assert [r["name"] for r in ranked] == ["fast", "std", "slow"] and [r["rank"] for r in ranked] == [1, 2, 3]
    assert [r["complete"] for r in ranked] == [True, True, False]
    fast = ranked[0]
    assert fast["score"] == pytest.approx(0.9) and ranked[1]["score"] == pytest.approx(1.0)
    assert set(fast) >= {"entry", "name", "rank", "score", "per_scenario", "lookahead", "ms_per_decision", "committed"}
    assert fast["lookahead"] == "none" and fast["ms_per_decision"] == pytest.approx(0.5) and fast["committed"]
    flow = fast["per_scenario"]["S2A4-P85-v0"]
    d = lifelong_entry["scenarios"]["S2A4-P85-v0"]["vs_std"]["flow_mean"]
    assert flow["measure"] == "flow_mean" and flow["ratio"] == pytest.approx(flow["mean"] / flow["std_mean"])
    assert flow["ci_low"] == pytest.approx(1 - d["ci_high"] / d["std_mean"])
    assert flow["ci_high"] == pytest.approx(1 - d["ci_low"] / d["std_mean"])
    pool = fast["per_scenario"]["S2A8-K12-v0"]
    d = lifelong_entry["scenarios"]["S2A8-K12-v0"]["vs_std"]["throughput"]
    assert pool["measure"] == "throughput" and pool["mean"] > pool["std_mean"]  # more throughput: a ratio below 1
    assert pool["ratio"] == pytest.approx(pool["std_mean"] / pool["mean"]) == pytest.approx(0.9)
    assert pool["ci_low"] == pytest.approx(d["std_mean"] / (d["std_mean"] - d["ci_low"]))
    assert pool["ci_high"] == pytest.approx(d["std_mean"] / (d["std_mean"] - d["ci_high"]))
    assert pool["ci_low"] < pool["ratio"] < pool["ci_high"]
    assert pool["cpu_ms_median"] == 0.5 and pool["cpu_ms_p99"] == 2.0 and pool["wall_ms_p99"] == 2.5
    assert math.isnan(pool["gap_closed"])


def test_gap_closed_against_the_lifelong_bounds(lifelong_entry, monkeypatch):
    std = make_entry("std", LIFELONG, 1.0)
    bounds = {sid: (150.0 if sid == "S2A8-K12-v0" else 50.0) for sid in LIFELONG}
    monkeypatch.setattr(tracks_mod, "_lifelong_bound_mean", lambda sid, sha, seeds: bounds[sid])
    assert lb.track_bound_rows([std, lifelong_entry], "lifelong") == bounds
    rows = {r["name"]: r for r in lb.rank_track([std, lifelong_entry], "lifelong")}
    for sid in LIFELONG:
        assert rows["std"]["per_scenario"][sid]["gap_closed"] == 0.0
        p = rows["fast"]["per_scenario"][sid]
        if sid == "S2A8-K12-v0":  # the bound is above: (entry - STD) / (bound - STD)
            assert p["gap_closed"] == pytest.approx((p["mean"] - p["std_mean"]) / (150.0 - p["std_mean"]))
        else:  # the bound is below: (STD - entry) / (STD - bound)
            assert p["gap_closed"] == pytest.approx((p["std_mean"] - p["mean"]) / (p["std_mean"] - 50.0))
        assert 0 < p["gap_closed"] < 1


def test_track_bound_rows_are_the_lifelong_bounds_of_the_entries_seeds(lifelong_entry):
    bounds = lb.track_bound_rows([lifelong_entry], "lifelong")
    for sid in ("S2A4-P85-v0", "S2A8-K12-v0"):
        seeds = seeds_for(sid, "official", N)
        assert bounds[sid] == pytest.approx(float(scenario_bounds(get_scenario(sid), seeds).mean()))
    flow, pool = bounds["S2A4-P85-v0"], bounds["S2A8-K12-v0"]
    assert flow < 100.0 < pool  # below STD's flow time (100+), above its throughput (40+)


def test_rank_track_paper_is_the_makespan_ratio(paper_entry, tmp_path):
    std = make_entry("std", PAPER, 1.0)
    ranked = lb.rank_track([std, paper_entry], "paper", bounds_path=tmp_path / "none.json")
    assert [r["name"] for r in ranked] == ["quick", "std"]
    for sid in PAPER:
        p = ranked[0]["per_scenario"][sid]
        assert p["measure"] == "makespan"
        assert (p["ratio"], p["ci_low"], p["ci_high"]) == pytest.approx(
            lb.relative_makespan(paper_entry["scenarios"][sid]))
        assert math.isnan(p["gap_closed"])  # no bounds file
    assert ranked[0]["score"] == pytest.approx(lb.rank([std, paper_entry])[0]["score"])


# --------------------------------------------------------------------------- compute: the Pareto front, the chart
@pytest.mark.parametrize("xs, ys, front", [
    ([], [], []),
    ([1.0], [1.0], [True]),
    ([1.0, 2.0, 3.0], [3.0, 2.0, 1.0], [True, True, True]),  # a trade-off: all on the front
    ([1.0, 2.0, 0.5], [1.0, 2.0, 3.0], [True, False, True]),  # (2, 2) is beaten on both by (1, 1)
    ([1.0, 1.0], [1.0, 2.0], [True, False]),  # as fast and better
    ([1.0, 1.0], [1.0, 1.0], [True, True]),  # equal points
    ([float("nan"), 2.0], [0.1, 2.0], [False, True]),  # a point without compute is never on it
])
def test_pareto_front(xs, ys, front):
    assert lb.pareto_front(xs, ys) == front


def test_pareto_front_needs_one_y_per_x():
    with pytest.raises(ValueError, match="one y per x"):
        lb.pareto_front([1.0], [])


def test_compute_chart_is_a_png(paper_entry, monkeypatch):
    monkeypatch.undo()  # the real chart
    ranked = lb.rank_track([make_entry("std", PAPER, 1.0, cpu_ms=0.2), paper_entry], "paper")
    png = lb.render_compute_chart(ranked, "paper")
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert lb.render_compute_chart([], "lifelong")[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- committed policy files
def test_policy_committed(paper_entry, tmp_path):
    assert not lb.policy_committed(paper_entry, tmp_path)  # no baselines/
    (tmp_path / "baselines").mkdir()
    shutil.copy(STD_FILE, tmp_path / "baselines" / "std.py")
    assert lb.policy_committed(paper_entry, tmp_path)
    assert submission.baseline_files(tmp_path, paper_entry) == (tmp_path / "baselines" / "std.py", None)
    weighted = {**paper_entry, "weights_file": "w.json", "weights_sha256": "0" * 64}
    assert not lb.policy_committed(weighted, tmp_path)  # the weights are missing
    (tmp_path / "baselines" / "w.json").write_text("{}")
    assert not lb.policy_committed(weighted, tmp_path)  # ... and then have another sha256
    weighted["weights_sha256"] = submission._sha256(tmp_path / "baselines" / "w.json")
    assert lb.policy_committed(weighted, tmp_path)
    (tmp_path / "baselines" / "std.py").write_text("# edited\n")
    assert not lb.policy_committed(paper_entry, tmp_path)


# --------------------------------------------------------------------------- the README with both tracks
def test_readme_and_files_with_both_tracks(paper_entry, lifelong_entry, tmp_path):
    board = tmp_path / "board"
    (board / "baselines").mkdir(parents=True)
    shutil.copy(STD_FILE, board / "baselines" / "std.py")
    other = tmp_path / "mine.py"
    other.write_text(STD_FILE.read_text() + "# mine\n")
    mine = make_entry("mine", LIFELONG, 1.1, cpu_ms=3.0, policy=other)  # not committed beside the board
    write(board / "entries", make_entry("std", PAPER, 1.0))
    write(board / "entries", paper_entry)
    for entry in (make_entry("std", LIFELONG, 1.0), lifelong_entry, mine):
        write(lb.track_dir(board, "lifelong") / "entries", entry)
    (board / "README.md").write_text(f"# Board\n\nHand-written.\n\n{lb.GENERATED_MARKER}\n\nold\n")
    written = lb.regenerate(board, bounds_path=tmp_path / "none.json")
    names = sorted(str(p.relative_to(board)) for p in written)
    assert names == ["README.md", "chart.png", "compute-lifelong.png", "compute-paper.png", "lifelong/chart.png"]
    readme = (board / "README.md").read_text()
    assert readme.startswith("# Board\n\nHand-written.\n") and "\nold\n" not in readme
    assert readme.index("## Paper track") < readme.index("## Lifelong track")
    paper, lifelong = readme.split("## Lifelong track")
    assert "| 1 | quick | none | 0.950 " in paper and "| 2 | std | none | 1.000 | 1.000 [1.000, 1.000] | - |" in paper
    assert "(compute-paper.png)" in paper and "(chart.png)" in paper and lb.UNCOMMITTED_MARK not in paper
    assert "ms/decision" in paper and "| 0.5<br>(p99 2) |" in paper  # a scenario table's compute cell
    for sid in LIFELONG:
        assert f"### {sid}" in lifelong
    assert "| 1 | fast | none | 0.900 " in lifelong and f"| 3 | mine {lb.UNCOMMITTED_MARK} | none | 1.100 " in lifelong
    assert lifelong.count(f"{lb.UNCOMMITTED_MARK} The entry's policy file") == 1
    assert "(compute-lifelong.png)" in lifelong and "(lifelong/chart.png)" in lifelong
    assert "Throughput (deliveries/1,000 steps)" in lifelong and "Flow time (time steps)" in lifelong
    assert lb.LIFELONG_BOUND_LABEL in lifelong and "ranked by throughput (`throughput`)" in lifelong
    assert readme == lb.readme_text(readme, lb.load_track(board, "paper"), bounds_path=tmp_path / "none.json",
                                    lifelong=lb.load_track(board, "lifelong"), board_dir=board)
    text = lb.render_text(lb.load_track(board, "paper"), tmp_path / "none.json", lb.load_track(board, "lifelong"),
                          board)
    assert "Paper track: 2 entries" in text and "Lifelong track: 3 entries" in text
    assert f"mine {lb.UNCOMMITTED_MARK}" in text


# --------------------------------------------------------------------------- submit on the lifelong track
def test_submit_lifelong_writes_a_ranked_entry_and_the_board(tmp_path, capsys):
    from warehouse_marl.cli import main
    from warehouse_marl.evaluation.lifelong_entries import submit_lifelong

    board = tmp_path / "board"
    fcfs = ROOT / "leaderboard" / "baselines" / "fcfs.py"
    fast = Limits(decision_s=5.0, setup_s=30.0, total_s=300.0)
    scenario = get_scenario("S2A4-P70")
    result = submit_lifelong(fcfs, "fcfs", [scenario], directory=board, replications=2, limits=fast, progress=False)
    assert result.entry_path == board / "lifelong" / "entries" / "fcfs.json"
    assert lb.load_track(board, "lifelong") == [result.entry] and lb.load_track(board, "paper") == []
    block = result.entry["scenarios"][scenario.id]
    assert result.entry["track"] == "lifelong" and block["compute"]["decisions"] == block["lookahead"]["decisions"]
    assert (result.rank, result.num_entries) == (1, 1)
    flow = block["metrics"]["flow_mean"]["mean"]
    assert result.score == pytest.approx(flow / block["vs_std"]["flow_mean"]["std_mean"])
    names = sorted(str(p.relative_to(board)) for p in result.written)
    assert names == ["README.md", "chart.png", "compute-lifelong.png", "lifelong/chart.png",
                     "lifelong/entries/fcfs.json"]
    readme = (board / "README.md").read_text()
    assert "## Paper track\n\nNo entries yet." in readme and f"| 1 | fcfs {lb.UNCOMMITTED_MARK} |" in readme
    with pytest.raises(submission.SubmissionError, match="already exists"):
        submit_lifelong(fcfs, "fcfs", [scenario], directory=board, replications=2, limits=fast, progress=False)
    with pytest.raises(submission.SubmissionError, match="lifelong scenarios only, got S2A4-v0"):
        submit_lifelong(fcfs, "x", [get_scenario("S2A4")], directory=board, replications=2, progress=False)
    assert main(["leaderboard", "--leaderboard-dir", str(board)]) == 0
    out = capsys.readouterr().out
    assert "Paper track: no entries yet." in out and "Lifelong track: 1 entries" in out and "fcfs" in out
    from warehouse_marl.cli.board import _print_lifelong_entry

    _print_lifelong_entry(result)  # what submit --scenario prints
    out = capsys.readouterr().out
    assert f"Lifelong track: score {result.score:.3f}, rank 1 of 1." in out and "not ranked" not in out


def test_compute_chart_labels_of_nearly_equal_entries_do_not_overprint():
    from warehouse_marl.evaluation.leaderboard.chart import _label_offsets
    # paper-dqn and paper-dqn-shield: the same score and compute to 0.1%; std far from both
    names = ["paper-dqn", "paper-dqn-shield", "std", "random"]
    offsets = _label_offsets([24.0, 24.02, 0.22, 0.19], [0.995, 0.9952, 1.0, 1.16], names)
    assert offsets[0] == 4 and abs(offsets[1] - offsets[0]) >= 8 and offsets[2:] == [4, 4]
