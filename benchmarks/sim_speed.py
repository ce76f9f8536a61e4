"""Simulation speed: STD replications per second in one process, per paper scenario.

For each scenario (S1A2, S2A3, S2A4), in one process:

1. load the map and build its route table (BFS distance fields to every shelf
   and dock location), timed on its own: it is built once per process and map,
   so S2A4 reuses the table S2A3 built;
2. run one warm-up replication (not timed);
3. time ``--replications`` STD replications on the dev seeds (cycled when more
   are asked for than the set holds; official seeds are not used here).

Usage::

    python benchmarks/sim_speed.py                   # 200 replications per scenario
    python benchmarks/sim_speed.py --replications 1000
    python benchmarks/sim_speed.py --quick           # smoke test: 3 replications
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Sequence

SCENARIOS = ("S1A2-v0", "S2A3-v0", "S2A4-v0")
QUICK_REPLICATIONS = 3


def measure(scenario_id: str, replications: int, built_maps: set[str]) -> dict[str, float | int | bool]:
    """Time the route-table build and ``replications`` STD replications of one scenario.

    Args:
        scenario_id: A registered scenario id.
        replications: Timed replications (after one warm-up).
        built_maps: sha256 of the maps whose route table this process already
            built; updated. Such a map's build time is reported as cached.

    Returns:
        ``{"scenario", "route_build_s", "route_cached", "replications", "seconds",
        "reps_per_s", "ms_per_rep"}``.
    """
    from warehouse_marl.core import route_table
    from warehouse_marl.evaluation import all_seeds
    from warehouse_marl.policies import make_policy
    from warehouse_marl.scenarios import get_scenario

    scenario = get_scenario(scenario_id)
    start = time.perf_counter()
    wmap = scenario.load_map()
    cached = wmap.sha256 in built_maps
    route_table(wmap)
    built_maps.add(wmap.sha256)
    build = time.perf_counter() - start

    seeds = all_seeds(scenario.id, "dev")
    scenario.run(make_policy("std"), seeds[-1])  # warm-up
    start = time.perf_counter()
    for i in range(replications):
        scenario.run(make_policy("std"), seeds[i % len(seeds)])
    seconds = time.perf_counter() - start
    return {
        "scenario": scenario.id,
        "route_build_s": build,
        "route_cached": cached,
        "replications": replications,
        "seconds": seconds,
        "reps_per_s": replications / seconds,
        "ms_per_rep": 1000.0 * seconds / replications,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its table.

    Args:
        argv: Arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit status.
    """
    parser = argparse.ArgumentParser(
        prog="sim_speed.py",
        description="STD replications per second in one process, per paper scenario (dev seeds, after a warm-up).",
    )
    parser.add_argument(
        "--replications",
        type=int,
        default=200,
        metavar="N",
        help="timed replications per scenario, after one warm-up; dev seeds, cycled past 100 (default: 200)",
    )
    parser.add_argument(
        "--quick", action="store_true", help=f"smoke test: {QUICK_REPLICATIONS} replications per scenario"
    )
    args = parser.parse_args(argv)
    replications = QUICK_REPLICATIONS if args.quick else args.replications
    if replications < 1:
        parser.error(f"--replications must be >= 1, got {replications}")

    header = ("scenario", "route table (s)", "replications", "time (s)", "reps/s", "ms/rep")
    from warehouse_marl.core import MapError

    rows = []
    built_maps: set[str] = set()
    for sid in SCENARIOS:
        try:
            r = measure(sid, replications, built_maps)
        except MapError as exc:
            print(f"sim_speed.py: error: {sid}: {exc}", file=sys.stderr)
            return 1
        build = "cached" if r["route_cached"] else f"{r['route_build_s']:.3f}"
        rows.append((r["scenario"], build, str(r["replications"]), f"{r['seconds']:.3f}", f"{r['reps_per_s']:.1f}",
                     f"{r['ms_per_rep']:.2f}"))
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    print(f"STD, one process, Python {sys.version.split()[0]}; route table: map load + BFS build, once per map")
    for row in (header, tuple("-" * w for w in widths), *rows):
        print("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
