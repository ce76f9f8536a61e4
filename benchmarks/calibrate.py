"""Calibration: STD on the paper's three scenarios, ours next to the paper's Tables 2-5.

Runs the STD rule on the ``dev`` seeds (never the official ones) under the v0
rules and, with ``--variants``, under alternative traffic rules on the same
maps, so the effect of each rule choice is visible. This is how the v0 maps
and rules were chosen (docs/calibration.md); the map geometry itself is set
in ``tools/make_maps.py``.

Usage: ``python benchmarks/calibrate.py [--replications N] [--variants]``
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from warehouse_marl.core import Simulation, TrafficRules
from warehouse_marl.core.scenarios import V0_TRAFFIC, get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.policies import make_policy

# The paper's STD means (Tables 2-5): traffic, distance (ft), makespan, MFT (time steps).
PAPER_STD = {
    "S1A2": (25.83, 1771.16, 575.14, 374.34),
    "S2A3": (21.48, 2430.74, 413.98, 244.51),
    "S2A4": (29.50, 2434.25, 344.76, 200.70),
}
MEASURES = ("traffic", "distance", "makespan", "mft")
# The calibration's tolerances (docs/calibration.md): how far, relative, our STD means may be from PAPER_STD.
TOLERANCE = {"traffic": 0.35, "distance": 0.15, "makespan": 0.15, "mft": 0.15}

VARIANTS = {
    "v0 (ours)": V0_TRAFFIC,
    "paper-literal: all hold, per pair": TrafficRules(),
    "v0 but per pair": dataclasses.replace(V0_TRAFFIC, event_unit="pair"),
    "v0 but handling contacts hold": dataclasses.replace(V0_TRAFFIC, handling_contacts="hold"),
    "holds cost nothing": dataclasses.replace(V0_TRAFFIC, hold_steps=0),
}


def std_means(name: str, rules: TrafficRules, replications: int) -> tuple[np.ndarray, float]:
    """Mean traffic, distance, makespan, MFT of STD, and mean pair contacts."""
    scenario = get_scenario(name)
    config = dataclasses.replace(scenario.config, traffic=rules)
    wmap = scenario.load_map()
    rows, contacts = [], []
    for seed in seeds_for(scenario.id, "dev", replications):
        metrics = Simulation(wmap, config, seed).run(make_policy("std"))
        rows.append([metrics.summary()[m] for m in MEASURES])
        contacts.append(metrics.contacts)
    return np.mean(rows, axis=0), float(np.mean(contacts))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replications", type=int, default=100, help="dev seeds per scenario (at most 100)")
    parser.add_argument("--variants", action="store_true", help="also run the alternative traffic rules")
    args = parser.parse_args(argv)
    variants = VARIANTS if args.variants else {"v0 (ours)": V0_TRAFFIC}
    print(f"STD, {args.replications} dev seeds per scenario; each cell: ours (paper, ours vs paper)")
    header = f"{'rules':36s} {'scenario':8s}" + "".join(f"{m:>26s}" for m in MEASURES) + f"{'pair contacts':>15s}"
    print(header)
    worst_ok = True
    for label, rules in variants.items():
        for name, paper in PAPER_STD.items():
            ours, contacts = std_means(name, rules, args.replications)
            cells = []
            for m, o, p in zip(MEASURES, ours, paper):
                rel = o / p - 1
                ok = abs(rel) <= TOLERANCE[m]
                worst_ok &= ok or label != "v0 (ours)"
                cells.append(f"{o:8.1f} ({p:7.1f}, {100 * rel:+4.0f}%{'' if ok else '!'})")
            print(f"{label:36s} {name:8s}" + "".join(f"{c:>26s}" for c in cells) + f"{contacts:15.1f}", flush=True)
    print("v0 within the targets (traffic 35%, others 15%):", "yes" if worst_ok else "NO ('!' marks misses)")


if __name__ == "__main__":
    main()
