"""The best-known search on dev seeds: how much of STD's excess over the traffic-free bound it removes, per budget.

For the first ``--seeds`` dev seeds of each paper scenario: the traffic-free optimum (the seed's bound,
:func:`warehouse_marl.core.mission_solver.solve`), STD's makespan, each start dispatcher's
(:data:`~warehouse_marl.evaluation.best_known.START_POLICIES`, with the CPU seconds it took), and
:func:`~warehouse_marl.evaluation.best_known.search_seed` at each ``--budgets`` (CPU seconds per seed, the
starts included). Printed per scenario: the mean makespan, the share of the gap from STD's mean to the bound's
mean closed, and the seeds at their bound. The dev seeds are never the official ones, so the budget and the
annealing's settings can be chosen here.

Usage::

    python benchmarks/best_known_search.py                        # 6 seeds a scenario, budgets 5, 10, 20 s
    python benchmarks/best_known_search.py --seeds 2 --budgets 3  # a quick look
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from warehouse_marl.core.mission import mission_at
from warehouse_marl.core.mission_solver import solve
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation import seeds_for
from warehouse_marl.evaluation.best_known import START_POLICIES, recorded_sequence, replay, search_seed, start_policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6, help="dev seeds per scenario (default 6)")
    parser.add_argument("--budgets", default="5,10,20", help="comma-separated CPU seconds per seed (default 5,10,20)")
    parser.add_argument("--scenario", default="S1A2-v0,S2A3-v0,S2A4-v0", help="paper scenarios (default all three)")
    args = parser.parse_args()
    budgets = [float(b) for b in args.budgets.split(",")]
    for sid in args.scenario.split(","):
        scenario = get_scenario(sid)
        names = ["std", *START_POLICIES[1:], *(f"search {b:g} s" for b in budgets)]
        makespans = {name: [] for name in names}
        seconds = {name: [] for name in START_POLICIES}
        bounds = []
        for seed in seeds_for(sid, "dev", args.seeds):
            bounds.append(solve(mission_at(scenario.simulation(seed).request)[0], time_limit=60).bound)
            makespans["std"].append(scenario.simulation(seed).run_std().makespan)
            starts = []
            for name in START_POLICIES:
                t = time.process_time()
                starts.append(recorded_sequence(scenario, seed, start_policy(name)))
                seconds[name].append(time.process_time() - t)
                if name != "std":
                    makespans[name].append(replay(scenario, seed, starts[-1])[0].makespan)
            for b in budgets:
                row = search_seed(scenario, seed, b, bound=bounds[-1])
                makespans[f"search {b:g} s"].append(row["makespan"])
        bound, std = float(np.mean(bounds)), float(np.mean(makespans["std"]))
        print(f"{sid}: {args.seeds} dev seeds, STD {std:.2f}, traffic-free bound {bound:.2f}")
        print(f"  {'dispatcher':<22} {'makespan':>9} {'gap closed':>11} {'at bound':>9} {'CPU s/seed':>11}")
        for name in names:
            mean = float(np.mean(makespans[name]))
            at_bound = sum(m == b for m, b in zip(makespans[name], bounds))
            cpu = f"{np.mean(seconds[name]):.2f}" if name in seconds else (name.split()[1] if " " in name else "-")
            print(f"  {name:<22} {mean:>9.2f} {100 * (std - mean) / (std - bound):>10.1f}% "
                  f"{at_bound:>4}/{len(bounds):<4} {cpu:>11}")


if __name__ == "__main__":
    main()
