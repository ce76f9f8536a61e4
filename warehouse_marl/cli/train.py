"""``warehouse-marl train`` and ``warehouse-marl soup``: the paper's DQN (needs the rl extra, torch)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from warehouse_marl.cli._common import (
    EXIT_OK,
    UsageError,
    _positive_int,
    _seed,
    add_progress,
    add_run_folder,
    resolve_scenarios,
)


def add_parsers(sub) -> None:
    """Add the ``train`` and ``soup`` subcommands to ``sub`` (the parser's subparsers)."""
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
    add_run_folder(tr)
    tr.add_argument("--view", choices=("global", "egocentric"), default=None,
                    help="observation view (default: the recipe's)")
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
    tr.add_argument("--near-penalty", "--traffic-penalty", dest="near_penalty", type=float, default=None,
                    help="reward subtracted per step ending within 4 ft of an active AMR (ours; the planner "
                    "optimises it too; default: the recipe's; --traffic-penalty is its old name)")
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
    tr.add_argument("--eval-every", type=int, default=10_000,
                    help="env steps between held-out evaluations (default: 10000)")
    tr.add_argument("--eval-seeds", type=_positive_int, default=10, help="dev seeds per evaluation (default: 10)")
    tr.add_argument("--checkpoint-every", type=_positive_int, default=10_000, help="env steps between checkpoints")
    tr.add_argument("--seed", type=_seed, default=0,
                    help="seed of the env, the model and the demonstrations, an integer >= 0 (default: 0)")
    tr.add_argument("--threads", type=_positive_int, default=1, help="torch CPU threads (default: 1)")
    tr.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    add_progress(tr, "no progress bar on stderr")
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


def _cmd_train(args: argparse.Namespace) -> int:
    # torch: imported when the subcommand runs, not with the parser (startup time; torch is an optional extra).
    from warehouse_marl.rl.train import TrainConfig, train

    (scenario,) = resolve_scenarios(args.scenario, lifelong=False)[:1] or [None]
    changes = {"scenario": scenario, "timesteps": args.timesteps, "eval_every": args.eval_every,
               "eval_seeds": args.eval_seeds, "checkpoint_every": args.checkpoint_every, "seed": args.seed,
               "threads": args.threads}
    for name, value in (("view", args.view), ("mode", args.mode), ("demo_transitions", args.demos),
                        ("shaping", args.shaping), ("expert", args.expert),
                        ("label_transitions", args.label_transitions), ("near_penalty", args.near_penalty),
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
    # torch: imported when the subcommand runs, not with the parser (startup time; torch is an optional extra).
    from warehouse_marl.rl.soup import make_soup

    try:
        result = make_soup(args.sources, args.out, eval_seeds=args.eval_seeds, command=_command_line())
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(f"Averaged {len(args.sources)} weights files into {args.out}/model.pt: held-out success "
          f"{result['success']:.1%}, conflict {result['conflict']:.1%}, timeout {result['timeout']:.1%} over "
          f"{result['requests']} live requests of {args.eval_seeds} dev seeds.")
    return EXIT_OK
