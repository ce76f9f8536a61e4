"""Best-known solutions: replaying a dispatch sequence, the search, the shipped file and its checks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation import best_known as bk
from warehouse_marl.evaluation import seeds_for
from warehouse_marl.evaluation.bounds import seed_bounds
from warehouse_marl.policies import make_policy

ROOT = Path(__file__).resolve().parents[1]
S2A4 = get_scenario("S2A4-v0")
SEED = seeds_for("S2A4-v0", "dev", 1)[0]


def test_a_recorded_dispatch_replays_to_the_policys_result():
    sequence = bk.recorded_sequence(S2A4, SEED, make_policy("rollout"))
    metrics, orders = bk.replay(S2A4, SEED, sequence)
    assert metrics.makespan == S2A4.run(make_policy("rollout"), SEED).makespan
    assert sorted(t for order in orders for t in order) == list(range(S2A4.config.num_tasks))
    # each AMR's order dispatched as a plan gives the same sequence back
    assert bk.follow(S2A4, SEED, orders)[1] == sequence


def test_a_sequence_that_is_not_a_permutation_is_refused():
    with pytest.raises(bk.BestKnownError, match=f"S2A4-v0 seed {SEED}: the sequence must be a permutation"):
        bk.replay(S2A4, SEED, [0] * S2A4.config.num_tasks)


def test_a_plan_whose_lists_run_out_still_dispatches_every_task():
    plan = [list(range(S2A4.config.num_tasks)), [], [], []]  # three AMRs with nothing planned
    metrics, sequence = bk.follow(S2A4, SEED, plan)
    assert sorted(sequence) == list(range(S2A4.config.num_tasks)) and metrics.makespan > 0


def test_the_search_is_no_worse_than_its_best_start_and_its_row_checks():
    starts = [bk.recorded_sequence(S2A4, SEED, make_policy(name)) for name in ("std", "rollout")]
    start_best = min(bk.replay(S2A4, SEED, s)[0].makespan for s in starts)
    row = bk.search_seed(S2A4, SEED, 1.0, starts=starts, bound=0)
    assert row["makespan"] <= start_best and row["evaluations"] > 10 and row["source"] == "search"
    bk.check_row(S2A4, row, bounds={})
    # the search stops at once when a start reaches the bound: one evaluation per start, then none
    assert bk.search_seed(S2A4, SEED, 30.0, starts=starts, bound=10**6)["evaluations"] == 2


@pytest.mark.parametrize("budget", [0, -1.0, float("nan"), True])
def test_a_budget_that_is_not_a_positive_number_is_refused(budget):
    with pytest.raises(ValueError, match="budget_s must be a number of seconds > 0"):
        bk.search_seed(S2A4, SEED, budget, starts=[list(range(20))])


def test_the_command_refuses_a_zero_budget_in_one_line():
    proc = subprocess.run([sys.executable, "-m", "warehouse_marl", "best-known", "--budget-s", "0"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--budget-s" in proc.stderr


def _row(sequence, seed=SEED):
    metrics, orders = bk.replay(S2A4, seed, sequence)
    return {"seed": seed, "makespan": metrics.makespan, "flow": bk._flow(metrics),
            "sequence": list(sequence), "amr_orders": orders, "source": "test"}


def test_a_row_that_does_not_replay_to_its_claims_is_refused():
    row = _row(list(range(20)))
    for key, value in (("makespan", row["makespan"] - 1), ("flow", row["flow"] + 1),
                       ("amr_orders", row["amr_orders"][::-1])):
        with pytest.raises(bk.BestKnownError, match=f"S2A4-v0 seed {SEED}: the sequence replays to {key}"):
            bk.check_row(S2A4, {**row, key: value}, bounds={})


def test_a_row_below_the_bound_is_refused():
    row = _row(list(range(20)))
    bounds = {SEED: {"bound": row["makespan"] + 5}}
    with pytest.raises(bk.BestKnownError, match=f"makespan {row['makespan']} is below the seed's proven lower "
                                                f"bound {row['makespan'] + 5}"):
        bk.check_row(S2A4, row, bounds=bounds)


def test_writing_keeps_the_better_row_per_seed_and_nothing_when_a_row_is_bad(tmp_path, monkeypatch):
    monkeypatch.setattr(bk, "seed_bounds", lambda scenario: {})  # dev seeds have no shipped bound
    path = tmp_path / "best_known.json"
    good = _row(bk.recorded_sequence(S2A4, SEED, make_policy("rollout")))
    worse = _row(bk.recorded_sequence(S2A4, SEED, make_policy("random")))
    assert worse["makespan"] > good["makespan"]
    assert bk.write_best_known(S2A4, "dev", [good], path) == [SEED]
    assert bk.write_best_known(S2A4, "dev", [worse], path) == []
    assert bk.seed_best_known(S2A4, path)[SEED] == good
    before = path.read_text()
    with pytest.raises(bk.BestKnownError):
        bk.write_best_known(S2A4, "dev", [{**good, "makespan": good["makespan"] - 3}], path)
    assert path.read_text() == before


def test_a_broken_file_is_named():
    with pytest.raises(bk.BestKnownError, match="not valid JSON"):
        bk.load_best_known(Path(__file__))


def test_an_entrys_dispatch_is_taken_where_it_beats_the_file():
    from warehouse_marl.cli.best_known import _entry_files

    seeds = seeds_for("S2A4-v0", "official", 2)
    entry, files = _entry_files(str(ROOT / "leaderboard"), "rollout")
    rows = bk.rows_from_entry(entry, *files, S2A4, seeds, known={}, progress=False)
    committed = {r["seed"]: r["makespan"] for r in entry["scenarios"]["S2A4-v0"]["per_replication"]}
    assert [(r["seed"], r["makespan"], r["source"]) for r in rows] == [(s, committed[s], "entry rollout")
                                                                       for s in seeds]
    known = {r["seed"]: r for r in rows}
    assert bk.rows_from_entry(entry, *files, S2A4, seeds, known, progress=False) == []
    with pytest.raises(bk.BestKnownError, match="no paper-track entry 'nobody'"):
        _entry_files(str(ROOT / "leaderboard"), "nobody")


@pytest.mark.parametrize("sid", ["S1A2-v0", "S2A3-v0", "S2A4-v0"])
def test_every_shipped_best_known_solution_replays_to_its_makespan_at_or_above_the_bound(sid):
    scenario = get_scenario(sid)
    table = bk.seed_best_known(scenario)
    official = seeds_for(sid, "official", 100)
    assert sorted(table) == sorted(official), "the shipped file covers every official seed"
    bounds = seed_bounds(scenario)
    std = {s: scenario.simulation(s).run_std().makespan for s in official}
    for seed, row in table.items():
        bk.check_row(scenario, row, bounds)
        assert row["makespan"] <= std[seed]


def test_a_file_whose_row_does_not_replay_is_refused_and_not_merged_into(tmp_path, monkeypatch):
    monkeypatch.setattr(bk, "seed_bounds", lambda scenario: {})
    path = tmp_path / "best_known.json"
    good = _row(list(range(20)))
    bk.write_best_known(S2A4, "dev", [good], path)
    data = json.loads(path.read_text())
    data["scenarios"]["S2A4-v0"]["seeds"][0]["makespan"] -= 7  # a hand-edited claim
    path.write_text(json.dumps(data))
    message = f"{path}: S2A4-v0 seed {SEED}: the sequence replays to makespan {good['makespan']}, the row claims " \
              f"{good['makespan'] - 7}"
    with pytest.raises(bk.BestKnownError, match=message.replace("(", r"\(").replace(")", r"\)")):
        bk.check_file(S2A4, path)
    before = path.read_text()
    with pytest.raises(bk.BestKnownError):
        bk.write_best_known(S2A4, "dev", [_row(list(range(19, -1, -1)))], path)
    assert path.read_text() == before


def test_the_board_reads_the_mean_best_known_makespan_over_the_entries_seeds():
    from warehouse_marl.evaluation import leaderboard as lb

    entries = lb.load_track(ROOT / "leaderboard", "paper")
    means = lb.best_known_means(entries)
    for sid, value in means.items():
        table = bk.seed_best_known(sid)
        seeds = [r["seed"] for r in entries[0]["scenarios"][sid]["per_replication"]]
        assert value is None or value == pytest.approx(sum(table[s]["makespan"] for s in seeds) / len(seeds))
    assert means["S2A4-v0"] is not None
    assert lb.best_known_means(lb.load_track(ROOT / "leaderboard", "lifelong")) == dict.fromkeys(
        lb.track_scenario_ids(lb.load_track(ROOT / "leaderboard", "lifelong"), "lifelong"))
