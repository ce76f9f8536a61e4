"""``warehouse-marl train-marl``: IPPO or MAPPO from the env's reward alone (needs torch and sb3-contrib)."""

from __future__ import annotations

import argparse
import dataclasses
import sys

from warehouse_marl.cli._common import (
    EXIT_FAILURE,
    EXIT_OK,
    PROG,
    UsageError,
    _positive_int,
    add_backend_arguments,
    add_progress,
    add_run_folder,
    add_workers,
    backend_from_args,
    backend_session,
)

ALGOS = ("ippo", "mappo")


def add_parser(sub) -> None:
    """Add the ``train-marl`` subcommand to ``sub`` (the parser's subparsers)."""
    tm = sub.add_parser(
        "train-marl",
        help="train IPPO or MAPPO from the env's reward: one network shared by every AMR",
        description="Train one network shared by every AMR with sb3-contrib's MaskablePPO on per-AMR semi-MDP "
        "transitions of the PettingZoo AEC env, from the env's reward alone (no teacher, no look-ahead): IPPO "
        "(each AMR's critic sees its own observation) or MAPPO (a centralised critic sees the global state). "
        "The recipe is a JSON file (baselines/ippo/README.md documents the keys); the run samples training "
        "seeds only, evaluates on dev seeds, and writes run.json, curve.csv, checkpoints and the best dev "
        "evaluation's model.pt and config.json into --out. Needs torch: pip install \"warehouse-marl[rl]\".",
    )
    add_run_folder(tm)
    tm.add_argument("--algo", choices=ALGOS, default="ippo",
                    help="the shipped recipe to train, baselines/<algo>/<track>/recipe.json (default: ippo; "
                    "ignored with --recipe)")
    tm.add_argument("--track", choices=("paper", "lifelong"), default="paper",
                    help="the shipped recipe's track: the paper's three scenarios, or the lifelong track's six "
                    "(default: paper; ignored with --recipe)")
    tm.add_argument("--recipe", default=None, help="a recipe file (JSON object of MarlConfig's keys) instead of "
                    "the shipped one")
    tm.add_argument("--seed", type=int, default=0,
                    help="the training seed, 0 to 999: the network, the minibatches and the training replications "
                    "(default: 0)")
    tm.add_argument("--decisions", type=_positive_int, default=None,
                    help="train on this many decisions instead of the recipe's (a resumed run may go further)")
    tm.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    add_workers(tm, "processes sampling a rollout's shards (a recipe with shards >= 1; the samples are those of "
                "one process)")
    add_backend_arguments(tm, "a rollout's shards (a recipe with shards >= 1)", "shard")
    add_progress(tm, "no progress bar on stderr")
    tm.set_defaults(handler=_cmd_train_marl)


def _cmd_train_marl(args: argparse.Namespace) -> int:
    # torch and sb3-contrib: imported when the subcommand runs, not with the parser.
    from warehouse_marl.evaluation.backends import BackendError, RayPool, ReplicationFailed
    from warehouse_marl.policies.models import shipped_models_dir
    from warehouse_marl.rl.distill_pool import WorkerPool
    from warehouse_marl.rl.marl import train_marl
    from warehouse_marl.rl.marl_config import MarlConfig

    path = args.recipe if args.recipe is not None else shipped_models_dir(args.algo) / args.track / "recipe.json"
    backend = backend_from_args(args)
    try:
        config = MarlConfig.load(path)
        if args.decisions is not None:
            config = dataclasses.replace(config, decisions=args.decisions)
        if (backend is not None or args.workers > 1) and not config.shards:
            raise ValueError(f"{path}: shards is 0; --workers and --backend ray sample a rollout's shards, so the "
                             "recipe needs shards >= 1")
        if backend is not None:
            pool = RayPool(backend, "train-marl shards")
        else:
            pool = WorkerPool(args.workers) if args.workers > 1 else None
        try:
            with backend_session(backend):
                result = train_marl(config, args.out, args.seed, resume=args.resume, progress=not args.no_progress,
                                    mapper=None if pool is None else pool.map)
        finally:
            if pool is not None:
                pool.close()
    except (FileNotFoundError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    except (BackendError, ReplicationFailed) as exc:
        print(f"{PROG} train-marl: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    best, last = result["best"], result["curve"][-1]
    ratios = ", ".join(f"{sid} {best[f'{sid}_ratio']:.4f}" for sid in config.scenarios)
    print(f"Trained {config.algo} (seed {args.seed}) on {', '.join(config.scenarios)}: {last['decisions']} decisions "
          f"in {last['wall_s'] / 60:.1f} min. Best dev evaluation at {best['decisions']} decisions: ratio to STD "
          f"{ratios} (mean {best['mean_ratio']:.4f}). Wrote {args.out}/model.pt, config.json, curve.csv.")
    return EXIT_OK
