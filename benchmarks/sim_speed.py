"""Simulation speed: STD replications per second, the old simulator against the current one, in one process.

For each paper scenario (S1A2, S2A3, S2A4), pinned to one CPU core where the OS allows it:

1. load the map and build its route table, timed on its own (once per process and map: S2A4 reuses S2A3's);
2. time STD replications on the dev seeds (cycled past 100) four ways, in alternating rounds so that load from
   other processes hits all of them alike: ``old`` is ``benchmarks/legacy_sim.py`` (the simulator before the
   issue #15 rewrite), ``new`` the current one; ``run(std)`` dispatches through a :class:`DispatchRequest` per
   decision (what ``evaluate`` does), ``run_std`` without (what look-ahead forks do); ``new run_std`` is the
   pure-Python path (``WAREHOUSE_MARL_JIT=0``), ``jit run_std`` the compiled one
   (:mod:`warehouse_marl.core.std_kernel`, numba; its rows only where numba is installed); each replication's
   metrics must agree between old and new (and the two paths), or the benchmark fails;
3. time ``Simulation.fork()`` mid-replication (after 5 decisions), old and new;
4. with numba: the first ``run_std`` of a fresh process, with an empty numba cache (compiling) and cached.

The new simulator keeps recently used routes in a process-wide cache (:meth:`RouteTable.path`), as look-ahead
forks reuse them; ``new, cold`` clears it before every replication, the worst case for a fresh seed.

Usage::

    python benchmarks/sim_speed.py                   # 200 replications per scenario and way
    python benchmarks/sim_speed.py --replications 1000
    python benchmarks/sim_speed.py --quick           # smoke test: 3 replications
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path
from typing import Sequence

sys.path.insert(0, str(Path(__file__).resolve().parent))

SCENARIOS = ("S1A2-v0", "S2A3-v0", "S2A4-v0")
QUICK_REPLICATIONS = 3
ROUNDS = 4  # alternating rounds per way
JIT = importlib.util.find_spec("numba") is not None  # the compiled rows need numba


def pin_to_one_core() -> str:
    """Restrict this process to one CPU core (Linux); returns a note for the table's header."""
    if hasattr(os, "sched_setaffinity"):
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return f"pinned to core {core}"
    return "not pinned (no sched_setaffinity)"


def measure(scenario_id: str, replications: int, built_maps: set[str]) -> dict:
    """Route-table build time, seconds per replication each way, and fork times, for one scenario."""
    from legacy_sim import LegacySimulation

    from warehouse_marl.core import Simulation, route_table
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.evaluation import all_seeds
    from warehouse_marl.policies import ShortestTravelDistance

    scenario = get_scenario(scenario_id)
    start = time.perf_counter()
    wmap = scenario.load_map()
    cached = wmap.sha256 in built_maps
    table = route_table(wmap)
    built_maps.add(wmap.sha256)
    build = time.perf_counter() - start
    config = scenario.config
    dev = all_seeds(scenario.id, "dev")
    seeds = [dev[i % len(dev)] for i in range(replications)]

    def old_run(seed):
        return LegacySimulation(wmap, config, seed).run(ShortestTravelDistance())

    def new_run(seed):
        return Simulation(wmap, config, seed).run(ShortestTravelDistance())

    def old_std(seed):
        return LegacySimulation(wmap, config, seed).run_std()

    def new_std(seed):
        os.environ["WAREHOUSE_MARL_JIT"] = "0"
        return Simulation(wmap, config, seed).run_std()

    def new_cold(seed):
        os.environ["WAREHOUSE_MARL_JIT"] = "0"
        table._paths.clear()
        table._path_cells = 0
        return Simulation(wmap, config, seed).run_std()

    def jit_std(seed):
        os.environ["WAREHOUSE_MARL_JIT"] = "1"
        return Simulation(wmap, config, seed).run_std()

    ways = {"old run(std)": old_run, "new run(std)": new_run, "old run_std": old_std, "new run_std": new_std,
            "new run_std, cold": new_cold}
    if JIT:
        ways["jit run_std"] = jit_std
    for seed in seeds[:3]:  # warm-up, and the check that both simulators agree
        results = {way(seed).summary().__repr__() for way in ways.values()}
        if len(results) != 1:
            raise AssertionError(f"{scenario.id} seed {seed}: the simulators disagree: {results}")
    seconds = dict.fromkeys(ways, 0.0)
    chunks = [seeds[k::ROUNDS] for k in range(ROUNDS)]
    for chunk in chunks:
        for name, way in ways.items():
            start = time.perf_counter()
            for seed in chunk:
                way(seed)
            seconds[name] += time.perf_counter() - start
    for seed in seeds[: min(20, replications)]:
        if old_std(seed).summary() != new_std(seed).summary():
            raise AssertionError(f"{scenario.id} seed {seed}: the simulators disagree")
        if JIT and jit_std(seed).summary() != new_std(seed).summary():
            raise AssertionError(f"{scenario.id} seed {seed}: the compiled and the Python path disagree")
    os.environ.pop("WAREHOUSE_MARL_JIT", None)

    forks = {}
    for name, cls in (("old", LegacySimulation), ("new", Simulation)):
        sim = cls(wmap, config, seeds[0])
        for _ in range(5):
            sim.dispatch(ShortestTravelDistance()(sim.request))
        sim.advance(until=sim.time + 2)  # mid-replication, between requests
        number = 2000
        forks[name] = min(timeit.repeat(sim.fork, number=number, repeat=3)) / number
    return {"scenario": scenario.id, "route_build_s": build, "route_cached": cached, "replications": replications,
            "seconds": seconds, "fork_s": forks}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its tables.

    Args:
        argv: Arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit status.
    """
    parser = argparse.ArgumentParser(
        prog="sim_speed.py",
        description="STD replications per second, old simulator against new, one process (dev seeds).",
    )
    parser.add_argument(
        "--replications",
        type=int,
        default=200,
        metavar="N",
        help="timed replications per scenario and way, after a warm-up; dev seeds, cycled past 100 (default: 200)",
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"smoke test: {QUICK_REPLICATIONS} replications per scenario"
    )
    args = parser.parse_args(argv)
    replications = QUICK_REPLICATIONS if args.quick else args.replications
    if replications < 1:
        parser.error(f"--replications must be >= 1, got {replications}")
    pinned = pin_to_one_core()

    from warehouse_marl.core import MapError

    results = []
    built_maps: set[str] = set()
    for sid in SCENARIOS:
        try:
            results.append(measure(sid, replications, built_maps))
        except MapError as exc:
            print(f"sim_speed.py: error: {sid}: {exc}", file=sys.stderr)
            return 1

    print(f"STD, one process, {pinned}, Python {sys.version.split()[0]}; {replications} replications per scenario "
          "and way, dev seeds; old: benchmarks/legacy_sim.py, new: warehouse_marl.core")
    header = ("scenario", "route table (s)", "way", "reps/s", "ms/rep", "new/old", "jit/python")
    rows = []
    for r in results:
        build = "cached" if r["route_cached"] else f"{r['route_build_s']:.3f}"
        sec = r["seconds"]
        for way, total in sec.items():
            kind = "run(std)" if "run(std)" in way else "run_std"
            ratio = "" if way.startswith("old") else f"x{sec['old ' + kind] / total:.2f}"
            jit_ratio = f"x{sec['new run_std'] / total:.2f}" if way.startswith("jit") else ""
            rows.append((r["scenario"], build, way, f"{r['replications'] / total:.1f}",
                         f"{1000 * total / r['replications']:.2f}", ratio, jit_ratio))
            build = ""
    print_table(header, rows)
    if JIT:
        print()
        print("Compiled kernel (numba, cache=True), first run_std in a fresh process: compile or cache load")
        print_table(("cache", "first run_std (s)", "later run_std (ms)"),
                    [(name, f"{first:.2f}", f"{1000 * later:.2f}") for name, (first, later) in compile_times()])
    print()
    print("Simulation.fork() mid-replication (best of 3 x 2,000)")
    rows = [(r["scenario"], f"{1e6 * r['fork_s']['old']:.2f}", f"{1e6 * r['fork_s']['new']:.2f}") for r in results]
    print_table(("scenario", "old (us)", "new (us)"), rows)
    return 0


def compile_times() -> list[tuple[str, tuple[float, float]]]:
    """The first ``run_std`` of a fresh process with an empty numba cache (it compiles), then with that cache.

    Each in a subprocess with ``NUMBA_CACHE_DIR`` set to a new temporary folder; the time includes importing
    numba. Returns ``[("cold", (first_s, later_s)), ("cached", ...)]``, ``later_s`` a second replication.
    """
    code = (
        "import time\n"
        "from warehouse_marl.core.scenarios import get_scenario\n"
        "sc = get_scenario('S2A4'); sc.simulation(0)\n"
        "t = time.perf_counter(); sc.simulation(1).run_std(); first = time.perf_counter() - t\n"
        "t = time.perf_counter(); sc.simulation(2).run_std(); print(first, time.perf_counter() - t)\n"
    )
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "WAREHOUSE_MARL_JIT": "1"}
        for name in ("cold", "cached"):
            run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            first, later = (float(v) for v in run.stdout.split())
            out.append((name, (first, later)))
    return out


def print_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    for row in (header, tuple("-" * w for w in widths), *rows):
        print("  ".join(c.ljust(w) if i in (0, 2) else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))))


if __name__ == "__main__":
    raise SystemExit(main())
