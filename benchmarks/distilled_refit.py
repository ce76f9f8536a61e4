"""Refitting the distilled scorer: fresh fits to all of a run's labels against the model its rounds shipped.

``warehouse-marl train-dispatcher`` warm-starts one scorer round after round (a few passes over the labels so
far each time) and, by default, then *refits*: fresh scorers fitted to every round's labels at once, whose
ensemble ships (:func:`warehouse_marl.rl.distill_fit.refit_member`). This benchmark measures what the refit's
settings do, on a run folder's saved labels (``data/round_<k>.npz``): for each ``--clip`` (the targets' values
clipped that many makespan steps above the request's best; ``none``: not clipped) it fits ``--members`` fresh
scorers (member ``k`` starts from the same initialisation for every clip) for ``--epochs`` passes, and scores
every member alone and each clip's ensemble on dev seeds 1 to ``--dev`` of each of the run's scenarios. Every
``--baseline`` model folder (``model.pt`` + ``config.json``) is scored on the same seeds. The numbers are mean
makespan over STD's on those seeds (lower is better).

Usage::

    python benchmarks/distilled_refit.py --run runs/distilled --baseline /path/to/an/earlier/model
    python benchmarks/distilled_refit.py --run runs/distilled --clip none,30 --members 2 --epochs 12 --dev 100
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main(argv=None) -> None:
    """Fit, score and print one line per model."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", type=Path, required=True, help="a train-dispatcher run folder (its data/ and config.json)")
    parser.add_argument("--clip", default="none,30", help="comma-separated clips in steps, or none (default: none,30)")
    parser.add_argument("--members", type=int, default=2, help="fresh scorers per clip (default: 2)")
    parser.add_argument("--epochs", type=int, default=12, help="passes over the labels per scorer (default: 12)")
    parser.add_argument("--dev", type=int, default=100, help="dev seeds per scenario, from the first (default: 100)")
    parser.add_argument("--baseline", type=Path, action="append", default=[], metavar="FOLDER",
                        help="also score the model in FOLDER (repeatable)")
    parser.add_argument("--workers", type=int, default=2, help="processes fitting and scoring (default: 2)")
    args = parser.parse_args(argv)
    meta_path = args.run / "config.json"
    if not meta_path.is_file():
        parser.error(f"--run {args.run}: no config.json there (a train-dispatcher --out folder)")
    meta = json.loads(meta_path.read_text())
    rounds = len(list((args.run / "data").glob("round_*.npz")))
    if not rounds:
        parser.error(f"--run {args.run}: no data/round_*.npz")
    clips = [float("inf") if c.strip() == "none" else float(c) for c in args.clip.split(",")]

    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.seeds import all_seeds
    from warehouse_marl.rl.distill_config import DistillConfig
    from warehouse_marl.rl.distill_fit import refit_member
    from warehouse_marl.rl.distill_pool import WorkerPool, evaluate_dev
    from warehouse_marl.rl.scorer import stack_members
    from warehouse_marl.rl.scorer_files import load_scorer
    from warehouse_marl.rl.weights import read_weights

    config = DistillConfig.from_dict(meta["config"])
    scenarios = [get_scenario(s) for s in config.scenarios]
    seeds = {sc.id: all_seeds(sc.id, "dev")[: args.dev] for sc in scenarios}
    pool = WorkerPool(args.workers)
    try:
        std = evaluate_dev(pool, scenarios, seeds, None)

        def ratios(state, features=config.features) -> dict[str, float]:
            mine = evaluate_dev(pool, scenarios, seeds, state, features=features)
            return {sid: float(np.mean([r["makespan"] for r in mine[sid]]) / np.mean([r["makespan"] for r in std[sid]]))
                    for sid in mine}

        print(f"{rounds} rounds of labels in {args.run}; mean makespan / STD's on dev seeds 1-{args.dev}")
        print(f"{'model':32s} " + " ".join(f"{sid:>8s}" for sid in seeds) + "     mean")

        def line(name: str, r: dict[str, float]) -> None:
            print(f"{name:32s} " + " ".join(f"{r[sid]:8.4f}" for sid in seeds) + f" {np.mean(list(r.values())):8.4f}",
                  flush=True)

        for folder in args.baseline:
            scorer, model_config = load_scorer(folder)  # checks the folder
            state = {k: v.numpy() for k, v in read_weights(folder / "model.pt").items()}
            line(f"{folder.name} ({scorer.members} network{'s' if scorer.members > 1 else ''})",
                 ratios(state, model_config["candidate_features"]))
        for clip in clips:
            settings = {**config.to_dict(), "refit_epochs": args.epochs, "refit_clip": clip}
            states = pool.map(refit_member, [(str(args.run), rounds, settings, k) for k in range(args.members)])
            label = "none" if clip == float("inf") else f"{clip:g}"
            for k, state in enumerate(states):
                line(f"clip {label}, member {k}", ratios(state))
            line(f"clip {label}, ensemble of {args.members}", ratios(stack_members(states)))
    finally:
        pool.close()


if __name__ == "__main__":
    main()
