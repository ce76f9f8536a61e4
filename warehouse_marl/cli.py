"""The ``warehouse-marl`` command line.

Subcommands:

* ``evaluate``: run dispatch policies on a scenario's published seeds and print
  the paper's Tables 2-5 (traffic, distance, makespan, MFT: mean and std per
  policy, paired difference to the first policy), each policy's look-ahead
  (simulator forks per decision) and, where lower bounds are shipped, the mean
  bound and the share of the gap to it each policy closes; or JSON with ``--json``.
* ``scenarios``: list the registered scenarios.
* ``submit``: score a policy file (``leaderboard/README.md`` documents the
  format) on S1A2, S2A3 and S2A4 with the official seeds, in separate
  processes with time limits, and add its entry to the leaderboard; with
  ``--check``, a quick validation on dev seeds that writes nothing.
* ``leaderboard``: print the current leaderboard (``--write`` regenerates its
  README tables and chart from the entries).
* ``render``: write a video of one replication under a policy.
* ``train``: train the paper's DQN (:mod:`warehouse_marl.rl.train`).
* ``soup``: average the weights of fine-tuned runs into one model
  (:mod:`warehouse_marl.rl.soup`).
* ``bounds``: per-seed lower bounds on makespan, the exact traffic-free optimum
  (:mod:`warehouse_marl.evaluation.bounds`).

Examples::

    warehouse-marl evaluate --scenario all --policy std,random --replications 100 --workers 4
    warehouse-marl submit --check my_policy.py
    warehouse-marl submit my_policy.py --name my-team --workers 2
    warehouse-marl leaderboard

Bad arguments print one line on stderr and exit with status 2. Heavy modules
(numpy, the simulator) are imported only once a subcommand runs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path
from typing import Callable, Sequence

PROG = "warehouse-marl"

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

# (measure key, table title, unit) in the order of the paper's Tables 2-5.
_TABLES = (
    ("traffic", "Traffic", "events"),
    ("distance", "Distance", "ft"),
    ("makespan", "Makespan", "time steps"),
    ("mft", "MFT, mean flow time", "time steps"),
)


class UsageError(Exception):
    """A command-line value that argparse accepted but is not valid; exits with status 2."""


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr (status 2), without the usage block."""

    def error(self, message: str) -> None:  # noqa: D102 - argparse hook
        message = " ".join(message.split())
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _int_at_least(low: int) -> Callable[[str], int]:
    """argparse type: an integer >= ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1)
_non_negative_int = _int_at_least(0)
_seed = _int_at_least(0)  # numpy's SeedSequence takes no negative seed


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``warehouse-marl`` and its subcommands."""
    parser = _Parser(
        prog=PROG,
        description="A benchmark for dispatching warehouse AMRs (reproducing the WSC 2019 task-selection DQN paper).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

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
            "case-insensitive, comma-separated; 'all' for every registered scenario (default: all)"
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
    ev.add_argument(
        "--workers",
        type=_positive_int,
        default=1,
        metavar="K",
        help="worker processes; results are identical for any K (default: 1)",
    )
    ev.add_argument(
        "--json",
        action="store_true",
        help=(
            "print the results as JSON on stdout (means, stds and every replication) instead of tables; "
            "an undefined value (the MFT of a replication that delivered nothing) is null"
        ),
    )
    ev.add_argument("--no-progress", action="store_true", help="do not show the progress bar (on stderr)")
    ev.set_defaults(handler=_cmd_evaluate)

    sc = sub.add_parser(
        "scenarios",
        help="list the registered scenarios",
        description="List the registered scenarios: id, map file, AMRs, tasks, map sha256 prefix, description.",
    )
    sc.set_defaults(handler=_cmd_scenarios)
    _add_submit_parser(sub)
    _add_leaderboard_parser(sub)
    _add_verify_parser(sub)
    _add_render_parser(sub)
    _add_train_parser(sub)
    _add_bounds_parser(sub)
    return parser


def _add_bounds_parser(sub) -> None:
    bo = sub.add_parser(
        "bounds",
        help="per-seed lower bounds on makespan (the exact traffic-free optimum)",
        description="For each seed, solve the scenario's mission without traffic to optimality "
        "(warehouse_marl.core.mission: every leg at full speed on a shortest route, no holds) and print the "
        "simple work bound, the optimum and its proven bound next to STD's makespan. No dispatcher can beat the "
        "bound on that seed. --write stores the rows in the shipped maps/bounds.json, which the leaderboard and "
        "evaluate read.",
    )
    bo.add_argument("--scenario", default="all", metavar="NAME[,NAME...]",
                    help="scenario(s), as for evaluate (default: all)")
    bo.add_argument("--seed-set", choices=("official", "dev"), default="official",
                    help="the published seed set to bound (default: official)")
    bo.add_argument("--replications", type=_positive_int, default=100, metavar="N",
                    help="the first N seeds of the set, 1..100 (default: 100)")
    bo.add_argument("--time-limit", type=_positive_seconds, default=60.0, metavar="S",
                    help="solver seconds per seed; a seed not solved in time keeps the best proven bound "
                    "(default: 60)")
    bo.add_argument("--workers", type=_positive_int, default=1, metavar="K",
                    help="worker processes; the rows are identical for any K (default: 1)")
    bo.add_argument("--write", action="store_true",
                    help="merge the rows into the shipped bounds file (maps/bounds.json), atomically")
    bo.add_argument("--json", action="store_true", help="print the rows as JSON instead of tables")
    bo.add_argument("--no-progress", action="store_true", help="do not show the progress bar (on stderr)")
    bo.set_defaults(handler=_cmd_bounds)


def _add_train_parser(sub) -> None:
    tr = sub.add_parser(
        "train",
        help="train the paper's DQN on the dispatching-agent env",
        description="Train the paper's DQN (QR-DQN with a dueling head, double-Q targets and prioritized replay) "
        "on the dispatching-agent env, writing weights, config, CSV logs, checkpoints and a Figure 3 plot into "
        "--out. Needs the rl extra: pip install torch==2.13.0 \"warehouse-marl[rl]\".",
    )
    tr.add_argument("--scenario", default="S2A3", help="scenario whose map and fleet the episodes use (default: S2A3)")
    tr.add_argument("--recipe", choices=("cpu", "paper"), default="cpu",
                    help="cpu: compact net, egocentric view, des episodes, expert demonstrations, margin loss, "
                    "3-step returns (ours; the shipped models); paper: Table 1 net, global view, paper episodes, "
                    "no aids (default: cpu)")
    tr.add_argument("--arch", choices=("compact", "paper"), default=None, help="network (default: the recipe's)")
    tr.add_argument("--timesteps", type=_positive_int, default=100_000, help="env steps to train (default: 100000)")
    tr.add_argument("--out", required=True, help="the run's folder")
    tr.add_argument("--view", choices=("global", "egocentric"), default=None, help="observation view (default: the recipe's)")
    tr.add_argument("--mode", choices=("paper", "des"), default=None, help="episode generator (default: the recipe's)")
    tr.add_argument("--demos", type=int, default=None, help="expert demonstration transitions (default: the recipe's)")
    tr.add_argument("--exploration-fraction", type=float, default=None,
                    help="fraction of training over which epsilon falls linearly from 1 to 0 (default: the recipe's)")
    tr.add_argument("--buffer-size", type=_positive_int, default=None,
                    help="replay buffer observation slots, about 48 KB each (default: the recipe's)")
    tr.add_argument("--shaping", type=float, default=None,
                    help="potential-based shaping per grid step to the nearest pickup (ours; 0 = off; "
                    "default: the recipe's)")
    tr.add_argument("--expert", choices=("planner", "safe", "shortest"), default=None,
                    help="demonstrator: planner (best conflict-free path in space-time), safe (shortest path "
                    "avoiding conflicts one step ahead) or shortest (default: the recipe's)")
    tr.add_argument("--label-transitions", action=argparse.BooleanOptionalAction, default=None,
                    help="label every agent transition with the expert's action for the margin loss "
                    "(DAgger-style; ours; default: the recipe's)")
    tr.add_argument("--traffic-penalty", type=float, default=None,
                    help="reward subtracted per step ending within 4 ft of an active AMR (ours; the planner "
                    "optimises it too; default: the recipe's)")
    tr.add_argument("--route-horizon", type=int, default=None,
                    help="steps of the active AMRs' routes drawn in an extra input channel (ours; 0 = the paper's "
                    "frames only; at most 31; default: the recipe's)")
    tr.add_argument("--distance-channel", action=argparse.BooleanOptionalAction, default=None,
                    help="add an input channel with the grid steps to the nearest pickup (ours; default: the "
                    "recipe's)")
    tr.add_argument("--exploration-initial-eps", type=float, default=None,
                    help="epsilon at the start of the run, in [0, 1] (default: 1; lower it for --init-from)")
    tr.add_argument("--learning-rate", type=float, default=None,
                    help="Adam step size, > 0 (default: the recipe's, 0.00025; lower it to fine-tune with --init-from)")
    tr.add_argument("--init-from", default=None, metavar="DIR",
                    help="start from the weights of a trained model's folder (a warm start; an input channel "
                    "this run adds starts at zero weight)")
    tr.add_argument("--keep-best", action="store_true",
                    help="ship the weights of the best held-out evaluation as model.pt, not the last ones")
    tr.add_argument("--eval-every", type=int, default=10_000, help="env steps between held-out evaluations (default: 10000)")
    tr.add_argument("--eval-seeds", type=_positive_int, default=10, help="dev seeds per evaluation (default: 10)")
    tr.add_argument("--checkpoint-every", type=_positive_int, default=10_000, help="env steps between checkpoints")
    tr.add_argument("--seed", type=_seed, default=0,
                    help="seed of the env, the model and the demonstrations, an integer >= 0 (default: 0)")
    tr.add_argument("--threads", type=_positive_int, default=1, help="torch CPU threads (default: 1)")
    tr.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    tr.set_defaults(handler=_cmd_train)

    so = sub.add_parser(
        "soup",
        help="average the weights of fine-tuned runs into one model",
        description="Average the weights of runs fine-tuned from the same starting weights into one model folder "
        "(a 'model soup'; ours), then score it on held-out dev seeds like train does. Needs the rl extra.",
    )
    so.add_argument("sources", nargs="+", metavar="SOURCE",
                    help="a run folder (its model.pt) or a weights file in one (best.pt, checkpoint.pt); two or more")
    so.add_argument("--out", required=True, help="the soup's folder (model.pt and config.json are written there)")
    so.add_argument("--eval-seeds", type=_positive_int, default=10,
                    help="dev seeds of the first source's scenario to score the soup on (default: 10)")
    so.set_defaults(handler=_cmd_soup)


def _add_render_parser(sub) -> None:
    re_ = sub.add_parser(
        "render",
        help="write a video of one replication",
        description="Write a video (MP4 or GIF) of one replication under a policy: one frame per time step by "
        "default. Needs the render extra: pip install \"warehouse-marl[render]\".",
    )
    re_.add_argument("--scenario", default="S2A4", help="one scenario name or id (default: S2A4)")
    re_.add_argument("--policy", default="std", help="a registered policy name (default: std)")
    re_.add_argument("--seed", type=_seed, default=0, help="the replication seed, an integer >= 0 (default: 0)")
    re_.add_argument("--out", required=True, help="output file, ending in .mp4 or .gif")
    re_.add_argument("--scale", type=_positive_int, default=4, help="pixels per 1 ft cell (default: 4)")
    re_.add_argument("--fps", type=_positive_fps, default=10.0, help="frames per second of the video (default: 10)")
    re_.add_argument("--every", type=_positive_int, default=1,
                     help="time steps between frames (default: 1, a frame per time step)")
    re_.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    re_.set_defaults(handler=_cmd_render)


def _positive_number(unit: str) -> Callable[[str], float]:
    """argparse type: a finite number > 0, of ``unit`` (which its error message names)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number of {unit} > 0, got {text!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"must be a number of {unit} > 0, got {text}")
        return value

    return parse


_positive_seconds = _positive_number("seconds")
_positive_fps = _positive_number("frames per second")


def _memory_size(text: str) -> int | None:
    """argparse type: bytes, or with a K, M or G suffix (powers of 1024); ``none`` for no limit."""
    if text.strip().lower() == "none":
        return None
    units = {"k": 1024, "m": 1024**2, "g": 1024**3}
    body, scale = (text[:-1], units[text[-1].lower()]) if text and text[-1].lower() in units else (text, 1)
    try:
        value = float(body)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be bytes, or with a K, M or G suffix (e.g. 4G), or none; got {text!r}") \
            from None
    if not math.isfinite(value) or value * scale < 64 * 1024**2:
        raise argparse.ArgumentTypeError(f"must be at least 64M, got {text}")
    return int(value * scale)


def _add_leaderboard_dir(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--leaderboard-dir",
        default="leaderboard",
        metavar="DIR",
        help=(
            "the leaderboard folder, holding entries/*.json, README.md and chart.png (default: 'leaderboard' in "
            "the current directory, i.e. the repository's when run from a checkout)"
        ),
    )


def _add_submit_parser(sub) -> None:
    from warehouse_marl.evaluation.sandbox import DEFAULT_MEMORY_LIMIT, Limits  # light: numpy is loaded already

    defaults = Limits()
    su = sub.add_parser(
        "submit",
        help="score a policy file on S1A2/S2A3/S2A4 (official seeds) and add it to the leaderboard",
        description=(
            "Score a policy file on S1A2, S2A3 and S2A4 with the official seeds (100 replications each), paired "
            "with STD on the same seeds, and write leaderboard/entries/NAME.json; then regenerate the "
            "leaderboard's README tables and chart. The file defines make_policy(weights_path) -> policy "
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
    su.add_argument(
        "--workers",
        type=_positive_int,
        default=1,
        metavar="K",
        help="worker processes for the policy (and for STD); the entry's numbers are identical for any K (default: 1)",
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
    su.add_argument("--no-progress", action="store_true", help="do not show the progress bar (on stderr)")
    su.set_defaults(handler=_cmd_submit)


def _add_leaderboard_parser(sub) -> None:
    le = sub.add_parser(
        "leaderboard",
        help="print the current leaderboard",
        description=(
            "Print the leaderboard from its entries: the ranking (score = mean over the scenarios of the entry's "
            "mean makespan over STD's on the same seeds; lower is better) and a table per scenario in the paper's "
            "layout. Every entry is validated against the schema first; an invalid one is reported (file and "
            "field) with exit status 1."
        ),
    )
    _add_leaderboard_dir(le)
    le.add_argument(
        "--markdown", action="store_true", help="print the generated Markdown (what README.md holds) instead of text"
    )
    le.add_argument(
        "--write",
        action="store_true",
        help="also regenerate README.md (below its generated marker) and chart.png from the entries, atomically",
    )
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
    le.add_argument("--workers", type=_positive_int, default=1, metavar="K",
                    help="worker processes for --check-sample and --full (default: 1)")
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
    ve.add_argument("--workers", type=_positive_int, default=1, metavar="K", help="worker processes (default: 1)")
    ve.add_argument("--sample", type=_positive_int, default=None, metavar="N",
                    help="re-run only the first N seeds per scenario (quicker; STD's means are then not compared)")
    ve.add_argument("--no-progress", action="store_true", help="do not show the progress bar (on stderr)")
    ve.set_defaults(handler=_cmd_verify)


# --------------------------------------------------------------------------- argument resolution
def resolve_scenarios(spec: str) -> list[str]:
    """Scenario ids from a ``--scenario`` value.

    Args:
        spec: Comma-separated names (``S2A4``: its latest version) or ids
            (``S2A4-v0``), case-insensitive, or ``all``.

    Returns:
        Registered ids, in the given order without repeats; for ``all``, the
        latest version of every registered scenario name, sorted by id.

    Raises:
        UsageError: An empty or unknown name; the message lists the valid ones.
    """
    from warehouse_marl.scenarios import get_scenario, scenario_ids

    ids = scenario_ids()
    latest = {}
    for sid in ids:
        scenario = get_scenario(sid)
        latest[scenario.name.lower()] = get_scenario(scenario.name).id
    by_id = {sid.lower(): sid for sid in ids}
    valid = ", ".join(sorted({get_scenario(i).name for i in ids}) + ["all"])
    chosen: list[str] = []
    for token in spec.split(","):
        key = token.strip().lower()
        if not key:
            raise UsageError(f"empty scenario name in --scenario {spec!r}; valid: {valid}")
        if key == "all":
            found = sorted(set(latest.values()))
        elif key in by_id:
            found = [by_id[key]]
        elif key in latest:
            found = [latest[key]]
        else:
            raise UsageError(
                f"unknown scenario {token.strip()!r} in --scenario {spec!r}; valid: {valid} "
                f"(or an id: {', '.join(ids)})"
            )
        chosen += [sid for sid in found if sid not in chosen]
    return chosen


def resolve_policies(spec: str) -> list[str]:
    """Policy names from a ``--policy`` value (comma-separated, case-insensitive).

    Raises:
        UsageError: An empty or unknown name; the message lists the registered ones.
    """
    from warehouse_marl.policies import policy_names

    known = policy_names()
    chosen: list[str] = []
    for token in spec.split(","):
        name = token.strip().lower()
        if not name:
            raise UsageError(f"empty policy name in --policy {spec!r}; valid: {', '.join(known)}")
        if name not in known:
            raise UsageError(f"unknown policy {token.strip()!r} in --policy {spec!r}; valid: {', '.join(known)}")
        if name not in chosen:
            chosen.append(name)
    return chosen


# --------------------------------------------------------------------------- evaluate
def _cmd_evaluate(args: argparse.Namespace) -> int:
    from warehouse_marl.core import MapError
    from warehouse_marl.evaluation import all_seeds, evaluate
    from warehouse_marl.evaluation.runner import attach_lower_bounds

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
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results = evaluate(
                scenarios, policies, args.replications, args.seed_set, args.workers, progress=not args.no_progress
            )
    except MapError as exc:
        print(f"{PROG} evaluate: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    for warning in caught:
        print(f"{PROG} evaluate: warning: {warning.message}", file=sys.stderr)
    try:
        results = attach_lower_bounds(results)
    except ValueError as exc:  # a malformed bounds file: the results stand without bounds
        print(f"{PROG} evaluate: warning: no lower bounds shown: {exc}", file=sys.stderr)
    if args.json:
        json.dump(_json_safe({"results": results}), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(format_report(results))
    return EXIT_OK


def _json_safe(value):
    """``value`` with every NaN float replaced by ``None`` (JSON has no NaN; it is written as null)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


def _num(value: float) -> str:
    return "n/a" if math.isnan(value) else f"{value:.2f}"


def format_report(results: Sequence[dict]) -> str:
    """The human-readable report of :func:`warehouse_marl.evaluation.evaluate` results.

    One table per measure, laid out like the paper's Tables 2-5: a row pair per
    scenario, each policy's mean over its (std), and, when there are several
    policies, for each other policy the paired Diff. (first minus it) over its
    (std), Diff. % of the first policy's mean and the 95% confidence interval.
    Under the makespan table, for each scenario with a ``"lower_bound"``
    (:func:`~warehouse_marl.evaluation.runner.attach_lower_bounds`), the mean
    bound and each policy's gap closed, (first policy - it) / (first policy -
    bound) on mean makespan. Then each policy's look-ahead per scenario.

    Args:
        results: The list :func:`~warehouse_marl.evaluation.evaluate` returns,
            optionally with ``"lower_bound"`` per scenario.

    Returns:
        The text, ending with a newline.
    """
    from warehouse_marl.evaluation.leaderboard import BOUND_LABEL, format_lookahead
    from warehouse_marl.evaluation.runner import gap_closed
    from warehouse_marl.evaluation.stats import paired_difference

    first = results[0]
    policies = list(first["policies"])
    base, others = policies[0], policies[1:]
    lines = [
        f"Seed set: {first['seed_set']}; {first['replications']} replications per scenario and policy "
        f"(paired: every policy runs on the same seeds).",
        "",
    ]
    for key, title, unit in _TABLES:
        group = [""] * (1 + len(policies))
        header = ["Scenario", *policies]
        for other in others:
            group += [f"{base} - {other}", "", ""]
            header += ["Diff.", "Diff. %", "95% CI of Diff."]
        rows = []
        for entry in results:
            stats = entry["policies"]
            top = [entry["scenario"]] + [_num(stats[p][key]["mean"]) for p in policies]
            bottom = [""] + [f"({_num(stats[p][key]['std'])})" for p in policies]
            values = {p: [r[key] for r in stats[p]["per_replication"]] for p in policies}
            for other in others:
                diff = paired_difference(values[base], values[other])
                ci = "n/a" if math.isnan(diff.ci_low) else f"[{_num(diff.ci_low)}, {_num(diff.ci_high)}]"
                top += [_num(diff.mean), _num(diff.percent), ci]
                bottom += [f"({_num(diff.std)})", "", ""]
            rows += [top, bottom]
        lines.append(f"{title} ({unit}): mean over (std)")
        lines += _render(group if others else None, header, rows)
        if key == "makespan":
            for entry in results:
                bound = entry.get("lower_bound")
                if bound is None:
                    continue
                stats = entry["policies"]
                closed = []
                for p in policies:
                    value = gap_closed(stats[base]["makespan"]["mean"], stats[p]["makespan"]["mean"], bound["mean"])
                    closed.append(f"{p} {'n/a' if math.isnan(value) else f'{100 * value:.1f}%'}")
                lines.append(
                    f"{entry['scenario']}: {BOUND_LABEL} {_num(bound['mean'])}, mean over the "
                    f"{len(bound['per_seed'])} seeds; gap closed = ({base} - policy) / ({base} - bound): "
                    + ", ".join(closed) + "."
                )
        lines.append("")
    counted = [(entry["scenario"], [(name, stats) for name, stats in entry["policies"].items() if "lookahead" in stats])
               for entry in results]  # results put together by hand (examples/) may lack the count
    if any(pairs for _, pairs in counted):
        lines.append("Look-ahead: simulator forks per decision, counted by the harness (none for a rule or a learned "
                     "policy).")
        for scenario, pairs in counted:
            cells = []
            for name, stats in pairs:
                forks = sum(r["forks"] for r in stats["per_replication"])
                cells.append(f"{name} {format_lookahead({'forks': forks, 'forks_per_decision': stats['lookahead']})}")
            if cells:
                lines.append(f"  {scenario}: " + ", ".join(cells) + ".")
        lines.append("")
    for entry in results:
        for name, stats in entry["policies"].items():
            if "fallback_rate" in stats:
                reps = stats["per_replication"]
                lines.append(
                    f"{entry['scenario']} {name}: fell back to STD in {sum(r['fallbacks'] for r in reps)} of "
                    f"{sum(r['decisions'] for r in reps)} decisions ({100 * stats['fallback_rate']:.1f}%)."
                )
    lines.append("Mean over (sample standard deviation, ddof=1) across the replications.")
    if others:
        names = ", ".join(repr(o) for o in others)
        lines.append(f"Diff. = {base!r} - other ({names}), per seed (paired): mean over (std).")
        lines.append(f"Diff. % = 100 x Diff. / mean of {base!r}; 95% CI of the mean Diff.: Student t, n-1 df.")
    return "\n".join(lines) + "\n"


def _render(group: list[str] | None, header: list[str], rows: list[list[str]]) -> list[str]:
    """Text table lines: the first column left-aligned, the others right-aligned.

    ``group`` labels span three columns each (a group of Diff. columns), centred.
    """
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    gap = "  "
    if group is not None:
        for start in range(len(group)):
            if group[start]:
                span = sum(widths[start : start + 3]) + 2 * len(gap)
                if len(group[start]) > span:
                    widths[start + 2] += len(group[start]) - span
    out = []
    if group is not None:
        cells, i = [], 0
        while i < len(header):
            if group[i]:
                span = sum(widths[i : i + 3]) + 2 * len(gap)
                cells.append(group[i].center(span))
                i += 3
            else:
                cells.append(" " * widths[i])
                i += 1
        out.append(gap.join(cells).rstrip())

    def line(row: list[str]) -> str:
        return gap.join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))).rstrip()

    out.append(line(header))
    out.append(gap.join("-" * w for w in widths))
    out += [line(row) for row in rows]
    return out


# --------------------------------------------------------------------------- scenarios
def _cmd_scenarios(args: argparse.Namespace) -> int:
    import hashlib

    from warehouse_marl.evaluation.seeds import OFFICIAL_SEEDS, scenario_name
    from warehouse_marl.scenarios import get_scenario, scenario_ids

    header = ["id", "map", "AMRs", "tasks", "map sha256", "seeds", "description"]
    rows = []
    for sid in scenario_ids():
        scenario = get_scenario(sid)
        path = scenario.resolved_map_path()
        if path.is_file():
            sha = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
            if scenario.map_sha256 is not None and not scenario.map_sha256.startswith(sha):
                sha += " (MISMATCH)"
        else:
            sha = "(map missing)"
        seeds = "published" if scenario_name(sid) in OFFICIAL_SEEDS else "derived"
        rows.append([sid, scenario.map_path, str(scenario.config.num_amrs), str(scenario.config.num_tasks), sha, seeds,
                     scenario.description])
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    for row in [header, ["-" * w for w in widths], *rows]:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
    return EXIT_OK


# --------------------------------------------------------------------------- submit and leaderboard
def _cmd_submit(args: argparse.Namespace) -> int:
    from warehouse_marl.core import MapError
    from warehouse_marl.evaluation import leaderboard as lb
    from warehouse_marl.evaluation import submission
    from warehouse_marl.evaluation.sandbox import Limits, SubmissionRejected

    where = f"{PROG} submit"
    limits = Limits(args.decision_timeout, args.setup_timeout, args.time_limit)
    try:
        if args.name is not None:
            submission.validate_name(args.name)
        if args.check:
            blocks = submission.check(args.policy_file, args.weights, args.workers, limits, not args.no_progress,
                                      memory_limit=args.memory_limit)
            sys.stdout.write(submission.format_check(blocks))
            return EXIT_OK
        if args.name is None:
            raise UsageError("--name NAME is required (or pass --check for a quick validation that writes nothing)")
        result = submission.submit(
            args.policy_file, args.name, args.weights, args.leaderboard_dir, args.workers, args.overwrite, limits,
            not args.no_progress, memory_limit=args.memory_limit,
        )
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


def _cmd_leaderboard(args: argparse.Namespace) -> int:
    from warehouse_marl.evaluation import leaderboard as lb

    folder = Path(args.leaderboard_dir)
    if not folder.is_dir():  # a typo must not read as an empty leaderboard
        what = "is not a folder" if folder.exists() else "no such folder"
        raise UsageError(f"--leaderboard-dir {args.leaderboard_dir!r}: {what}")
    try:
        entries = lb.load_entries(args.leaderboard_dir)
        text = lb.render_markdown(entries) if args.markdown else lb.render_text(entries)  # reads the bounds file
        if args.check_sample is not None or args.full:
            if not _check_board(folder, entries, None if args.full else args.check_sample, args.workers):
                print(f"{PROG} leaderboard: error: entries differ from the current simulator (above); nothing was "
                      "written", file=sys.stderr)
                return EXIT_FAILURE
        if args.write:
            written = lb.regenerate(args.leaderboard_dir, entries)
    except (lb.EntryError, lb.LeaderboardError) as exc:
        print(f"{PROG} leaderboard: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    sys.stdout.write(text)
    if args.write:
        print("Wrote " + ", ".join(str(p) for p in written) + ".", file=sys.stderr)
    return EXIT_OK


def _check_board(folder: Path, entries: list[dict], sample: int | None, workers: int) -> bool:
    """``leaderboard --check-sample N`` / ``--full``: STD's means now, and a re-run of each entry found in baselines/.

    Prints each difference and each entry that could not be re-run on stderr; ``True`` when nothing differs.
    """
    from warehouse_marl.evaluation import submission
    from warehouse_marl.evaluation.sandbox import SubmissionRejected

    ok = True
    if entries:  # STD's means on the official seeds: one STD for every entry, so one run checks the baseline
        std = list(_std_differences(entries, workers))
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
            result = submission.rescore(entry, files[0], files[1], workers, sample)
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


def _std_differences(entries: list[dict], workers: int):
    from warehouse_marl.evaluation import submission
    from warehouse_marl.evaluation.runner import MEASURES
    from warehouse_marl.evaluation.stats import mean
    from warehouse_marl.scenarios import get_scenario

    first = entries[0]
    sids = list(first["scenarios"])
    rows = submission._std_rows([get_scenario(sid) for sid in sids], "official", first["replications"], workers)
    for sid, std in zip(sids, rows):
        for m in MEASURES:
            values = [r[m] for r in std]
            now = None if any(v is None or v != v for v in values) else mean(values)
            was = first["scenarios"][sid]["vs_std"][m]["std_mean"]
            if (now is None) != (was is None) or (now is not None and not math.isclose(now, was, rel_tol=1e-9)):
                yield submission.Difference(f"std_mean.{m}", sid, None, was, now)


def _cmd_verify(args: argparse.Namespace) -> int:
    from warehouse_marl.evaluation import leaderboard as lb
    from warehouse_marl.evaluation import submission
    from warehouse_marl.evaluation.sandbox import SubmissionRejected

    where = f"{PROG} verify"
    try:
        entry = lb.load_entry(args.entry)
        result = submission.rescore(entry, args.policy, args.weights, args.workers, args.sample,
                                    not args.no_progress)
    except submission.SubmissionError as exc:
        raise UsageError(str(exc)) from None
    except (lb.EntryError, OSError) as exc:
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


# --------------------------------------------------------------------------- render
def _cmd_render(args: argparse.Namespace) -> int:
    from pathlib import Path

    from warehouse_marl.policies import make_policy
    from warehouse_marl.render.video import VIDEO_SUFFIXES, render_replication
    from warehouse_marl.scenarios import get_scenario

    scenarios = resolve_scenarios(args.scenario)
    if len(scenarios) != 1:
        raise UsageError(f"--scenario must name one scenario, got {args.scenario!r}")
    policies = resolve_policies(args.policy)
    if len(policies) != 1:
        raise UsageError(f"--policy must name one policy, got {args.policy!r}")
    policy_name = policies[0]
    out = Path(args.out)
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise UsageError(f"--out must end in {' or '.join(VIDEO_SUFFIXES)}, got {args.out!r}")
    if not out.parent.is_dir():
        raise UsageError(f"--out folder {str(out.parent)!r} does not exist")
    if args.scale > 32:
        raise UsageError(f"--scale must be at most 32, got {args.scale}")
    scenario = get_scenario(scenarios[0])
    frames = render_replication(scenario, make_policy(policy_name), args.seed, out, scale=args.scale,
                                fps=args.fps, every=args.every, progress=not args.no_progress)
    print(f"Wrote {out}: {frames} frames of {scenario.id} under {policy_name!r}, seed {args.seed}.")
    return EXIT_OK


# --------------------------------------------------------------------------- train
def _cmd_train(args: argparse.Namespace) -> int:
    from warehouse_marl.rl.train import TrainConfig, train

    (scenario,) = resolve_scenarios(args.scenario)[:1] or [None]
    changes = {"scenario": scenario, "timesteps": args.timesteps, "eval_every": args.eval_every,
               "eval_seeds": args.eval_seeds, "checkpoint_every": args.checkpoint_every, "seed": args.seed,
               "threads": args.threads}
    for name, value in (("view", args.view), ("mode", args.mode), ("demo_transitions", args.demos),
                        ("shaping", args.shaping), ("expert", args.expert),
                        ("label_transitions", args.label_transitions), ("traffic_penalty", args.traffic_penalty),
                        ("route_horizon", args.route_horizon), ("distance_channel", args.distance_channel)):
        if value is not None:
            changes[name] = value
    dqn = {}
    if args.arch is not None:
        dqn["arch"] = args.arch
    if args.buffer_size is not None:
        dqn["buffer_size"] = args.buffer_size
    if args.exploration_fraction is not None:
        if not 0 < args.exploration_fraction <= 1:
            raise UsageError(f"--exploration-fraction must be in (0, 1], got {args.exploration_fraction}")
        dqn["exploration_fraction"] = args.exploration_fraction
    if args.exploration_initial_eps is not None:
        if not 0 <= args.exploration_initial_eps <= 1:
            raise UsageError(f"--exploration-initial-eps must be in [0, 1], got {args.exploration_initial_eps}")
        dqn["exploration_initial_eps"] = args.exploration_initial_eps
    if args.learning_rate is not None:
        if not args.learning_rate > 0:
            raise UsageError(f"--learning-rate must be > 0, got {args.learning_rate}")
        dqn["learning_rate"] = args.learning_rate
    if args.init_from is not None and not (Path(args.init_from) / "model.pt").is_file():
        raise UsageError(f"--init-from {args.init_from}: no model.pt there")
    try:
        config = TrainConfig.for_recipe(args.recipe, dqn=dqn, **changes)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        result = train(config, args.out, resume=args.resume, init_from=args.init_from, keep_best=args.keep_best,
                       progress=not args.no_progress, command=_command_line())
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    which = f"the best model (at {result['timesteps']} steps)" if args.keep_best else "the last model"
    print(f"Trained {config.timesteps} steps on {scenario}; {which}: held-out success {result['success']:.1%}, "
          f"conflict {result['conflict']:.1%}, timeout {result['timeout']:.1%} over {result['requests']} "
          f"live requests of {config.eval_seeds} dev seeds. Wrote {args.out}/model.pt, config.json, figure3.png.")
    return EXIT_OK


def _command_line() -> str:
    """This process's command line as a shell would take it, to record in a model's config.json."""
    import shlex

    return "warehouse-marl " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _cmd_soup(args: argparse.Namespace) -> int:
    from warehouse_marl.rl.soup import make_soup

    try:
        result = make_soup(args.sources, args.out, eval_seeds=args.eval_seeds, command=_command_line())
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(f"Averaged {len(args.sources)} weights files into {args.out}/model.pt: held-out success "
          f"{result['success']:.1%}, conflict {result['conflict']:.1%}, timeout {result['timeout']:.1%} over "
          f"{result['requests']} live requests of {args.eval_seeds} dev seeds.")
    return EXIT_OK


# --------------------------------------------------------------------------- bounds
def _cmd_bounds(args: argparse.Namespace) -> int:
    from warehouse_marl.core import MapError
    from warehouse_marl.evaluation import seeds_for
    from warehouse_marl.evaluation.bounds import bounds_path, compute_bounds, write_bounds
    from warehouse_marl.scenarios import get_scenario

    scenarios = [get_scenario(sid) for sid in resolve_scenarios(args.scenario)]
    try:
        seeds = {s.id: seeds_for(s.id, args.seed_set, args.replications) for s in scenarios}
        for scenario in scenarios:
            scenario.load_map()
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    except (MapError, OSError) as exc:
        print(f"{PROG} bounds: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    solver = {"name": "subset-dp (warehouse_marl.core.mission.solve)", "time_limit_s": args.time_limit}
    results, lines = {}, []
    for scenario in scenarios:
        rows = compute_bounds(scenario, seeds[scenario.id], args.time_limit, args.workers, not args.no_progress)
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


# --------------------------------------------------------------------------- entry point
def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Args:
        argv: Arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit status: 0 success, 1 failure (e.g. a missing map file), 2 bad
        arguments (one line on stderr), 130 interrupted.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or an argparse error (2, message already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    try:
        return args.handler(args)
    except UsageError as exc:
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): stop quietly
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILURE


if __name__ == "__main__":
    raise SystemExit(main())
