"""``warehouse-marl bounds``: per-seed lower bounds on makespan (the exact traffic-free optimum)."""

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
    """Add the ``bounds`` subcommand to ``sub`` (the parser's subparsers)."""
    bo = sub.add_parser(
        "bounds",
        help="per-seed lower bounds on makespan (the exact traffic-free optimum)",
        description="For each seed, solve the scenario's mission without traffic to optimality "
        "(warehouse_marl.core.mission: every leg at full speed on a shortest route, no holds) and print the "
        "simple work bound, the optimum and its proven bound next to STD's makespan. No dispatcher can beat the "
        "bound on that seed. --write stores the rows in the shipped maps/bounds.json, which the leaderboard and "
        "evaluate read.",
    )
    add_paper_seeds(bo)
    bo.add_argument("--time-limit", type=_positive_seconds, default=60.0, metavar="S",
                    help="solver seconds per seed; a seed not solved in time keeps the best proven bound "
                    "(default: 60)")
    add_workers(bo, "worker processes, with --backend process; the rows are identical for any K")
    add_backend_arguments(bo, "the seeds' solves")
    bo.add_argument("--write", action="store_true",
                    help="merge the rows into the shipped bounds file (maps/bounds.json), atomically")
    add_json(bo, "print the rows as JSON instead of tables")
    add_progress(bo)
    bo.set_defaults(handler=_cmd_bounds)


def _cmd_bounds(args: argparse.Namespace) -> int:
    # Imported when the subcommand runs, not with the parser: keeps `warehouse-marl --help` fast.
    from warehouse_marl.core import MapError
    from warehouse_marl.evaluation.backends import BackendError, ReplicationFailed
    from warehouse_marl.evaluation.bounds import bounds_path, compute_bounds, write_bounds

    backend = backend_from_args(args)
    try:
        scenarios, seeds = paper_scenarios_and_seeds(args)
    except (MapError, OSError) as exc:
        print(f"{PROG} bounds: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    solver = {"name": "subset-dp (warehouse_marl.core.mission.solve)", "time_limit_s": args.time_limit}
    try:
        with backend_session(backend):
            computed = [compute_bounds(s, seeds[s.id], args.time_limit, args.workers, not args.no_progress, backend)
                        for s in scenarios]
    except (BackendError, ReplicationFailed) as exc:
        print(f"{PROG} bounds: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    results, lines = {}, []
    for scenario, rows in zip(scenarios, computed):
        std = [scenario.simulation(seed).run_std().makespan for seed in seeds[scenario.id]]
        for row, makespan in zip(rows, std):
            row["std_makespan"] = int(makespan)
        results[scenario.id] = rows
        if args.write:
            write_bounds(scenario, args.seed_set, [{k: v for k, v in r.items() if k != "std_makespan"} for r in rows],
                         solver)
        n = len(rows)
        mean = lambda key: sum(r[key] for r in rows) / n  # noqa: E731
        lines += [
            f"{scenario.id} ({args.seed_set} seeds, {n}): work bound {mean('work_bound'):.1f}, "
            f"traffic-free optimum {mean('optimum'):.1f} (proven bound {mean('bound'):.1f}, "
            f"{sum(r['optimal'] for r in rows)}/{n} solved to optimality, mean gap "
            f"{mean('optimum') - mean('bound'):.2f}), STD {mean('std_makespan'):.1f}: "
            f"STD / bound {mean('std_makespan') / mean('bound'):.3f}; solver {mean('seconds'):.1f} s a seed "
            f"(max {max(r['seconds'] for r in rows):.1f} s)",
        ]
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        print("\n".join(lines))
    if args.write:
        print(f"wrote {bounds_path()}", file=sys.stderr)
    return EXIT_OK
