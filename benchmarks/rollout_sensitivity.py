"""Where the rollout's makespan gain comes from, and how much of its label a no-look-ahead scorer could learn.

1. **one stage of look-ahead**: the rollout's decisions only at t = 0 (STD after), only after t = 0 (STD at
   t = 0), and everywhere, as mean makespan over STD's on the first ``--seeds`` dev seeds of S1A2 and S2A4.
   If look-ahead at any one stage gains nearly as much as everywhere, the gain is mostly the search itself:
   the best of some 20 continuations of a deterministic, traffic-sensitive simulation.
2. **label noise**: at the t = 0 request of ``--requests`` training-seed replications of S2A4, every candidate's
   rollout value (makespan of the STD continuation, the rollout's label) against its mean makespan over 8
   perturbed continuations (STD with a random task 15% of the time): the correlation across candidates and
   the spread of each. A low correlation means the label is mostly specific to the one exact continuation,
   which nothing observable at decision time predicts.

Usage::

    python benchmarks/rollout_sensitivity.py [--seeds 30] [--requests 12]
"""

from __future__ import annotations

import argparse

import numpy as np


class StagedRollout:
    """The rollout's choice where ``use(request)`` holds, STD's elsewhere."""

    def __init__(self, use):
        from warehouse_marl.policies import make_policy

        self.rollout, self.use = make_policy("rollout"), use

    def __call__(self, request):
        from warehouse_marl.core import std_task

        return self.rollout(request) if self.use(request) else std_task(request)


class NoisySTD:
    """STD, except a uniformly random unassigned task with probability ``eps`` (its own generator)."""

    def __init__(self, eps: float, seed: int):
        self.eps, self.rng = eps, np.random.default_rng(seed)

    def __call__(self, request):
        from warehouse_marl.core import std_task

        if self.rng.random() < self.eps:
            return int(self.rng.choice(request.tasks.ids))
        return std_task(request)


def main() -> None:
    """Print both tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30, help="dev seeds per scenario for part 1 (default: 30)")
    parser.add_argument("--requests", type=int, default=12, help="t = 0 requests for part 2 (default: 12)")
    args = parser.parse_args()
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.seeds import seeds_for, training_seeds

    print(f"1. mean makespan / STD's, first {args.seeds} dev seeds")
    stages = {"t = 0 only": lambda r: r.time == 0, "after t = 0 only": lambda r: r.time > 0,
              "everywhere": lambda r: True}
    for sid in ("S1A2", "S2A4"):
        scenario = get_scenario(sid)
        seeds = seeds_for(sid, "dev", args.seeds)
        std = np.mean([scenario.simulation(s).run_std().makespan for s in seeds])
        cells = [f"{name} {np.mean([scenario.run(StagedRollout(use), s).makespan for s in seeds]) / std:.4f}"
                 for name, use in stages.items()]
        print(f"   {sid}: rollout " + ", ".join(cells))

    scenario = get_scenario("S2A4")
    corr, spread_label, spread_mean, regret_label, regret_mean = [], [], [], [], []
    for seed in training_seeds(args.requests, 900_000):
        request = scenario.simulation(seed).request
        root, ids = request.fork(), request.tasks.ids.tolist()
        label, smooth = [], []
        for task in ids:
            sim = root.fork()
            sim.dispatch(task)
            label.append(sim.run_std().makespan)
            values = []
            for k in range(8):
                sim = root.fork()
                sim.dispatch(task)
                values.append(sim.run(NoisySTD(0.15, k)).makespan)
            smooth.append(np.mean(values))
        label, smooth = np.array(label, float), np.array(smooth)
        nearest = int(np.argmin(request.distances_to_pickups()))
        corr.append(np.corrcoef(label, smooth)[0, 1])
        spread_label.append(label.std())
        spread_mean.append(smooth.std())
        regret_label.append(label[nearest] - label.min())
        regret_mean.append(smooth[nearest] - smooth.min())
    print(f"2. S2A4, t = 0 requests of {args.requests} training seeds, every candidate:")
    print(f"   correlation of the rollout label with the perturbed mean: {np.mean(corr):.2f}")
    print(f"   std across candidates: label {np.mean(spread_label):.1f} steps, perturbed mean "
          f"{np.mean(spread_mean):.1f} steps")
    print(f"   STD's choice minus the best: label {np.mean(regret_label):.1f} steps, perturbed mean "
          f"{np.mean(regret_mean):.1f} steps")


if __name__ == "__main__":
    main()
