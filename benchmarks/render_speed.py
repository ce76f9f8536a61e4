"""rgb_array frames per second of a replication's frames, one process.

Usage: ``python benchmarks/render_speed.py [--frames N] [--scale S]``
"""

from __future__ import annotations

import argparse
import time

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.policies import make_policy
from warehouse_marl.render import MapCanvas, render_simulation
from warehouse_marl.render.video import step_boundaries


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="frames to render per scenario (one per time step)")
    parser.add_argument("--scale", type=int, default=4, help="pixels per 1 ft cell")
    args = parser.parse_args(argv)
    print(f"rgb_array frames, scale {args.scale}, one per time step of a STD replication (frame time only)")
    print(f"{'scenario':8s}  {'frame size':>11s}  {'frames':>6s}  {'frames/s':>9s}  {'ms/frame':>8s}")
    for name in ("S1A2", "S2A3", "S2A4"):
        sim = get_scenario(name).simulation(0)
        canvas = MapCanvas(sim.map, args.scale)
        spent, count = 0.0, 0
        for _ in step_boundaries(sim, make_policy("std")):
            start = time.perf_counter()
            frame = render_simulation(sim, canvas)
            spent += time.perf_counter() - start
            count += 1
            if count == args.frames:
                break
        size = f"{frame.shape[1]}x{frame.shape[0]}"
        print(f"{name:8s}  {size:>11s}  {count:6d}  {count / spent:9.0f}  {1000 * spent / count:8.2f}")


if __name__ == "__main__":
    main()
