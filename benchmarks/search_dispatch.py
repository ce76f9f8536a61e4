"""The ``search`` dispatcher on dev seeds: the share of STD's excess over the traffic-free bound it removes, and
its CPU milliseconds per decision, beside ``rollout``'s.

For the first ``--seeds`` dev seeds of each paper scenario: the seed's traffic-free optimum (its bound,
:func:`warehouse_marl.core.mission_solver.solve`), STD's makespan, and each dispatcher's makespan with the CPU
time (process time) of each of its decisions. Printed per scenario and dispatcher: the mean makespan, the gap
from STD's mean to the bound's mean closed, and the median and p99 of the milliseconds per decision. The dev
seeds are never the official ones, so ``search``'s settings are chosen here: ``--tune`` adds its variants
(other flow weights and budgets).

Usage::

    python benchmarks/search_dispatch.py                 # 8 dev seeds a scenario: rollout and search
    python benchmarks/search_dispatch.py --tune --scenario S2A4-v0
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from tqdm import tqdm

from warehouse_marl.core.mission import mission_at
from warehouse_marl.core.mission_solver import solve
from warehouse_marl.core.replication import run_policy
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation import seeds_for
from warehouse_marl.policies import make_policy
from warehouse_marl.policies.search import SearchDispatch

TUNE = {
    "search flow 0.0005": {"flow_weight": 0.0005},
    "search flow 0.0025": {"flow_weight": 0.0025},
    "search flow 0.01": {"flow_weight": 0.01},
    "search flow 0.03": {"flow_weight": 0.03},
    "search flow 0.1": {"flow_weight": 0.1},
    "search x2 budget": {"opening_ms": 240.0, "budget_ms": 30.0},
}
"""``--tune``'s variants of ``search``: keyword arguments of :class:`SearchDispatch` (the rest default)."""


class Timed:
    """A policy whose every decision's CPU time is recorded (in ``seconds``)."""

    def __init__(self, policy):
        self.policy, self.seconds = policy, []

    def reset(self, rng) -> None:
        getattr(self.policy, "reset", lambda rng: None)(rng)

    def __call__(self, request):
        start = time.process_time()
        choice = self.policy(request)
        self.seconds.append(time.process_time() - start)
        return choice


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8, help="dev seeds per scenario (default 8)")
    parser.add_argument("--scenario", default="S1A2-v0,S2A3-v0,S2A4-v0", help="paper scenarios (default all three)")
    parser.add_argument("--tune", action="store_true", help="also run search's variants (TUNE)")
    args = parser.parse_args()
    makers = {"rollout": lambda: make_policy("rollout"), "search": SearchDispatch}
    if args.tune:
        makers.update({name: (lambda kw=kw: SearchDispatch(**kw)) for name, kw in TUNE.items()})
    for sid in args.scenario.split(","):
        scenario = get_scenario(sid)
        seeds = seeds_for(sid, "dev", args.seeds)
        bounds = [solve(mission_at(scenario.simulation(s).request)[0], time_limit=60).bound for s in seeds]
        bound = float(np.mean(bounds))
        std = float(np.mean([scenario.simulation(s).run_std().makespan for s in seeds]))
        print(f"{sid}: {len(seeds)} dev seeds, STD {std:.2f}, traffic-free bound {bound:.2f}")
        print(f"  {'dispatcher':<20} {'makespan':>9} {'gap closed':>11} {'ms median':>10} {'ms p99':>8}")
        for name, make in makers.items():
            makespans, seconds = [], []
            for seed in tqdm(seeds, desc=f"{sid} {name}", leave=False):
                policy = Timed(make())
                makespans.append(run_policy(scenario.simulation(seed), policy).makespan)
                seconds += policy.seconds
            mean, ms = float(np.mean(makespans)), 1000 * np.asarray(seconds)
            print(f"  {name:<20} {mean:>9.2f} {100 * (std - mean) / (std - bound):>10.1f}% "
                  f"{np.median(ms):>10.2f} {np.percentile(ms, 99):>8.1f}", flush=True)


if __name__ == "__main__":
    main()
