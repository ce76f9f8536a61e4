"""What every subcommand shares: the parser class, argparse types, the options, exit statuses, and name resolution.

The standard library only at import; the registries (and with them numpy and
the simulator) are imported when a ``--scenario`` or ``--policy`` value is
resolved, which happens once a subcommand runs.
"""

from __future__ import annotations

import argparse
import contextlib
import math
from typing import Callable

PROG = "warehouse-marl"

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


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
        raise argparse.ArgumentTypeError(
            f"must be bytes, or with a K, M or G suffix (e.g. 4G), or none; got {text!r}"
        ) from None
    if not math.isfinite(value) or value * scale < 64 * 1024**2:
        raise argparse.ArgumentTypeError(f"must be at least 64M, got {text}")
    return int(value * scale)


def add_workers(parser: argparse.ArgumentParser, help: str, *, default: int = 1, metavar: str | None = "K") -> None:
    """Add ``--workers``: how many worker processes (an integer >= 1).

    Args:
        parser: The subcommand's parser.
        help: What the workers do, without the default (``" (default: N)"`` is appended).
        default: The number of workers without the flag.
        metavar: The value's name in the usage line (``None``: argparse's, ``WORKERS``).
    """
    parser.add_argument("--workers", type=_positive_int, default=default, metavar=metavar,
                        help=f"{help} (default: {default})")


def add_json(parser: argparse.ArgumentParser, help: str) -> None:
    """Add ``--json``: print the results as JSON on stdout (``help`` says what the JSON holds)."""
    parser.add_argument("--json", action="store_true", help=help)


PROGRESS_HELP = "do not show the progress bar (on stderr)"
"""The help of ``--no-progress`` where a subcommand does not word it otherwise."""


def add_progress(parser: argparse.ArgumentParser, help: str = PROGRESS_HELP) -> None:
    """Add ``--no-progress``: no progress bar on stderr (read back as ``not args.no_progress``)."""
    parser.add_argument("--no-progress", action="store_true", help=help)


def add_run_folder(parser: argparse.ArgumentParser) -> None:
    """Add the required ``--out``: the training run's folder (``train`` and ``train-dispatcher``)."""
    parser.add_argument("--out", required=True, help="the run's folder")


_DEFAULT_MAX_RETRIES = 3  # warehouse_marl.evaluation.backends.DEFAULT_MAX_RETRIES (not imported: --help stays light)


def add_backend_arguments(parser: argparse.ArgumentParser, what: str = "the replications",
                          task: str = "scenario, policy and seed") -> None:
    """Add ``--backend``, ``--address`` and ``--max-retries`` (read back with :func:`backend_from_args`);
    ``what`` runs, one Ray task per ``task``."""
    parser.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help=f"where {what} run: 'process', this machine's processes (--workers); 'ray', one Ray task per "
        f"{task} on a Ray cluster's CPUs (pip install \"warehouse-marl[ray]\"; see "
        "docs/distributed.md); the results are identical (default: process)",
    )
    parser.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="with --backend ray: the cluster, as ray.init takes it: HEAD_IP:6379 from a node of the cluster, "
        "ray://HEAD_IP:10001 (Ray Client) from outside it, 'auto' for the cluster this machine is in; default: "
        "RAY_ADDRESS or a cluster started here with 'ray start', else a new local Ray instance",
    )
    parser.add_argument(
        "--max-retries",
        type=_non_negative_int,
        default=None,
        metavar="N",
        help="with --backend ray: times a task whose worker process or node died is re-run; an exception of "
        f"the code itself is reported at once, with its seed (default: {_DEFAULT_MAX_RETRIES})",
    )


def backend_from_args(args: argparse.Namespace):
    """The :class:`~warehouse_marl.evaluation.backends.RayBackend` the arguments ask for, ``None`` for processes.

    Raises:
        UsageError: ``--address`` or ``--max-retries`` without ``--backend ray``, or ``--workers K`` (K > 1)
            with it.
    """
    if args.backend != "ray":
        for flag, value in (("--address", args.address), ("--max-retries", args.max_retries)):
            if value is not None:
                raise UsageError(f"{flag} needs --backend ray")
        return None
    if getattr(args, "workers", 1) != 1:
        raise UsageError(f"--workers {args.workers} is for --backend process; --backend ray uses every CPU of "
                         "the Ray cluster")
    from warehouse_marl.evaluation.backends import RayBackend

    retries = _DEFAULT_MAX_RETRIES if args.max_retries is None else args.max_retries
    return RayBackend(args.address, retries)


@contextlib.contextmanager
def backend_session(backend):
    """A Ray session for a subcommand's whole run (``backend`` a ``RayBackend``), or nothing (``None``).

    One session serves every run inside (``submit`` runs STD and then the policy; ``bounds`` one run per
    scenario), so Ray starts once.

    Raises:
        warehouse_marl.evaluation.backends.BackendError: Ray is missing or unreachable.
    """
    if backend is None:
        yield None
        return
    from warehouse_marl.evaluation.backends import ray_session

    with ray_session(backend) as ray:
        yield ray


def resolve_scenarios(spec: str, *, lifelong: bool = True) -> list[str]:
    """Scenario ids from a ``--scenario`` value.

    Args:
        spec: Comma-separated names (``S2A4``, ``S2A4-P85``: the latest version) or ids (``S2A4-v0``,
            ``S2A4-P85-v0``), case-insensitive; ``all`` for the paper's scenarios, ``lifelong`` for the lifelong
            track's.
        lifelong: Whether the lifelong track's scenarios are accepted (``False`` for the subcommands that work
            on the paper's batch of tasks: ``bounds``, ``train``, ``train-dispatcher``, ``render``).

    Returns:
        Registered ids, in the given order without repeats; for ``all`` (``lifelong``), the latest version of
        every registered scenario name of the paper's (the lifelong) track, sorted by id.

    Raises:
        UsageError: An empty or unknown name (the message lists the valid ones), or a lifelong scenario where
            ``lifelong`` is false.
    """
    from warehouse_marl.core.scenarios import get_scenario, scenario_ids  # numpy: loaded only when a command runs

    tracks = {"all": scenario_ids("paper"), "lifelong": scenario_ids("lifelong")}
    if not lifelong:
        chosen = resolve_scenarios(spec)
        refused = [sid for sid in chosen if get_scenario(sid).track == "lifelong"]
        if refused:
            raise UsageError(f"{refused[0]} is a lifelong scenario; this subcommand takes the paper's: "
                             f"{', '.join(tracks['all'])}")
        return chosen
    ids = tracks["all"] + tracks["lifelong"]
    latest = {}
    for sid in ids:
        scenario = get_scenario(sid)
        latest[scenario.name.lower()] = get_scenario(scenario.name).id
    by_id = {sid.lower(): sid for sid in ids}
    valid = ", ".join(sorted({get_scenario(i).name for i in tracks["all"]}) + ["all"]
                      + sorted({get_scenario(i).name for i in tracks["lifelong"]}) + ["lifelong"])
    chosen: list[str] = []
    for token in spec.split(","):
        key = token.strip().lower()
        if not key:
            raise UsageError(f"empty scenario name in --scenario {spec!r}; valid: {valid}")
        if key in tracks:
            found = sorted({latest[get_scenario(sid).name.lower()] for sid in tracks[key]})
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


def add_paper_seeds(parser: argparse.ArgumentParser) -> None:
    """Add ``--scenario``, ``--seed-set`` and ``--replications``: the paper scenarios and seeds that
    :func:`paper_scenarios_and_seeds` reads (``bounds``, ``best-known``)."""
    parser.add_argument("--scenario", default="all", metavar="NAME[,NAME...]",
                        help="paper scenario(s), as for evaluate (default: all)")
    parser.add_argument("--seed-set", choices=("official", "dev"), default="official",
                        help="the published seed set (default: official)")
    parser.add_argument("--replications", type=_positive_int, default=100, metavar="N",
                        help="the first N seeds of the set, 1..100 (default: 100)")


def paper_scenarios_and_seeds(args: argparse.Namespace) -> tuple[list, dict[str, list[int]]]:
    """The paper scenarios of ``args.scenario`` (maps loaded) and each one's first ``args.replications`` seeds of
    ``args.seed_set``: what ``bounds`` and ``best-known`` work on.

    Raises:
        UsageError: An unknown scenario or a bad seed request.
        MapError, OSError: A scenario's map is missing or changed (the command's error, not the user's).
    """
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.seeds import seeds_for

    scenarios = [get_scenario(sid) for sid in resolve_scenarios(args.scenario, lifelong=False)]
    try:
        seeds = {s.id: seeds_for(s.id, args.seed_set, args.replications) for s in scenarios}
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    for scenario in scenarios:
        scenario.load_map()
    return scenarios, seeds


def resolve_policies(spec: str) -> list[str]:
    """Policy names from a ``--policy`` value (comma-separated, case-insensitive).

    Raises:
        UsageError: An empty or unknown name; the message lists the registered ones.
    """
    from warehouse_marl.policies import policy_names  # numpy: loaded only when a command runs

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
