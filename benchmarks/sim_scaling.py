"""How the simulator scales: STD replications per second and peak memory against fleet and map size.

Maps: ``110`` is the paper's S2 (110 x 110 ft, 248 shelf locations); ``250`` a 250 x 250 ft rack layout made
here with ``tools/make_maps.py``'s W500 generator scaled down (500 shelf locations, 30 docks); ``500`` the
shipped example ``W500`` (2,000 shelf locations, 40 docks). Fleets of 2, 4, 8, 16, 32 and 50 AMRs with 4
tasks per AMR (at least 20), the v0 rules. Each (map, fleet) runs in a fresh process: one untimed warm-up
replication (it computes the route fields it needs, cached within the route memory budget), then
``--replications`` timed ones (``run_std``, on the compiled engine where the map's route table is dense, else
the Python one); the peak is the process's maximum resident set size. On the 110 map the Python engine
(``WAREHOUSE_MARL_JIT=0``) runs the same seeds too, and must give the same metrics.

Usage::

    python benchmarks/sim_scaling.py                    # 3 timed replications per row
    python benchmarks/sim_scaling.py --replications 1 --maps 110 250
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Sequence

ROOT = Path(__file__).resolve().parent.parent
FLEETS = (2, 4, 8, 16, 32, 50)
MAPS = (110, 250, 500)


def load(size: int):
    """The map of a size (see the module docstring)."""
    from warehouse_marl.core import parse_map
    from warehouse_marl.core.scenarios import get_scenario

    if size == 110:
        return get_scenario("S2A4").load_map()
    if size == 500:
        return get_scenario("W500A50").load_map()
    if size == 250:
        sys.path.insert(0, str(ROOT / "tools"))
        from make_maps import make_w500, render

        grid = make_w500(size=250, band_tops=(20, 135), band_length=102, blocks=6, block_width=25,
                         dock_row=240, dock_centres=(60, 125, 190))
        header = {"name": "R250", "source": "benchmarks/sim_scaling.py", "notes": "scaled-down W500"}
        return parse_map(render(grid, header))
    raise ValueError(f"map size must be one of {MAPS}, got {size}")


def one(size: int, fleet: int, replications: int) -> dict:
    """Time one (map, fleet) in this process."""
    from warehouse_marl.core import SimConfig, Simulation, route_table
    from warehouse_marl.core.scenarios import V0_TRAFFIC

    wmap = load(size)
    config = SimConfig(num_amrs=fleet, num_tasks=max(20, 4 * fleet), traffic=V0_TRAFFIC)
    start = time.perf_counter()
    Simulation(wmap, config, 10_000).run_std()
    warmup = time.perf_counter() - start
    start = time.perf_counter()
    traffic = 0
    for seed in range(replications):
        traffic += Simulation(wmap, config, seed).run_std().traffic
    seconds = time.perf_counter() - start
    python_ms = None
    if size == 110:  # the Python engine on the same seeds (on the larger maps it takes minutes a row)
        switch = os.environ.get("WAREHOUSE_MARL_JIT")
        os.environ["WAREHOUSE_MARL_JIT"] = "0"
        start = time.perf_counter()
        pythons = [Simulation(wmap, config, seed).run_std().summary() for seed in range(replications)]
        python_ms = 1000 * (time.perf_counter() - start) / replications
        if switch is None:
            os.environ.pop("WAREHOUSE_MARL_JIT")
        else:
            os.environ["WAREHOUSE_MARL_JIT"] = switch
        if pythons != [Simulation(wmap, config, seed).run_std().summary() for seed in range(replications)]:
            raise AssertionError("the compiled and the Python engine disagree")
    table = route_table(wmap)
    return {"map": size, "shape": list(wmap.shape), "shelves": int(len(wmap.shelf_cells)), "fleet": fleet,
            "tasks": config.num_tasks, "warmup_s": warmup, "reps_per_s": replications / seconds,
            "ms_per_rep": 1000 * seconds / replications, "traffic_per_rep": traffic / replications,
            "python_ms_per_rep": python_ms, "dense": bool(table.dense), "fields": len(table._dist),
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="sim_scaling.py", description=__doc__.splitlines()[0])
    parser.add_argument("--replications", type=int, default=3, metavar="N", help="timed replications per row")
    parser.add_argument("--maps", type=int, nargs="+", default=list(MAPS), choices=MAPS)
    parser.add_argument("--fleets", type=int, nargs="+", default=list(FLEETS))
    parser.add_argument("--one", type=int, nargs=2, metavar=("MAP", "FLEET"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.one:
        print(json.dumps(one(*args.one, args.replications)))
        return 0
    print(f"STD (run_std), v0 rules, 4 tasks per AMR (at least 20); one process per row, Python "
          f"{sys.version.split()[0]}; {args.replications} timed replications after one warm-up")
    header = ("map", "shelves", "AMRs", "tasks", "warm-up (s)", "reps/s", "ms/rep", "python ms/rep", "traffic/rep",
              "routes", "peak MB")
    rows = []
    for size in args.maps:
        for fleet in args.fleets:
            proc = subprocess.run([sys.executable, __file__, "--one", str(size), str(fleet), "--replications",
                                   str(args.replications)], capture_output=True, text=True, check=True)
            r = json.loads(proc.stdout)
            rows.append((f"{r['shape'][0]}x{r['shape'][1]}", str(r["shelves"]), str(fleet), str(r["tasks"]),
                         f"{r['warmup_s']:.2f}", f"{r['reps_per_s']:.2f}", f"{r['ms_per_rep']:.1f}",
                         "-" if r["python_ms_per_rep"] is None else f"{r['python_ms_per_rep']:.1f}",
                         f"{r['traffic_per_rep']:.0f}", ("dense" if r["dense"] else f"{r['fields']} fields"),
                         f"{r['peak_mb']:.0f}"))
            print("  ".join(rows[-1]), file=sys.stderr, flush=True)
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    for row in (header, tuple("-" * w for w in widths), *rows):
        print("  ".join(c.rjust(w) for c, w in zip(row, widths)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
