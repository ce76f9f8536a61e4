"""Lifelong replications' speed: S2 with 4 AMRs on both engines, and W500 with 50 AMRs on the compiled one.

(a) STD (``run_std``) on S2 with 4 AMRs, Poisson arrivals at rate 0.047 (STD's utilisation about 0.85), horizon
5000, warm-up 500: replications per second on one core, the compiled engine against the Python engine, on the
dev seeds of ``S2A4-P85-v0`` (cycled past 100), in one worker process pinned to one core (every replication's metrics must agree
between the engines on the seeds both ran, or the benchmark fails).

(b) STD on the example map W500 with 50 AMRs, Poisson arrivals, horizon 5000, warm-up 500, ``max_visible=100``:
the arrival rate at which STD's utilisation is about 0.85, found by bisection on a few dev seeds of
``W500A50-P85-v0`` (or given with ``--rate``), then one replication at that rate in a fresh process: its wall
time (building the simulation and running it; the map and its route table loaded before the clock starts, and
timed apart) and the process's peak memory (``ru_maxrss``), on the compiled engine.

Usage::

    python benchmarks/lifelong_speed.py                  # 200 compiled / 20 Python replications, bisection on 3 seeds
    python benchmarks/lifelong_speed.py --rate 0.2       # skip the bisection
    python benchmarks/lifelong_speed.py --quick          # smoke test: 5 / 2 replications, --rate given or 0.2
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Sequence

S2_RATE = 0.047
TARGET_UTILISATION = 0.85
TOLERANCE = 0.005  # the bisection stops within this of the target
HORIZON, WARMUP = 5000, 500


def s2_config(rate: float = S2_RATE):
    """S2, 4 AMRs, v0 traffic, Poisson arrivals at ``rate``, horizon 5000, warm-up 500."""
    from warehouse_marl.core.config import SimConfig, TaskStream
    from warehouse_marl.core.scenarios import V0_TRAFFIC

    return SimConfig(num_amrs=4, traffic=V0_TRAFFIC, stream=TaskStream("poisson", rate=rate), horizon=HORIZON,
                     warmup=WARMUP)


def w500_config(rate: float):
    """W500, 50 AMRs, v0 traffic, Poisson arrivals at ``rate``, horizon 5000, warm-up 500, ``max_visible=100``."""
    from warehouse_marl.core.config import SimConfig, TaskStream
    from warehouse_marl.core.scenarios import V0_TRAFFIC

    return SimConfig(num_amrs=50, traffic=V0_TRAFFIC, stream=TaskStream("poisson", rate=rate), horizon=HORIZON,
                     warmup=WARMUP, max_visible=100)


def _pin() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def _set_engine(jit: bool) -> None:
    os.environ["WAREHOUSE_MARL_JIT"] = "1" if jit else "0"


def s2_worker(compiled: int, python: int) -> dict:
    """Part (a) in this process (pinned to one core): seconds and summaries per engine."""
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.seeds import seeds_for
    from warehouse_marl.core.sim import Simulation

    _pin()
    wmap, config = get_scenario("S2A4").load_map(), s2_config()
    dev = seeds_for("S2A4-P85-v0", "dev")
    seeds = [dev[i % len(dev)] for i in range(max(compiled, python))]  # cycled past the set's 100
    out = {}
    for name, jit, count in (("compiled", True, compiled), ("python", False, python)):
        _set_engine(jit)
        Simulation(wmap, config, 10_000).run_std()  # the route table and the kernel loaded before the clock
        start = time.perf_counter()
        metrics = [Simulation(wmap, config, seed).run_std() for seed in seeds[:count]]
        out[name] = {"seconds": time.perf_counter() - start, "count": count,
                     "summaries": [repr(m.summary()) for m in metrics],
                     "utilisation": sum(m.lifelong.utilisation for m in metrics) / count,
                     "flow_mean": sum(m.lifelong.flow_mean for m in metrics) / count}
    return out


def w500_utilisation(rate: float, seeds: Sequence[int]) -> float:
    """STD's mean utilisation on W500 with 50 AMRs at ``rate`` over ``seeds`` (compiled engine)."""
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.sim import Simulation

    wmap, config = get_scenario("W500A50").load_map(), w500_config(rate)
    return sum(Simulation(wmap, config, seed).run_std().lifelong.utilisation for seed in seeds) / len(seeds)


def w500_worker(rate: float, seed: int) -> dict:
    """Part (b) in this (fresh) process: one replication's wall time and the peak memory."""
    import resource

    from warehouse_marl.core.kernel import compiled_kernel
    from warehouse_marl.core.routing import route_table
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.sim import Simulation

    _set_engine(True)
    start = time.perf_counter()
    wmap = get_scenario("W500A50").load_map()
    route_table(wmap)
    compiled_kernel()
    setup = time.perf_counter() - start
    start = time.perf_counter()
    sim = Simulation(wmap, w500_config(rate), seed)
    metrics = sim.run_std()
    seconds = time.perf_counter() - start
    return {"setup_s": setup, "seconds": seconds, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "tasks": len(sim.tasks), "utilisation": metrics.lifelong.utilisation,
            "flow_mean": metrics.lifelong.flow_mean, "throughput": metrics.lifelong.throughput,
            "backlog": metrics.lifelong.backlog}


def _subprocess(*args: str) -> dict:
    proc = subprocess.run([sys.executable, __file__, *args], check=False, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"a benchmark worker failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def find_rate(seeds: Sequence[int], lo: float, hi: float, steps: int) -> tuple[float, float, list]:
    """Bisection (on a log scale) for the rate at which STD's utilisation on W500 is :data:`TARGET_UTILISATION`;
    ``(rate, utilisation, trials)``. Each trial runs in a fresh subprocess."""
    trials = []
    best = None
    for _ in range(steps):
        rate = round(math.sqrt(lo * hi), 4)
        used = _subprocess("--utilisation", str(rate), *map(str, seeds))["utilisation"]
        trials.append((rate, used))
        print(f"  W500 rate {rate:.4f}: utilisation {used:.3f}", file=sys.stderr, flush=True)
        if best is None or abs(used - TARGET_UTILISATION) < abs(best[1] - TARGET_UTILISATION):
            best = (rate, used)
        if abs(used - TARGET_UTILISATION) < TOLERANCE:
            break
        lo, hi = (rate, hi) if used < TARGET_UTILISATION else (lo, rate)
    return best[0], best[1], trials


def print_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    """A plain-text table, the first column left-aligned."""
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    for row in (header, tuple("-" * w for w in widths), *rows):
        print("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))))


def main(argv: Sequence[str] | None = None) -> int:
    """Run both parts and print their table."""
    parser = argparse.ArgumentParser(prog="lifelong_speed.py", description=__doc__.splitlines()[0])
    parser.add_argument("--compiled", type=int, default=200, metavar="N",
                        help="S2 replications on the compiled engine (dev seeds; default: 200)")
    parser.add_argument("--python", type=int, default=20, metavar="N",
                        help="S2 replications on the Python engine (the first of the same seeds; default: 20)")
    parser.add_argument("--rate", type=float, default=None,
                        help="W500 arrival rate per step (default: found by bisection for utilisation 0.85)")
    parser.add_argument("--seeds", type=int, default=3, metavar="N",
                        help="W500 dev seeds of the bisection (default: 3); the timed replication runs the next one")
    parser.add_argument("--quick", action="store_true", help="smoke test: 5 / 2 S2 replications, no bisection")
    parser.add_argument("--s2-worker", nargs=2, type=int, help=argparse.SUPPRESS)
    parser.add_argument("--utilisation", nargs="+", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--w500-worker", nargs=2, type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.s2_worker:
        print(json.dumps(s2_worker(*args.s2_worker)))
        return 0
    if args.utilisation:
        rate, *seeds = args.utilisation
        print(json.dumps({"utilisation": w500_utilisation(rate, [int(s) for s in seeds])}))
        return 0
    if args.w500_worker:
        print(json.dumps(w500_worker(args.w500_worker[0], int(args.w500_worker[1]))))
        return 0

    from warehouse_marl.core.seeds import seeds_for

    compiled, python = (5, 2) if args.quick else (args.compiled, args.python)
    a = _subprocess("--s2-worker", str(compiled), str(python))
    shared = min(compiled, python)
    if a["compiled"]["summaries"][:shared] != a["python"]["summaries"][:shared]:
        raise AssertionError("S2: the compiled and the Python engine disagree on a replication")
    dev = seeds_for("W500A50-P85-v0", "dev", args.seeds + 1)
    rate, trials = args.rate, []
    if rate is None and args.quick:
        rate = 0.2
    if rate is None:
        rate, used, trials = find_rate(dev[: args.seeds], 0.02, 0.5, 10)
        print(f"W500 rate for STD utilisation {TARGET_UTILISATION}: {rate:.4f} (utilisation {used:.3f} on "
              f"{args.seeds} dev seeds; trials: "
              + ", ".join(f"{r:.4f} -> {u:.3f}" for r, u in trials) + ")")
    b = _subprocess("--w500-worker", str(rate), str(dev[-1]))

    print(f"Lifelong STD (run_std), v0 rules, horizon {HORIZON}, warm-up {WARMUP}; Python {sys.version.split()[0]}; "
          "S2 in one worker pinned to one core, W500 in a fresh process")
    rows = []
    for name in ("compiled", "python"):
        r = a[name]
        rows.append((f"S2, 4 AMRs, rate {S2_RATE}", name, str(r["count"]), f"{r['count'] / r['seconds']:.1f}",
                     f"{1000 * r['seconds'] / r['count']:.2f}", f"{r['utilisation']:.3f}", f"{r['flow_mean']:.1f}",
                     "-", "-"))
    rows.append((f"W500, 50 AMRs, rate {rate:.4f}", "compiled", "1", f"{1 / b['seconds']:.3f}",
                 f"{1000 * b['seconds']:.0f}", f"{b['utilisation']:.3f}", f"{b['flow_mean']:.1f}",
                 f"{b['setup_s']:.1f}", f"{b['peak_mb']:.0f}"))
    print_table(("case", "engine", "reps", "reps/s", "ms/rep", "utilisation", "flow_mean", "setup s", "peak MB"),
                rows)
    speedup = (a["compiled"]["count"] / a["compiled"]["seconds"]) / (a["python"]["count"] / a["python"]["seconds"])
    print(f"S2: compiled x{speedup:.1f} the Python engine; W500: {b['tasks']} tasks, throughput "
          f"{b['throughput']:.1f} per 1,000 steps, backlog {b['backlog']} at the horizon")
    return 0


if __name__ == "__main__":
    sys.exit(main())
