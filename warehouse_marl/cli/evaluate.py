"""``warehouse-marl evaluate`` and ``warehouse-marl scenarios``."""

from __future__ import annotations

import argparse
import json
import sys
import warnings

from warehouse_marl.cli._common import (
    EXIT_FAILURE,
    EXIT_OK,
    PROG,
    UsageError,
    _positive_int,
    add_backend_arguments,
    add_json,
    add_progress,
    add_workers,
    backend_from_args,
    backend_session,
    resolve_policies,
    resolve_scenarios,
)
from warehouse_marl.cli.report import format_report


def add_parsers(sub) -> None:
    """Add the ``evaluate`` and ``scenarios`` subcommands to ``sub`` (the parser's subparsers)."""
    ev = sub.add_parser(
        "evaluate",
        help="run policies on a scenario's published seeds; print the paper's Tables 2-5",
        description=(
            "Run each policy on the same seeds of each scenario (paired replications) and print, per measure "
            "(traffic, distance, makespan, MFT), each policy's mean and sample std, and the paired difference "
            "of the first policy minus each other one (Diff. = first - other, as the paper's STD - DQN) with "
            "its std, Diff. % and a 95% Student-t confidence interval."
        ),
    )
    ev.add_argument(
        "--scenario",
        default="all",
        metavar="NAME[,NAME...]",
        help=(
            "scenario(s) to evaluate: S1A2, S2A3, S2A4 (latest version) or a versioned id such as S2A4-v0, "
            "case-insensitive, comma-separated; 'all' for the paper's scenarios (default: all); the lifelong "
            "track's by name (S2A4-P85, ...; 'warehouse-marl scenarios --track lifelong' lists them) or "
            "'lifelong' for all of them: their tables are the lifelong measures (throughput, flow time, wait, "
            "backlog, utilisation, lost steps)"
        ),
    )
    ev.add_argument(
        "--policy",
        default="std",
        metavar="NAME[,NAME...]",
        help=(
            "registered dispatch policies, comma-separated, e.g. std,random; the first is the baseline of the "
            "Diff. columns (default: std)"
        ),
    )
    ev.add_argument(
        "--replications",
        type=_positive_int,
        default=100,
        metavar="N",
        help="replications per scenario and policy: the first N seeds of the seed set, 1..100 (default: 100)",
    )
    ev.add_argument(
        "--seed-set",
        choices=("official", "dev"),
        default="official",
        help=(
            "'official': the published seeds results are reported on (never train or tune on them); "
            "'dev': the development seeds, for tuning (default: official)"
        ),
    )
    add_workers(ev, "worker processes (with --backend process); results are identical for any K")
    add_backend_arguments(ev)
    add_json(ev, "print the results as JSON on stdout (means, stds and every replication) instead of tables; an "
             "undefined value (the MFT of a replication that delivered nothing) is null")
    add_progress(ev)
    ev.set_defaults(handler=_cmd_evaluate)

    sc = sub.add_parser(
        "scenarios",
        help="list the registered scenarios",
        description=(
            "List the registered benchmark scenarios: id, track (the paper's batch of tasks, or lifelong), map "
            "file, AMRs, tasks, how tasks arrive, horizon, the primary measure (what a scenario is ranked by), "
            "map sha256 prefix, seed sets, description."
        ),
    )
    sc.add_argument("--track", choices=("paper", "lifelong"), default=None,
                    help="list only this track's scenarios (default: both)")
    add_json(sc, "print the scenarios as JSON on stdout (a list of objects, the config in full) instead of a table")
    sc.set_defaults(handler=_cmd_scenarios)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    # Imported when the subcommand runs, not with the parser: keeps `warehouse-marl --help` fast.
    from warehouse_marl.core import MapError
    from warehouse_marl.evaluation import all_seeds, evaluate, json_safe
    from warehouse_marl.evaluation.backends import BackendError, ReplicationFailed
    from warehouse_marl.evaluation.runner import attach_lower_bounds

    backend = backend_from_args(args)
    scenarios = resolve_scenarios(args.scenario)
    policies = resolve_policies(args.policy)
    for sid in scenarios:
        available = len(all_seeds(sid, args.seed_set))
        if args.replications > available:
            raise UsageError(
                f"--replications {args.replications} exceeds the {available} seeds of the {args.seed_set!r} "
                f"seed set of {sid}; valid: 1..{available}"
            )
    try:
        with backend_session(backend), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results = evaluate(
                scenarios, policies, args.replications, args.seed_set, args.workers, progress=not args.no_progress,
                backend=backend or "process",
            )
    except (MapError, BackendError, ReplicationFailed) as exc:
        print(f"{PROG} evaluate: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    for warning in caught:
        print(f"{PROG} evaluate: warning: {warning.message}", file=sys.stderr)
    try:
        results = attach_lower_bounds(results)
    except ValueError as exc:  # a malformed bounds file: the results stand without bounds
        print(f"{PROG} evaluate: warning: no lower bounds shown: {exc}", file=sys.stderr)
    if args.json:
        json.dump(json_safe({"results": results}), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_report(results))
    return EXIT_OK


def _stream_text(config) -> str:
    """How a config's tasks arrive, in a few words: ``batch``, ``poisson 0.04876/step``, ``pool 12``, ``trace``."""
    stream = config.stream
    if stream.kind == "poisson":
        return f"poisson {stream.rate:g}/step" if stream.rate is not None else "poisson (piecewise rate)"
    if stream.kind == "pool":
        return f"pool {stream.pool_size}"
    return stream.kind


def _cmd_scenarios(args: argparse.Namespace) -> int:
    # Imported when the subcommand runs, not with the parser: keeps `warehouse-marl --help` fast.
    import dataclasses
    import hashlib

    from warehouse_marl.core.scenarios import get_scenario, scenario_ids
    from warehouse_marl.core.seeds import OFFICIAL_SEEDS, scenario_name
    from warehouse_marl.evaluation.text_table import text_table

    header = ["id", "track", "map", "AMRs", "tasks", "stream", "horizon", "primary", "map sha256", "seeds",
              "description"]
    rows, records = [], []
    for sid in scenario_ids(args.track) if args.track else scenario_ids("paper") + scenario_ids("lifelong"):
        scenario = get_scenario(sid)
        config = scenario.config
        path = scenario.resolved_map_path()
        if path.is_file():
            sha = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
            if scenario.map_sha256 is not None and not scenario.map_sha256.startswith(sha):
                sha += " (MISMATCH)"
        else:
            sha = "(map missing)"
        seeds = "published" if scenario_name(sid) in OFFICIAL_SEEDS else "derived"
        tasks = str(config.num_tasks) if not config.lifelong else "-"
        horizon = "-" if config.horizon is None else f"{config.horizon} (warm-up {config.warmup})"
        rows.append([sid, scenario.track, scenario.map_path, str(config.num_amrs), tasks, _stream_text(config),
                     horizon, scenario.primary, sha, seeds, scenario.description])
        records.append({
            "id": sid, "track": scenario.track, "primary": scenario.primary, "map": scenario.map_path,
            "map_sha256": scenario.map_sha256, "config_sha256": scenario.config_sha256, "seeds": seeds,
            "description": scenario.description, "config": dataclasses.asdict(config),
        })
    if args.json:
        json.dump(records, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print("\n".join(text_table(header, rows, align="l" * len(header))))
    return EXIT_OK
