"""CPU ms per ``distilled`` decision (features + network), next to ``std`` and ``rollout``, on dev seeds.

One process, one torch thread (the decision itself is numpy), whole replications: per scenario (S1A2, S2A3,
S2A4), the median and max CPU time of a decision over every request of the first ``--seeds`` dev seeds, and
the share of it spent on the features (:class:`CandidateEncoder`). A decision should cost under 5 ms.

Usage::

    python benchmarks/distilled_speed.py             # 5 seeds per scenario
    python benchmarks/distilled_speed.py --seeds 20
    python benchmarks/distilled_speed.py --quick     # smoke test: 1 seed
"""

from __future__ import annotations

import argparse
import statistics
import time

SCENARIOS = ("S1A2-v0", "S2A3-v0", "S2A4-v0")


class Timed:
    """A policy wrapper that records the CPU time of every decision (ms)."""

    def __init__(self, policy):
        self.policy, self.ms = policy, []

    def reset(self, rng):
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset(rng)

    def __call__(self, request):
        start = time.process_time()
        choice = self.policy(request)
        self.ms.append((time.process_time() - start) * 1000)
        return choice


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="dev seeds per scenario (default: 5)")
    parser.add_argument("--quick", action="store_true", help="1 seed per scenario")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.seeds import seeds_for
    from warehouse_marl.policies import make_policy

    n = 1 if args.quick else args.seeds
    print(f"CPU ms per decision, {n} dev seed(s) per scenario, one process")
    print(f"{'scenario':10s} {'policy':10s} {'decisions':>9s} {'median ms':>10s} {'max ms':>8s}")
    for sid in SCENARIOS:
        scenario = get_scenario(sid)
        seeds = seeds_for(sid, "dev", n)
        features_ms = []
        for name in ("std", "distilled", "rollout"):
            timed = Timed(make_policy(name))
            encoder = getattr(timed.policy, "encoder", None)  # the distilled model's own features
            for seed in seeds:
                sim = scenario.simulation(seed)
                timed.reset(None)
                while sim.request is not None:
                    request = sim.request
                    if name == "distilled":
                        start = time.process_time()
                        encoder.encode(request)
                        features_ms.append((time.process_time() - start) * 1000)
                    sim.dispatch(timed(request))
            print(f"{sid:10s} {name:10s} {len(timed.ms):9d} {statistics.median(timed.ms):10.3f} {max(timed.ms):8.3f}")
        print(f"{sid:10s} {'(features)':10s} {len(features_ms):9d} {statistics.median(features_ms):10.3f} "
              f"{max(features_ms):8.3f}")


if __name__ == "__main__":
    main()
