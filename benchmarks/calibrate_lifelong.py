"""Calibration of the lifelong scenarios' Poisson rates: STD's mean utilisation at a target.

For each Poisson scenario of the lifelong track (``core/scenarios.py``: ``LIFELONG_RATES``) this finds, by
bisection on the arrival rate, the rate at which STD's mean utilisation (``metrics.lifelong.utilisation``, the
share of AMR-time in the measured window spent on a task) over the scenario's first ``dev`` seeds (never the
official ones) is the target in the scenario's name: P70 0.70, P85 0.85, P95 0.95. Every other field of the
scenario (fleet, horizon, warm-up, breakdowns) is kept, and the same seeds are used at every rate, so the
utilisation moves with the rate alone. The rates, rounded to 4 significant digits, are then run once more and
printed with the utilisation they achieve; they are pasted into ``LIFELONG_RATES`` by hand.

STD runs by ``Simulation(...).run_std()``: on the compiled engine where it supports lifelong configs, else on
the Python engine (W500 is slow there: about half a minute a replication, hence fewer seeds).

Usage: ``python benchmarks/calibrate_lifelong.py [--only S2A4-P85 ...] [--seeds N] [--w500-seeds N]
[--start RATE] [--tolerance U]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from warehouse_marl.core.config import TaskStream
from warehouse_marl.core.scenarios import LIFELONG_RATES, get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.core.sim import Simulation

TARGETS = {"P70": 0.70, "P85": 0.85, "P95": 0.95}


def target_of(name: str) -> float:
    """The target utilisation in a scenario's name (``"S2A8-P85B"`` -> 0.85)."""
    tag = name.split("-")[1][:3]
    return TARGETS[tag]


def mean_utilisation(name: str, rate: float, seeds: tuple[int, ...]) -> float:
    """STD's mean utilisation on the scenario ``name`` with its arrival rate set to ``rate``."""
    scenario = get_scenario(name)
    config = scenario.config.replace(stream=TaskStream("poisson", rate=rate))
    wmap = scenario.load_map()
    return float(np.mean([Simulation(wmap, config, seed).run_std().lifelong.utilisation for seed in seeds]))


def round_sig(value: float, digits: int = 4) -> float:
    """``value`` rounded to ``digits`` significant digits."""
    return float(f"{value:.{digits - 1}e}")


def calibrate(name: str, seeds: tuple[int, ...], tolerance: float, max_steps: int = 12,
              start: float | None = None) -> tuple[float, float]:
    """Bisection on the rate until STD's mean utilisation is within ``tolerance`` of the target.

    The first bracket comes from the current rate: utilisation grows about in proportion to the rate below
    saturation, so the proportional guess, widened by 10 % either way (and again until it brackets), holds the
    answer. ``start``: the first rate tried instead of the current one. Returns the rate and its utilisation.
    """
    target = target_of(name)
    rate = LIFELONG_RATES[name] if start is None else start
    util = mean_utilisation(name, rate, seeds)
    print(f"  {name}: rate {rate:.6g} -> utilisation {util:.4f}", flush=True)
    if abs(util - target) <= tolerance:
        return rate, util
    guess = rate * target / min(util, 0.98)
    lo, hi = guess / 1.1, guess * 1.1
    lo_util, hi_util = mean_utilisation(name, lo, seeds), mean_utilisation(name, hi, seeds)
    print(f"  {name}: bracket [{lo:.6g}, {hi:.6g}] -> [{lo_util:.4f}, {hi_util:.4f}]", flush=True)
    while lo_util > target:
        hi, hi_util = lo, lo_util
        lo = lo / 1.2
        lo_util = mean_utilisation(name, lo, seeds)
        print(f"  {name}: lower end {lo:.6g} -> {lo_util:.4f}", flush=True)
    while hi_util < target:
        lo, lo_util = hi, hi_util
        hi = hi * 1.2
        hi_util = mean_utilisation(name, hi, seeds)
        print(f"  {name}: upper end {hi:.6g} -> {hi_util:.4f}", flush=True)
    best = min(((lo, lo_util), (hi, hi_util)), key=lambda pair: abs(pair[1] - target))
    for _ in range(max_steps):
        if abs(best[1] - target) <= tolerance:
            break
        mid = (lo + hi) / 2
        mid_util = mean_utilisation(name, mid, seeds)
        print(f"  {name}: rate {mid:.6g} -> utilisation {mid_util:.4f}", flush=True)
        if mid_util < target:
            lo, lo_util = mid, mid_util
        else:
            hi, hi_util = mid, mid_util
        best = min((best, (mid, mid_util)), key=lambda pair: abs(pair[1] - target))
    return best


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help="scenario names to calibrate (default: all)")
    parser.add_argument("--seeds", type=int, default=10, help="dev seeds per S1/S2 scenario")
    parser.add_argument("--w500-seeds", type=int, default=2, help="dev seeds per W500 scenario")
    parser.add_argument("--start", type=float, default=None, help="first rate tried (default: the current one)")
    parser.add_argument("--tolerance", type=float, default=0.005, help="stop within this of the target utilisation")
    args = parser.parse_args(argv)
    names = args.only or list(LIFELONG_RATES)
    rows = []
    for name in names:
        n = args.w500_seeds if name.startswith("W500") else args.seeds
        seeds = seeds_for(f"{name}-v0", "dev", n)
        start = time.perf_counter()
        rate, _ = calibrate(name, seeds, args.tolerance, start=args.start)
        rounded = round_sig(rate)
        util = mean_utilisation(name, rounded, seeds)
        rows.append((name, target_of(name), n, rounded, util, time.perf_counter() - start))
        print(f"{name}: rate {rounded:.4g} -> utilisation {util:.4f}", flush=True)
    print()
    print(f"{'scenario':<14} {'target':>6} {'dev seeds':>9} {'rate':>8} {'utilisation':>11} {'seconds':>8}")
    for name, target, n, rate, util, seconds in rows:
        print(f"{name:<14} {target:>6.2f} {n:>9} {rate:>8.4g} {util:>11.4f} {seconds:>8.0f}")


if __name__ == "__main__":
    main()
