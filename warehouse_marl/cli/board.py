"""``warehouse-marl submit``, ``leaderboard`` and ``verify``: scoring policy files and keeping the leaderboard."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from warehouse_marl.cli._common import (
    EXIT_FAILURE,
    EXIT_OK,
    PROG,
    UsageError,
    _memory_size,
    _non_negative_int,
    _positive_int,
    _positive_seconds,
    add_backend_arguments,
    add_progress,
    add_workers,
    backend_from_args,
    backend_session,
    resolve_scenarios,
)


def add_parsers(sub) -> None:
    """Add the ``submit``, ``leaderboard`` and ``verify`` subcommands to ``sub`` (the parser's subparsers)."""
    _add_submit_parser(sub)
    _add_leaderboard_parser(sub)
    _add_verify_parser(sub)


def _add_leaderboard_dir(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--leaderboard-dir",
        default="leaderboard",
        metavar="DIR",
        help=(
            "the leaderboard folder, holding entries/*.json (the paper track), lifelong/entries/*.json (the "
            "lifelong track), README.md and the charts (default: 'leaderboard' in the current directory, i.e. the "
            "repository's when run from a checkout)"
        ),
    )


def _add_submit_parser(sub) -> None:
    # Here, not at the top, so that `import warehouse_marl.cli` alone stays light; --help shows the sandbox's defaults.
    from warehouse_marl.evaluation import DEFAULT_MEMORY_LIMIT, Limits

    defaults = Limits()
    su = sub.add_parser(
        "submit",
        help="score a policy file on S1A2/S2A3/S2A4 (official seeds) and add it to the leaderboard",
        description=(
            "Score a policy file on S1A2, S2A3 and S2A4 with the official seeds (100 replications each), paired "
            "with STD on the same seeds, and write leaderboard/entries/NAME.json; then regenerate the "
            "leaderboard's README tables and charts. With --scenario naming lifelong scenarios it scores the "
            "lifelong track instead. The file defines make_policy(weights_path) -> policy "
            "(leaderboard/README.md documents the format). It runs in separate processes with time limits; a "
            "policy that fails to import, raises, hangs or returns an invalid choice is rejected with one message "
            "naming the scenario, seed and decision, and nothing is written (exit status 1)."
        ),
    )
    su.add_argument("policy_file", metavar="POLICY_FILE", help="the Python file that defines make_policy(weights_path)")
    su.add_argument(
        "--name",
        metavar="NAME",
        help=(
            "the entry's name: 1-64 lowercase letters, digits, '.', '_' or '-' (the file entries/NAME.json); "
            "required unless --check"
        ),
    )
    su.add_argument(
        "--weights",
        metavar="FILE",
        help="a weights file, passed by absolute path to make_policy (the harness never loads it); its sha256 is "
        "recorded in the entry",
    )
    add_workers(su, "worker processes for the policy (and for STD), with --backend process; the entry's numbers are "
                "identical for any K")
    add_backend_arguments(su, "the policy's and STD's replications")
    su.add_argument(
        "--scenario",
        default=None,
        metavar="NAME[,NAME...]",
        help="score on these scenarios instead of the paper track's S1A2, S2A3, S2A4: with --check any "
        "scenarios (names as evaluate takes them, 'lifelong' for the lifelong track's); without it, lifelong "
        "scenarios only, whose entry is written to DIR/lifelong/entries/NAME.json with the lifelong measures and "
        "ranked on the lifelong track (the board ranks it on S1A3-P85, S2A4-P70, S2A4-P85, S2A4-P95, S2A8-P85B "
        "and S2A8-K12; an entry missing some ranks after the complete ones)",
    )
    su.add_argument("--overwrite", action="store_true", help="replace an existing entry of the same name")
    su.add_argument(
        "--check",
        action="store_true",
        help="a quick validation instead: run the policy on a few dev seeds per scenario (never the official "
        "ones) under the same sandbox and limits, print its means next to STD's, and write nothing",
    )
    su.add_argument(
        "--decision-timeout",
        type=_positive_seconds,
        default=defaults.decision_s,
        metavar="SECONDS",
        help=f"wall-clock limit of one policy(request) call (and of reset(rng)) "
        f"(default: {defaults.decision_s:g})",
    )
    su.add_argument(
        "--setup-timeout",
        type=_positive_seconds,
        default=defaults.setup_s,
        metavar="SECONDS",
        help=f"wall-clock limit of importing the file in a worker, and of one make_policy call "
        f"(default: {defaults.setup_s:g})",
    )
    su.add_argument(
        "--time-limit",
        type=_positive_seconds,
        default=defaults.total_s,
        metavar="SECONDS",
        help=f"wall-clock limit of the whole run of the policy (default: {defaults.total_s:g})",
    )
    su.add_argument(
        "--memory-limit",
        type=_memory_size,
        default=DEFAULT_MEMORY_LIMIT,
        metavar="BYTES",
        help="address-space limit of each policy worker (RLIMIT_AS), e.g. 8G, or none; a policy that exceeds it is "
        f"rejected (default: {DEFAULT_MEMORY_LIMIT // 1024**3}G)",
    )
    _add_leaderboard_dir(su)
    add_progress(su)
    su.set_defaults(handler=_cmd_submit)


def _add_leaderboard_parser(sub) -> None:
    le = sub.add_parser(
        "leaderboard",
        help="print the current leaderboard",
        description=(
            "Print the leaderboard from its entries, both tracks: the paper track's ranking (score = mean over "
            "its scenarios of the entry's mean makespan over STD's on the same seeds; lower is better) and the "
            "lifelong track's (the same with each scenario's primary measure: mean flow time, or throughput "
            "inverted), each with a table per scenario and the compute per decision. Every entry is validated "
            "against the schema first; an invalid one is reported (file and field) with exit status 1."
        ),
    )
    _add_leaderboard_dir(le)
    le.add_argument(
        "--markdown", action="store_true", help="print the generated Markdown (what README.md holds) instead of text"
    )
    le.add_argument(
        "--write",
        action="store_true",
        help="also regenerate README.md (below its generated marker) and the charts (chart.png, lifelong/chart.png, "
        "compute-paper.png, compute-lifelong.png) from both tracks' entries, atomically",
    )
    le.add_argument(
        "--html",
        metavar="DIR",
        help="write the leaderboard as a static web site into DIR instead of printing it (both tracks, a page per "
        "entry and per scenario, replay GIFs; docs/site.md); the site is built aside and moved into place whole",
    )
    le.add_argument("--force", action="store_true",
                    help="with --html: replace DIR even if it is a non-empty folder that is not a generated site")
    le.add_argument("--no-replay-cache", action="store_true",
                    help="with --html: record every replay (and run STD) again instead of reading the cache "
                    "($XDG_CACHE_HOME or ~/.cache, warehouse_marl/)")
    check = le.add_mutually_exclusive_group()
    check.add_argument(
        "--check-sample",
        type=_non_negative_int,
        default=None,
        metavar="N",
        help="before writing, check that the entries come from the current simulator: re-run STD on the official "
        "seeds (its means must equal every entry's), and the first N seeds per scenario of each entry whose policy "
        "file is in baselines/ with the entry's sha256 (every replication must equal the entry's); any difference: "
        "nothing is written, exit 1",
    )
    check.add_argument("--full", action="store_true", help="as --check-sample, with every seed of every entry")
    add_workers(le, "worker processes for --check-sample and --full, with --backend process")
    add_backend_arguments(le, "the re-runs of --check-sample and --full")
    le.set_defaults(handler=_cmd_leaderboard)


def _add_verify_parser(sub) -> None:
    ve = sub.add_parser(
        "verify",
        help="score a leaderboard entry again from its files and compare",
        description=(
            "Re-score an entry (leaderboard/entries/NAME.json) from its policy file (and weights) on the entry's "
            "seeds, under the entry's limits, and compare replication by replication, with STD's means. Prints "
            "every difference (field, scenario, seed, the entry's value and the value now) and exits 1 if there "
            "is any (a file whose sha256 is not the entry's counts), else prints one line saying it reproduces."
        ),
    )
    ve.add_argument("entry", help="the entry's JSON file")
    ve.add_argument("--policy", required=True, metavar="FILE", help="the entry's policy file (.py)")
    ve.add_argument("--weights", default=None, metavar="FILE", help="the entry's weights file, if it has one")
    add_workers(ve, "worker processes, with --backend process")
    add_backend_arguments(ve, "the re-run")
    ve.add_argument("--sample", type=_positive_int, default=None, metavar="N",
                    help="re-run only the first N seeds per scenario (quicker; STD's means are then not compared)")
    add_progress(ve)
    ve.set_defaults(handler=_cmd_verify)


def _cmd_submit(args: argparse.Namespace) -> int:
    # Imported when the subcommand runs, not with the parser: keeps `warehouse-marl --help` fast.
    from warehouse_marl.core import MapError
    from warehouse_marl.evaluation import Limits, SubmissionRejected, submission
    from warehouse_marl.evaluation import leaderboard as lb
    from warehouse_marl.evaluation.backends import BackendError

    where = f"{PROG} submit"
    limits = Limits(args.decision_timeout, args.setup_timeout, args.time_limit)
    backend = backend_from_args(args)
    try:
        if args.name is not None:
            submission.validate_name(args.name)
        scenarios = None
        if args.scenario is not None:
            from warehouse_marl.core.scenarios import get_scenario

            scenarios = [get_scenario(sid) for sid in resolve_scenarios(args.scenario)]
        if args.check:
            blocks = submission.check(args.policy_file, args.weights, args.workers, limits, not args.no_progress,
                                      scenarios=scenarios, memory_limit=args.memory_limit, backend=backend)
            sys.stdout.write(submission.format_check(blocks))
            return EXIT_OK
        if args.name is None:
            raise UsageError("--name NAME is required (or pass --check for a quick validation that writes nothing)")
        if scenarios is not None:
            paper = [s.id for s in scenarios if s.track != "lifelong"]
            if paper:
                raise UsageError(f"--scenario {paper[0]}: the leaderboard scores every entry on S1A2, S2A3 and S2A4; "
                                 "leave --scenario out, or pass --check, or name lifelong scenarios only")
            from warehouse_marl.evaluation.lifelong_entries import submit_lifelong

            result = submit_lifelong(
                args.policy_file, args.name, scenarios, args.weights, args.leaderboard_dir, args.workers,
                args.overwrite, limits, not args.no_progress, memory_limit=args.memory_limit, backend=backend,
            )
            _print_lifelong_entry(result)
            return EXIT_OK
        result = submission.submit(
            args.policy_file, args.name, args.weights, args.leaderboard_dir, args.workers, args.overwrite, limits,
            not args.no_progress, memory_limit=args.memory_limit, backend=backend,
        )
    except BackendError as exc:
        print(f"{where}: error: {exc}; nothing was written", file=sys.stderr)
        return EXIT_FAILURE
    except submission.SubmissionError as exc:
        raise UsageError(str(exc)) from None
    except SubmissionRejected as exc:
        print(f"{where}: rejected: {exc}; nothing was written", file=sys.stderr)
        return EXIT_FAILURE
    except (lb.EntryError, lb.LeaderboardError) as exc:
        print(f"{where}: error: the leaderboard is invalid, nothing was written: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except MapError as exc:
        print(f"{where}: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    entry = result.entry
    truncated = sum(b["truncated"] for b in entry["scenarios"].values())
    if truncated:
        print(f"{where}: warning: {truncated} replication(s) hit max_steps before delivering every task",
              file=sys.stderr)
    print(
        f"Scored {entry['name']!r} on {', '.join(entry['scenarios'])} ({entry['replications']} {entry['seed_set']} "
        f"replications each) in {entry['wall_time_s']:.1f} s: score {result.score:.3f}, rank {result.rank} of "
        f"{result.num_entries}."
    )
    print("Wrote " + ", ".join(str(p) for p in result.written) + ".")
    return EXIT_OK


def _print_lifelong_entry(result) -> None:
    """What ``submit --scenario`` on lifelong scenarios prints: each scenario's primary measure, the policy's mean
    against STD's, the entry's score and rank on the lifelong track, and the files written."""
    entry = result.entry
    for sid, block in entry["scenarios"].items():
        primary = block["primary"]
        print(f"Scored {entry['name']!r} on {sid} ({entry['replications']} {entry['seed_set']} replications): "
              f"{primary} {block['metrics'][primary]['mean']:.2f} (STD {block['vs_std'][primary]['std_mean']:.2f}).")
    print(f"Lifelong track: score {result.score:.3f}, rank {result.rank} of {result.num_entries}.")
    print("Wrote " + ", ".join(str(p) for p in result.written) + ".")


def _cmd_leaderboard(args: argparse.Namespace) -> int:
    # Imported when the subcommand runs, not with the parser: keeps `warehouse-marl --help` fast.
    from warehouse_marl.evaluation import leaderboard as lb
    from warehouse_marl.evaluation.backends import BackendError

    backend = backend_from_args(args)
    folder = Path(args.leaderboard_dir)
    if not folder.is_dir():  # a typo must not read as an empty leaderboard
        what = "is not a folder" if folder.exists() else "no such folder"
        raise UsageError(f"--leaderboard-dir {args.leaderboard_dir!r}: {what}")
    if args.html is not None:
        return _cmd_site(args)
    try:
        entries = lb.load_track(folder, "paper")
        lifelong = lb.load_track(folder, "lifelong")
        if args.markdown:  # both read the bounds files
            text = lb.render_markdown(entries, lifelong=lifelong, board_dir=folder, compute_charts=True,
                                      lifelong_chart_name=lb.LIFELONG_CHART)
        else:
            text = lb.render_text(entries, lifelong=lifelong, board_dir=folder)
        if args.check_sample is not None or args.full:
            sample = None if args.full else args.check_sample
            with backend_session(backend):
                checks = [_check_board(folder, track_entries, sample, args.workers, backend)  # both run
                          for track_entries in (entries, lifelong)]
            same = all(checks)
            if not same:
                print(f"{PROG} leaderboard: error: entries differ from the current simulator (above); nothing was "
                      "written", file=sys.stderr)
                return EXIT_FAILURE
        if args.write:
            written = lb.regenerate(folder, entries, lifelong=lifelong)
    except (lb.EntryError, lb.LeaderboardError, BackendError) as exc:
        print(f"{PROG} leaderboard: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    sys.stdout.write(text)
    if args.write:
        print("Wrote " + ", ".join(str(p) for p in written) + ".", file=sys.stderr)
    return EXIT_OK


def _check_board(folder: Path, entries: list[dict], sample: int | None, workers: int, backend=None) -> bool:
    """``leaderboard --check-sample N`` / ``--full`` on one track's entries: STD's means now, and a re-run of each
    entry found in baselines/ (replications only: the compute per decision depends on the machine).

    ``backend``: ``None`` for ``workers`` processes, or a ``RayBackend`` (in an open session).

    Prints each difference and each entry that could not be re-run on stderr; ``True`` when nothing differs.
    """
    from warehouse_marl.evaluation import SubmissionRejected, submission

    ok = True
    if entries:  # STD's means on the official seeds: one STD for every entry, so one run checks the baseline
        std = list(_std_differences(entries, workers, backend))
        for d in std:
            print(f"{PROG} leaderboard: STD now differs from the entries: {d}", file=sys.stderr)
        ok = not std
    for entry in entries:
        files = submission.baseline_files(folder, entry)
        if files is None:
            print(f"{PROG} leaderboard: {entry['name']}: not re-run (no baselines/{entry['policy_file']} with the "
                  "entry's sha256)", file=sys.stderr)
            continue
        try:
            result = submission.rescore(entry, files[0], files[1], workers, sample, backend=backend)
        except SubmissionRejected as exc:
            print(f"{PROG} leaderboard: {entry['name']}: rejected when re-run: {exc}", file=sys.stderr)
            ok = False
            continue
        for d in result.differences:
            print(f"{PROG} leaderboard: {entry['name']}: {d}", file=sys.stderr)
        ok = ok and not result.differences
        print(f"{PROG} leaderboard: {entry['name']}: {result.replications} replications re-run, "
              f"{len(result.differences)} differences", file=sys.stderr)
    return ok


def _std_differences(entries: list[dict], workers: int, backend=None):
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.evaluation import submission

    blocks = {}  # per scenario, the first entry's block that has it (every entry of a track shares one STD)
    for entry in entries:
        for sid, block in entry["scenarios"].items():
            blocks.setdefault(sid, block)
    sids = list(blocks)
    rows = submission._std_rows([get_scenario(sid) for sid in sids], "official", entries[0]["replications"], workers,
                                backend)
    for sid, std in zip(sids, rows):
        yield from submission.std_mean_differences(sid, std, blocks[sid]["vs_std"])


def _cmd_verify(args: argparse.Namespace) -> int:
    # Imported when the subcommand runs, not with the parser: keeps `warehouse-marl --help` fast.
    from warehouse_marl.evaluation import SubmissionRejected, submission
    from warehouse_marl.evaluation import leaderboard as lb
    from warehouse_marl.evaluation.backends import BackendError

    where = f"{PROG} verify"
    backend = backend_from_args(args)
    try:
        entry = lb.load_entry(args.entry)
        result = submission.rescore(entry, args.policy, args.weights, args.workers, args.sample,
                                    not args.no_progress, backend=backend)
    except submission.SubmissionError as exc:
        raise UsageError(str(exc)) from None
    except (lb.EntryError, OSError, BackendError) as exc:
        print(f"{where}: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except SubmissionRejected as exc:
        print(f"{where}: {args.entry}: does not reproduce: the policy was rejected: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    scope = f"{result.replications} replications on {', '.join(result.scenarios)}"
    if result.differences:
        for d in result.differences:
            print(d)
        print(f"{where}: {args.entry}: does not reproduce: {len(result.differences)} difference(s) in {scope}",
              file=sys.stderr)
        return EXIT_FAILURE
    sampled = "" if args.sample is None else f" (a sample: the first {args.sample} seeds per scenario)"
    print(f"{entry['name']}: reproduces: {scope}{sampled} equal the entry, with the entry's policy file"
          f"{' and weights' if entry['weights_file'] else ''} (sha256 {entry['policy_sha256'][:12]})")
    return EXIT_OK


def _cmd_site(args: argparse.Namespace) -> int:
    """``leaderboard --html DIR``: build the static site (:func:`warehouse_marl.evaluation.site.build_site`)."""
    from warehouse_marl.evaluation import SubmissionRejected
    from warehouse_marl.evaluation import leaderboard as lb
    from warehouse_marl.evaluation.site import SiteError, build_site

    try:
        result = build_site(args.html, args.leaderboard_dir, force=args.force, cache_dir=not args.no_replay_cache,
                            log=lambda line: print(line, file=sys.stderr))
    except SiteError as exc:
        raise UsageError(str(exc)) from None
    except (lb.EntryError, lb.LeaderboardError, SubmissionRejected, OSError) as exc:
        print(f"{PROG} leaderboard: error: {exc}; the site was not written", file=sys.stderr)
        return EXIT_FAILURE
    for page in result.pages:
        print(page)
    print(f"Wrote {len(result.pages)} pages, {len(result.images)} images to {result.out} in {result.seconds:.1f} s.")
    return EXIT_OK
