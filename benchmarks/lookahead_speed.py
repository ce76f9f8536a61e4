"""Look-ahead costs: a fork, a rollout decision, a plan solve (dev seeds, one process, CPU time).

Per scenario (S1A2, S2A3, S2A4), on the first ``--seeds`` dev seeds:

1. **fork**: ``Simulation.fork()`` and ``DispatchRequest.fork()`` at the request
   nearest t = 100 under STD (mean over 2,000 forks), and building a request;
2. **rollout**: CPU ms per ``rollout`` decision over whole replications (median, max);
3. **plan**: solver seconds per mission at t = 0 (the full 20-task mission; the
   re-solves that follow are smaller), median and max, and the solves per replication.

Usage::

    python benchmarks/lookahead_speed.py             # 5 seeds per scenario
    python benchmarks/lookahead_speed.py --seeds 20
    python benchmarks/lookahead_speed.py --quick     # smoke test: 1 seed, no plan
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Sequence

SCENARIOS = ("S1A2-v0", "S2A3-v0", "S2A4-v0")


def fork_costs(scenario, seed: int, repeats: int = 2000) -> dict[str, float]:
    """Microseconds per ``Simulation.fork``, ``DispatchRequest.fork`` and request build, mid-replication."""
    from warehouse_marl.policies import ShortestTravelDistance

    sim, std = scenario.simulation(seed), ShortestTravelDistance()
    while sim.request is not None and sim.time < 100:
        sim.dispatch(std(sim.request))
    request = sim.request
    out = {"at_time": sim.time}
    for key, fn in (("sim_fork_us", sim.fork), ("request_fork_us", request.fork),
                    ("request_build_us", lambda: sim._make_request(sim.time))):
        start = time.perf_counter()
        for _ in range(repeats):
            fn()
        out[key] = (time.perf_counter() - start) / repeats * 1e6
    return out


class _Timed:
    """Wraps a policy; records the CPU seconds of each decision."""

    def __init__(self, policy):
        self.policy, self.seconds = policy, []

    def reset(self, rng) -> None:
        self.policy.reset(rng)

    def __call__(self, request):
        start = time.process_time()
        choice = self.policy(request)
        self.seconds.append(time.process_time() - start)
        return choice


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="dev seeds per scenario (default: 5)")
    parser.add_argument("--quick", action="store_true", help="smoke test: 1 seed, fork and rollout only")
    args = parser.parse_args(argv)
    from warehouse_marl.core.mission import mission_at
    from warehouse_marl.core.mission_solver import solve
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.evaluation import seeds_for
    from warehouse_marl.policies import make_policy

    n = 1 if args.quick else args.seeds
    print(f"{'scenario':9} {'fork us':>8} {'req.fork us':>11} {'request us':>10} "
          f"{'rollout ms/dec med':>18} {'max':>7} {'forks/dec':>9} {'plan s/solve med':>16} {'max':>6}")
    for sid in SCENARIOS:
        scenario = get_scenario(sid)
        seeds = seeds_for(sid, "dev", n)
        forks = [fork_costs(scenario, s) for s in seeds]
        timed, decisions, made = _Timed(make_policy("rollout")), 0, 0
        for s in seeds:
            scenario.run(timed, s)
            decisions += timed.policy.decisions
            made += timed.policy.forks
        ms = [x * 1e3 for x in timed.seconds]
        plan = "-"
        if not args.quick:
            solves = []
            for s in seeds:
                mission, _, _ = mission_at(scenario.simulation(s).request)
                solves.append(solve(mission).seconds)
            plan = f"{statistics.median(solves):16.2f} {max(solves):6.2f}"
        print(f"{sid:9} {statistics.mean(f['sim_fork_us'] for f in forks):8.1f} "
              f"{statistics.mean(f['request_fork_us'] for f in forks):11.1f} "
              f"{statistics.mean(f['request_build_us'] for f in forks):10.1f} "
              f"{statistics.median(ms):18.1f} {max(ms):7.1f} {made / max(decisions, 1):9.1f} {plan}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
