"""``warehouse-marl best-known``: per-seed best-known solutions with traffic (the least makespan found)."""

from __future__ import annotations

import argparse
import json
import sys

from warehouse_marl.cli._common import (
    EXIT_FAILURE,
    EXIT_OK,
    PROG,
    _positive_seconds,
    add_backend_arguments,
    add_json,
    add_paper_seeds,
    add_progress,
    add_workers,
    backend_from_args,
    backend_session,
    paper_scenarios_and_seeds,
)


def add_parser(sub) -> None:
    """Add the ``best-known`` subcommand to ``sub`` (the parser's subparsers)."""
    bk = sub.add_parser(
        "best-known",
        help="per-seed best-known solutions with traffic: the least makespan found and its dispatch",
        description="For each seed, search for the dispatch of least makespan with traffic "
        "(warehouse_marl.evaluation.best_known: the best of STD, rollout, rollout-flow, plan and a rollout of "
        "rollout, improved by simulated annealing over each AMR's task list, every candidate replayed in the "
        "simulator) and print, per scenario, the mean best-known makespan against STD's and the traffic-free "
        "bound's. --from-entry offers a leaderboard entry's dispatch instead, where it beats the file. --write "
        "keeps, per seed, the better of the shipped maps/best_known.json and the new row, each replayed first.",
    )
    add_paper_seeds(bk)
    bk.add_argument("--budget-s", type=_positive_seconds, default=60.0, metavar="S",
                    help="CPU seconds of search per seed, the start dispatchers included (default: 60)")
    bk.add_argument("--from-entry", metavar="NAME",
                    help="instead of searching, take the paper-track entry NAME's dispatch (recorded from its "
                    "committed policy file under the harness) on every seed where its makespan beats the file")
    bk.add_argument("--board", default="leaderboard", metavar="DIR",
                    help="the leaderboard folder, for --from-entry (default: leaderboard)")
    add_workers(bk, "worker processes for the search, with --backend process")
    add_backend_arguments(bk, "the seeds' searches")
    bk.add_argument("--write", action="store_true",
                    help="merge the rows into the shipped best-known file (maps/best_known.json), atomically; "
                    "a seed keeps its row unless the new one is better")
    add_json(bk, "print the rows as JSON instead of the summary")
    add_progress(bk)
    bk.set_defaults(handler=_cmd_best_known)


def summary_line(scenario, rows: list[dict], bounds: dict[int, dict], std: dict[int, int]) -> str:
    """One scenario's summary: the mean best-known makespan, STD / best-known, best-known / bound, the share of
    STD's excess over the bound that the best-known solutions remove, and the seeds solved to proven optimality."""
    n = len(rows)
    best = sum(r["makespan"] for r in rows) / n
    std_mean = sum(std[r["seed"]] for r in rows) / n
    line = f"{scenario.id} ({n} seeds): best-known {best:.2f}, STD {std_mean:.2f}, STD / best-known " \
           f"{std_mean / best:.3f}"
    if all(r["seed"] in bounds for r in rows):
        bound = sum(bounds[r["seed"]]["bound"] for r in rows) / n
        optimal = sum(r["makespan"] == bounds[r["seed"]]["bound"] for r in rows)
        closed = (std_mean - best) / (std_mean - bound) if std_mean > bound else float("nan")
        line += (f"; bound {bound:.2f}, best-known / bound {best / bound:.3f}, gap STD -> bound closed "
                 f"{100 * closed:.1f}%, {optimal}/{n} proven optimal")
    sources = {}
    for r in rows:
        sources[r["source"]] = sources.get(r["source"], 0) + 1
    return line + "; from " + ", ".join(f"{k} {v}" for k, v in sorted(sources.items()))


def _entry_files(board: str, name: str):
    """A paper-track entry of ``board`` and its committed ``(policy file, weights file or None)``.

    Raises:
        BestKnownError: No such entry, or its files with the entry's sha256 are not in ``board/baselines``.
    """
    from pathlib import Path

    from warehouse_marl.evaluation import leaderboard as lb
    from warehouse_marl.evaluation.best_known import BestKnownError

    path = lb.entry_path(Path(board), name)
    if not path.is_file():
        raise BestKnownError(f"no paper-track entry {name!r} in {path.parent}")
    entry = lb.load_entry(path)
    files = lb.baseline_files(board, entry)
    if files is None:
        raise BestKnownError(f"entry {name!r}: its policy file {entry['policy_file']!r} with the entry's sha256 is "
                             f"not committed in {Path(board) / 'baselines'}")
    return entry, files


def _cmd_best_known(args: argparse.Namespace) -> int:
    # Imported when the subcommand runs, not with the parser: keeps `warehouse-marl --help` fast.
    from warehouse_marl.core import MapError
    from warehouse_marl.evaluation import best_known as bk
    from warehouse_marl.evaluation.backends import BackendError, ReplicationFailed
    from warehouse_marl.evaluation.bounds import seed_bounds
    from warehouse_marl.evaluation.harness import SubmissionRejected

    backend = backend_from_args(args)
    progress = not args.no_progress
    try:
        scenarios, seeds = paper_scenarios_and_seeds(args)
        # the shipped file is replayed before any search: one that does not replay is refused at once
        known = {s.id: bk.check_file(s) for s in scenarios}
        if args.from_entry:
            entry, files = _entry_files(args.board, args.from_entry)
            computed = [bk.rows_from_entry(entry, *files, s, seeds[s.id], known[s.id], progress) for s in scenarios]
        else:
            with backend_session(backend):
                computed = [bk.compute_best_known(s, seeds[s.id], args.budget_s, args.workers, progress, backend)
                            for s in scenarios]
        changed = {s.id: bk.write_best_known(s, args.seed_set, rows) if args.write else [] for s, rows in
                   zip(scenarios, computed)}
    except (MapError, OSError, bk.BestKnownError, BackendError, ReplicationFailed, SubmissionRejected) as exc:
        print(f"{PROG} best-known: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    if args.json:
        print(json.dumps({s.id: rows for s, rows in zip(scenarios, computed)}, indent=1))
        return EXIT_OK
    for scenario, rows in zip(scenarios, computed):
        bounds = seed_bounds(scenario)
        std = {int(seed): scenario.simulation(seed).run_std().makespan for seed in seeds[scenario.id]}
        if rows:
            print("this run:  " + summary_line(scenario, rows, bounds, std))
        else:
            print(f"this run:  {scenario.id}: no seed where entry {args.from_entry!r} beats the file")
        if args.write:
            table = bk.seed_best_known(scenario)
            filed = [table[int(s)] for s in seeds[scenario.id] if int(s) in table]
            print(f"the file:  {summary_line(scenario, filed, bounds, std)} "
                  f"({len(changed[scenario.id])} seeds improved by this run)")
    if args.write:
        print(f"wrote {bk.best_known_path()}", file=sys.stderr)
    return EXIT_OK
