"""Where the rollout's makespan gain comes from, and how much of its label depends on the exact future.

1. **one stage of look-ahead**: the rollout's decisions only at t = 0 (STD after), only after t = 0 (STD at
   t = 0), and everywhere, as mean makespan over STD's on the first ``--seeds`` dev seeds of S1A2 and S2A4.
2. **label structure**: at ``--requests`` requests of S2A4 training seeds (after 0 to 9 STD decisions), every
   candidate's rollout label (the makespan of its one exact STD continuation) against its mean makespan over 8
   perturbed continuations. Two perturbations:
   - *timing*: each AMR is held for 0 to J steps (uniform, each its own) at the request's time, then STD as
     usual (``Rollout(jitter=J, samples=8).candidate_values``): the same rule, a slightly different timing of
     the traffic;
   - *choices*: STD with a uniformly random unassigned task 15% of the time (``NoisySTD``): the continuation's
     rule changes too, so its mean also scores how a candidate fares under worse later choices.
   Printed: the correlation across candidates of the label with the perturbed mean, of two independent
   perturbed means (how repeatable that mean is), and STD's choice minus the best candidate, by the label and
   by a perturbed mean (the best picked on an independent mean, so that picking the best of noisy values does
   not count as a gain).
3. **a rollout that cannot use the exact future**: the rollout, but each candidate scored by its mean over 8
   timing-perturbed continuations (J = 2) instead of its exact one (``Rollout(jitter=2, samples=8)``), on the
   same dev seeds as part 1. What it
   keeps of the rollout's gain does not come from one exact continuation, so a dispatcher without look-ahead
   is not ruled out from it by the chaos of the simulation.

Usage::

    python benchmarks/rollout_sensitivity.py [--seeds 30] [--requests 40]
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


def makespans(rollout, request) -> np.ndarray:
    """Each candidate's makespan by ``rollout.candidate_values`` (a mean with jitter), in the request's task order."""
    values = rollout.candidate_values(request)
    return np.array([values[t][0] for t in request.tasks.ids.tolist()], float)


def choice_mean(root, task: int, seed: int, samples: int = 8) -> float:
    """Mean makespan of ``samples`` continuations of ``task`` under ``NoisySTD(0.15)``."""
    values = []
    for k in range(samples):
        sim = root.fork()
        sim.dispatch(task)
        values.append(sim.run(NoisySTD(0.15, seed * 100 + k)).makespan)
    return float(np.mean(values))


def main() -> None:
    """Print the three parts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30, help="dev seeds per scenario for parts 1 and 3 (default: 30)")
    parser.add_argument("--requests", type=int, default=40, help="requests for part 2 (default: 40)")
    args = parser.parse_args()
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.seeds import seeds_for, training_seeds
    from warehouse_marl.policies.lookahead import Rollout

    print(f"1. mean makespan / STD's, first {args.seeds} dev seeds")
    stages = {"t = 0 only": lambda r: r.time == 0, "after t = 0 only": lambda r: r.time > 0,
              "everywhere": lambda r: True}
    std_means = {}
    for sid in ("S1A2", "S2A4"):
        scenario = get_scenario(sid)
        seeds = seeds_for(sid, "dev", args.seeds)
        std_means[sid] = std = np.mean([scenario.simulation(s).run_std().makespan for s in seeds])
        cells = [f"{name} {np.mean([scenario.run(StagedRollout(use), s).makespan for s in seeds]) / std:.4f}"
                 for name, use in stages.items()]
        print(f"   {sid}: rollout " + ", ".join(cells))

    scenario = get_scenario("S2A4")
    perturbations = {"timing J = 1": 1, "timing J = 2": 2, "timing J = 5": 5, "choices 15%": None}
    stats = {name: {"corr": [], "repeat": [], "regret": []} for name in perturbations}
    regret_label = []
    for seed in training_seeds(args.requests, 900_000):
        sim = scenario.simulation(seed)
        for _ in range(seed % 10):
            sim.dispatch(sim.std_choice())
        request = sim.request
        root = request.fork()
        ids = request.tasks.ids.tolist()
        label = makespans(Rollout(), request)
        nearest = ids.index(root.std_choice())
        regret_label.append(label[nearest] - label.min())
        for name, jitter in perturbations.items():
            if jitter is None:
                first = np.array([choice_mean(root, t, 2 * seed) for t in ids])
                second = np.array([choice_mean(root, t, 2 * seed + 1) for t in ids])
            else:  # two independent means: the jitter draws seeded apart
                first, second = (makespans(Rollout(jitter=jitter, samples=8, seed=k), request) for k in (0, 1))
            stats[name]["corr"].append(np.corrcoef(label, first)[0, 1])
            stats[name]["repeat"].append(np.corrcoef(first, second)[0, 1])
            stats[name]["regret"].append(second[nearest] - second[int(np.argmin(first))])
    print(f"2. S2A4, {args.requests} requests of training seeds, every candidate "
          f"(STD's choice minus the best, by the label: {np.mean(regret_label):.1f} steps)")
    print(f"   {'perturbation':<14} {'corr(label, mean)':>18} {'corr(mean, mean)':>17} {'STD minus best':>15}")
    for name, s in stats.items():
        print(f"   {name:<14} {np.nanmean(s['corr']):>18.2f} {np.nanmean(s['repeat']):>17.2f} "
              f"{np.mean(s['regret']):>12.1f} st")

    print(f"3. mean makespan / STD's, first {args.seeds} dev seeds, each candidate scored by its mean over 8 "
          f"timing-perturbed continuations (J = 2)")
    for sid in ("S1A2", "S2A4"):
        scenario = get_scenario(sid)
        seeds = seeds_for(sid, "dev", args.seeds)
        robust = np.mean([scenario.run(Rollout(jitter=2, samples=8), s).makespan for s in seeds])
        print(f"   {sid}: {robust / std_means[sid]:.4f}")


if __name__ == "__main__":
    main()
