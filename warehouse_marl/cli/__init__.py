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
* ``train-dispatcher``: distil the rollout into the ``distilled`` dispatcher, a network that decides
  without look-ahead (:mod:`warehouse_marl.rl.distill`).
* ``train-marl``: train IPPO or MAPPO from the env's reward, one network shared by every AMR
  (:mod:`warehouse_marl.rl.marl`).
* ``soup``: average the weights of fine-tuned runs into one model
  (:mod:`warehouse_marl.rl.soup`).
* ``bounds``: per-seed lower bounds on makespan, the exact traffic-free optimum
  (:mod:`warehouse_marl.evaluation.bounds`).
* ``best-known``: per-seed best-known solutions with traffic, the least makespan found and its dispatch
  (:mod:`warehouse_marl.evaluation.best_known`).

Examples::

    warehouse-marl evaluate --scenario all --policy std,random --replications 100 --workers 4
    warehouse-marl evaluate --scenario all --policy std,rollout --backend ray --address HEAD_IP:6379
    warehouse-marl submit --check my_policy.py
    warehouse-marl submit my_policy.py --name my-team --workers 2
    warehouse-marl leaderboard

Bad arguments print one line on stderr and exit with status 2. ``evaluate``, ``submit``, ``leaderboard
--check-sample``, ``verify``, ``bounds``, ``best-known``, ``train-dispatcher`` and ``train-marl`` take ``--backend
ray`` (``--address``, ``--max-retries``): the same runs on a Ray cluster (:mod:`warehouse_marl.evaluation.backends`,
``docs/distributed.md``).

Each subcommand family is a module here (:mod:`.evaluate`, :mod:`.board`, :mod:`.render`, :mod:`.train`,
:mod:`.distill`, :mod:`.marl`, :mod:`.bounds`, :mod:`.best_known`) that adds its subparsers and handlers; :mod:`._common` holds what they share. A handler imports what its
subcommand needs when it runs, so importing this package and building the
parser loads none of gymnasium, pettingzoo, torch, matplotlib or pygame (a
test checks it). Building the parser does read the submission limits'
defaults from :mod:`warehouse_marl.evaluation` (``Limits``, ``DEFAULT_MEMORY_LIMIT``),
which loads numpy and the simulator core.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from warehouse_marl.cli import best_known, board, bounds, distill, evaluate, marl, render, train
from warehouse_marl.cli._common import (
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    PROG,
    UsageError,
    _Parser,
    resolve_policies,
    resolve_scenarios,
)
from warehouse_marl.cli.report import format_report


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``warehouse-marl`` and its subcommands."""
    parser = _Parser(
        prog=PROG,
        description="A benchmark for dispatching warehouse AMRs (reproducing the WSC 2019 task-selection DQN paper).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    evaluate.add_parsers(sub)  # evaluate, scenarios
    board.add_parsers(sub)  # submit, leaderboard, verify
    render.add_parser(sub)
    train.add_parsers(sub)  # train, soup
    distill.add_parser(sub)  # train-dispatcher
    marl.add_parser(sub)  # train-marl
    bounds.add_parser(sub)
    best_known.add_parser(sub)
    return parser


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
    from warehouse_marl.core import jit_enabled

    try:
        jit_enabled()  # a bad WAREHOUSE_MARL_JIT is one line here, before any work
    except ValueError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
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


__all__ = [
    "EXIT_FAILURE", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_USAGE", "PROG", "UsageError", "build_parser",
    "format_report", "main", "resolve_policies", "resolve_scenarios",
]
