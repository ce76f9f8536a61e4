"""``warehouse-marl render``: a video of one replication."""

from __future__ import annotations

import argparse
from pathlib import Path

from warehouse_marl.cli._common import (
    EXIT_OK,
    UsageError,
    _positive_fps,
    _positive_int,
    _seed,
    add_progress,
    resolve_policies,
    resolve_scenarios,
)


def add_parser(sub) -> None:
    """Add the ``render`` subcommand to ``sub`` (the parser's subparsers)."""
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
    add_progress(re_, "no progress bar on stderr")
    re_.set_defaults(handler=_cmd_render)


def _cmd_render(args: argparse.Namespace) -> int:
    # Imported when the subcommand runs, not with the parser: keeps `warehouse-marl --help` fast.
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.policies import make_policy
    from warehouse_marl.render.video import VIDEO_SUFFIXES, render_replication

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
