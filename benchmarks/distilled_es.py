"""Direct policy search on the distilled scorer: does optimising the makespan itself beat imitating the rollout?

The shipped ``distilled`` scorer was trained to imitate the rollout's per-candidate values. This benchmark asks
whether searching its parameters on the true objective instead does better: antithetic evolution strategies
(ES) on the last layer of its head plus a new linear term over its standardised inputs (``hidden + inputs``
parameters, starting from the shipped model, i.e. from zero offsets; from its first member where the shipped
model is an ensemble). The fitness of a parameter vector is the
mean ratio of its makespan to STD's, paired by seed, on a fresh batch of training seeds each generation (never a
dev or official seed). Every ``--report`` generations the current vector is scored on dev seeds 1 to ``--dev``.
Nothing is shipped: the model card (``baselines/distilled/README.md``) quotes the output.

Usage::

    python benchmarks/distilled_es.py                           # S2A4, 40 generations, about 4 minutes on 2 cores
    python benchmarks/distilled_es.py --scenario S1A2 --generations 80 --workers 4
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import seeds_for, training_seeds
from warehouse_marl.envs.candidates import CandidateEncoder
from warehouse_marl.policies.distilled import models_dir
from warehouse_marl.rl.distill_data import ScorerPolicy
from warehouse_marl.rl.scorer_files import load_scorer

_scorer = None  # the shipped scorer and its config, loaded once per worker process
_std: dict[tuple[str, int], int] = {}  # STD's makespan per (scenario, seed), per worker process


def shipped():
    """The shipped scorer (its first member, for an ensemble) and its config."""
    global _scorer
    if _scorer is None:
        scorer, config = load_scorer(models_dir())
        _scorer = scorer.member(0), config
    return _scorer


class OffsetScorerPolicy(ScorerPolicy):
    """The shipped scorer with ``theta`` added: offsets of the head's last layer, then a linear term on the inputs."""

    def __init__(self, theta: np.ndarray):
        scorer, config = shipped()
        super().__init__(scorer, CandidateEncoder(config["candidate_features"]), name="distilled-es")
        self._last = scorer._head2[0, :, 0] + theta[: scorer.hidden]
        self._linear = theta[scorer.hidden :]

    def __call__(self, request) -> int:
        self.decisions += 1
        ids, rows, context = self.encoder.encode(request)
        if len(ids) == 1:
            return int(ids[0])
        z, x = self.scorer.last_hidden(rows, context)
        return int(ids[int(np.argmax(z @ self._last + x @ self._linear))])


def makespan_ratio(job: tuple[np.ndarray, list[tuple[str, int]]]) -> float:
    """Mean makespan ratio to STD of ``theta`` over ``(scenario, seed)`` pairs."""
    theta, pairs = job
    policy = OffsetScorerPolicy(theta)
    ratios = []
    for sid, seed in pairs:
        if (sid, seed) not in _std:
            _std[sid, seed] = get_scenario(sid).simulation(seed).run_std().makespan
        ratios.append(get_scenario(sid).simulation(seed).run(policy).makespan / _std[sid, seed])
    return float(np.mean(ratios))


def main(argv=None) -> None:
    """Run the search and print one line per generation and the dev-seed ratio every ``--report`` generations."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="S2A4", help="scenario id or name (default S2A4)")
    parser.add_argument("--generations", type=int, default=40, help="ES generations (default 40)")
    parser.add_argument("--seeds", type=int, default=40, help="training seeds per generation (default 40)")
    parser.add_argument("--pairs", type=int, default=8, help="antithetic pairs per generation (default 8)")
    parser.add_argument("--sigma", type=float, default=0.05, help="perturbation scale (default 0.05)")
    parser.add_argument("--lr", type=float, default=0.02, help="step size (default 0.02)")
    parser.add_argument("--dev", type=int, default=50, help="dev seeds for the report (default 50)")
    parser.add_argument("--report", type=int, default=10, help="report on dev seeds every N generations")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    args = parser.parse_args(argv)
    sid = get_scenario(args.scenario).id
    scorer = shipped()[0]
    dim = scorer.hidden + scorer.num_inputs
    rng = np.random.default_rng(0)
    theta = np.zeros(dim)
    train = [(sid, int(s)) for s in training_seeds(args.seeds * args.generations, start=5_000_000)]
    dev = [(sid, int(s)) for s in seeds_for(sid, "dev", args.dev)]
    print(f"ES on {sid}: {dim} parameters ({scorer.hidden} last-layer offsets + {scorer.num_inputs} linear), "
          f"{2 * args.pairs} candidates x {args.seeds} training seeds a generation, sigma {args.sigma}, "
          f"lr {args.lr}; fitness = mean makespan / STD's (lower is better)")
    started = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:

        def on_dev(vector: np.ndarray) -> float:
            parts = list(pool.map(makespan_ratio, [(vector, dev[k :: args.workers]) for k in range(args.workers)]))
            sizes = [len(dev[k :: args.workers]) for k in range(args.workers)]
            return float(np.average(parts, weights=sizes))

        print(f"generation 0: dev ratio {on_dev(theta):.4f} (the shipped model)", flush=True)
        for g in range(1, args.generations + 1):
            batch = train[(g - 1) * args.seeds : g * args.seeds]
            eps = rng.standard_normal((args.pairs, dim))
            candidates = [theta + args.sigma * e for e in eps] + [theta - args.sigma * e for e in eps]
            fit = np.array(list(pool.map(makespan_ratio, [(c, batch) for c in candidates])))
            plus, minus = fit[: args.pairs], fit[args.pairs :]
            grad = ((plus - minus)[:, None] * eps).sum(axis=0) / (2 * args.pairs)
            theta = theta - args.lr * grad / (fit.std() + 1e-9)  # a step against the fitness gradient
            line = (f"generation {g}: batch mean {fit.mean():.4f}, best {fit.min():.4f}, "
                    f"|theta| {np.linalg.norm(theta):.3f}, {time.perf_counter() - started:.0f} s")
            if g % args.report == 0 or g == args.generations:
                line += f"; dev ratio {on_dev(theta):.4f}"
            print(line, flush=True)


if __name__ == "__main__":
    main()
