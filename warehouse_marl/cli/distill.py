"""``warehouse-marl train-dispatcher``: distil the rollout into a no-look-ahead network (needs torch)."""

from __future__ import annotations

import argparse
import sys

from warehouse_marl.cli._common import (
    EXIT_FAILURE,
    EXIT_OK,
    PROG,
    UsageError,
    _non_negative_int,
    _positive_int,
    _seed,
    add_backend_arguments,
    add_progress,
    add_run_folder,
    add_workers,
    backend_from_args,
    backend_session,
    resolve_scenarios,
)


def add_parser(sub) -> None:
    """Add the ``train-dispatcher`` subcommand to ``sub`` (the parser's subparsers)."""
    td = sub.add_parser(
        "train-dispatcher",
        help="train the distilled dispatcher: imitate the rollout's per-candidate values with DAgger",
        description="Distil the rollout dispatcher (look-ahead through the simulator) into a candidate scorer "
        "that decides without look-ahead (make_policy('distilled')): label the requests of the teacher's and "
        "then the learner's replications with every candidate's rollout value (by default its mean makespan "
        "over 8 timing-perturbed continuations), fit the scorer to those values, score it on dev seeds, repeat; "
        "then fit fresh scorers to all the labels and ship their ensemble (the refit). "
        "Writes model.pt (weights only), config.json, rounds.csv, learning_curve.png, checkpoint.pt and data/ "
        "into --out. The defaults reproduce the shipped model "
        "(baselines/distilled/README.md). Needs torch: pip install \"warehouse-marl[rl]\".",
    )
    add_run_folder(td)
    td.add_argument("--scenario", default="S1A2,S2A3,S2A4",
                    help="comma-separated scenarios trained on together, one model for all (default: S1A2,S2A3,S2A4)")
    td.add_argument("--rounds", type=_positive_int, default=12,
                    help="DAgger rounds: round 0 labels the rollout's replications, later ones the learner's "
                    "(default: 12)")
    td.add_argument("--seeds-per-round", type=_positive_int, default=300,
                    help="training seeds labelled per scenario per round (default: 300)")
    td.add_argument("--beta", type=float, default=0.0,
                    help="probability of dispatching the teacher's choice in rounds after the first, in [0, 1] "
                    "(default: 0)")
    td.add_argument("--epochs", type=_positive_int, default=8,
                    help="passes over all labels so far, per round (default: 8)")
    td.add_argument("--hidden", type=_positive_int, default=128, help="width of the scorer's layers (default: 128)")
    td.add_argument("--learning-rate", type=float, default=1e-3, help="Adam step size, > 0 (default: 0.001)")
    td.add_argument("--temperature", type=float, default=2.0,
                    help="makespan steps per logit of the soft targets, > 0 (default: 2)")
    td.add_argument("--loss", choices=("soft", "regression"), default="regression",
                    help="soft: cross-entropy to a softmax of the rollout's per-candidate values; regression: "
                    "squared error to the candidates' centred values (default: regression)")
    td.add_argument("--teacher-jitter", type=_non_negative_int, default=2,
                    help="0: each candidate's label is its exact STD continuation; J > 0: its mean over "
                    "--teacher-samples continuations with every AMR held 0 to J steps at the request's time "
                    "(Rollout(jitter=J); default: 2)")
    td.add_argument("--teacher-samples", type=_positive_int, default=None,
                    help="continuations per candidate with --teacher-jitter (default: 8, or 1 with --teacher-jitter 0)")
    td.add_argument("--eval-seeds", type=_positive_int, default=30,
                    help="dev seeds per scenario for the learning curve and the best round (default: 30)")
    td.add_argument("--refit-members", type=_non_negative_int, default=4,
                    help="after the last round, fit this many fresh scorers to all the labels and ship their "
                    "ensemble (0: ship the best round; default: 4)")
    td.add_argument("--refit-epochs", type=_positive_int, default=12,
                    help="passes over all the labels per refit member, one-cycle step size (default: 12)")
    td.add_argument("--refit-clip", type=float, default=30.0,
                    help="the refit's targets clip each candidate's value at the best plus this many makespan "
                    "steps, > 0 (default: 30)")
    add_workers(td, "processes labelling and evaluating; labelling scales with cores (with --backend ray: not "
                "used)", default=2, metavar=None)
    add_backend_arguments(td, "the labelling and scoring jobs", "job of ten seeds")
    td.add_argument("--threads", type=_positive_int, default=1, help="torch CPU threads for the fit (default: 1)")
    td.add_argument("--seed", type=_seed, default=0, help="seed of the network, batches and DAgger draws (default: 0)")
    td.add_argument("--resume", action="store_true",
                    help="continue the run in --out from its checkpoint (a run whose rounds are done: its refit only)")
    add_progress(td, "no progress bar on stderr")
    td.set_defaults(handler=_cmd_train_dispatcher)


def _cmd_train_dispatcher(args: argparse.Namespace) -> int:
    # torch: imported when the subcommand runs, not with the parser.
    from warehouse_marl.cli.train import _command_line
    from warehouse_marl.evaluation.backends import BackendError, RayPool, ReplicationFailed
    from warehouse_marl.policies.lookahead import Rollout
    from warehouse_marl.rl.distill import train_dispatcher
    from warehouse_marl.rl.distill_config import DistillConfig

    workers = args.workers
    if args.backend == "ray":
        args.workers = 1  # --workers is the process pool's; its default of 2 is not an error with Ray
    backend = backend_from_args(args)
    scenarios = resolve_scenarios(args.scenario, lifelong=False)
    samples = args.teacher_samples if args.teacher_samples is not None else (8 if args.teacher_jitter else 1)
    try:
        config = DistillConfig(scenarios=tuple(scenarios), rounds=args.rounds, seeds_per_round=args.seeds_per_round,
                               beta=args.beta, epochs=args.epochs, hidden=args.hidden,
                               learning_rate=args.learning_rate, temperature=args.temperature, loss=args.loss,
                               teacher_jitter=args.teacher_jitter, teacher_samples=samples,
                               eval_seeds=args.eval_seeds, refit_members=args.refit_members,
                               refit_epochs=args.refit_epochs, refit_clip=args.refit_clip, workers=workers,
                               threads=args.threads,
                               seed=args.seed)
        teacher = Rollout(jitter=config.teacher_jitter, samples=config.teacher_samples)
        pool = None if backend is None else RayPool(backend, "train-dispatcher jobs")
        with backend_session(backend):
            meta = train_dispatcher(config, args.out, teacher, resume=args.resume, progress=not args.no_progress,
                                    command=_command_line(), pool=pool)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    except (BackendError, ReplicationFailed) as exc:
        print(f"{PROG} train-dispatcher: error: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    cost = meta["training_cost"]
    shipped = f"Best round {meta['best_round']}" if meta["refit"] is None else meta["shipped"].capitalize()
    print(f"Trained {config.rounds} rounds on {', '.join(scenarios)} in {cost['wall_s'] / 60:.1f} min "
          f"({cost['workers']} workers): {cost['rollout_labels']} rollout labels, {cost['forks']} forks. {shipped}: "
          f"dev makespan / STD {meta['dev_eval']['mean']:.4f} {meta['dev_eval']['makespan_ratio_to_std']}. "
          f"Wrote {args.out}/model.pt, config.json, learning_curve.png.")
    return EXIT_OK
