"""The ``distilled`` dispatcher against STD where it never trained or was selected: held-out dev seeds and a map.

1. **dev**: S1A2, S2A3 and S2A4 on dev seeds 31-100 (``all_seeds(sid, "dev")[30:]``; training used training
   seeds only, and the best round was chosen on dev seeds 1-30);
2. **map**: the held-out map ``baselines/distilled/S2H.txt`` (``tools/make_heldout_map.py``; S2's kind with
   shifted racks and docks, never seen in training) with 3 and 4 AMRs, on its derived official seeds.

Per row: STD's mean makespan and the paired difference (policy - STD) in % of STD's mean for makespan, MFT,
traffic and distance, the makespan's with a 95% Student-t interval. ``--rollout`` adds the rollout's row (the
teacher; about 0.2 s of CPU a replication); ``--model FOLDER`` adds a ``train-dispatcher`` run's model (its
``model.pt`` and ``config.json``), under the folder's name; ``--dev-only`` leaves out the held-out map.

Usage::

    python benchmarks/distilled_heldout.py [--rollout] [--seeds 100] [--model runs/a --model runs/b] [--dev-only]
"""

from __future__ import annotations

import argparse
from pathlib import Path

MAP = Path(__file__).resolve().parent.parent / "baselines" / "distilled" / "S2H.txt"
MEASURES = ("makespan", "mft", "traffic", "distance")


def run(scenario, seeds, name):
    """Per-seed metrics of a registered policy, or of the model in the folder ``name`` (a ``Path``)."""
    from warehouse_marl.policies import make_policy
    from warehouse_marl.policies.distilled import DistilledDispatch

    policy = DistilledDispatch(name) if isinstance(name, Path) else make_policy(name)  # reset by every run
    out = []
    for seed in seeds:
        metrics = scenario.run(policy, seed)
        out.append({m: float(getattr(metrics, m)) for m in MEASURES})
    return out


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rollout", action="store_true", help="add the rollout (the teacher)")
    parser.add_argument("--seeds", type=int, default=100, help="seeds of the held-out map per fleet (default: 100)")
    parser.add_argument("--model", type=Path, action="append", default=[], metavar="FOLDER",
                        help="add the model of a train-dispatcher run's folder (repeatable)")
    parser.add_argument("--dev-only", action="store_true", help="the dev seeds only, not the held-out map")
    args = parser.parse_args()
    for folder in args.model:
        if not (folder / "model.pt").is_file() or not (folder / "config.json").is_file():
            parser.error(f"--model {folder}: no model.pt and config.json there (a train-dispatcher --out folder)")
    from warehouse_marl.core.scenarios import custom_scenario, get_scenario
    from warehouse_marl.core.seeds import all_seeds
    from warehouse_marl.evaluation.stats import paired_difference

    rows = [(f"{sid} dev 31-100", get_scenario(sid), all_seeds(sid, "dev")[30:]) for sid in ("S1A2", "S2A3", "S2A4")]
    for amrs in () if args.dev_only else (3, 4):
        scenario = custom_scenario(MAP, amrs)
        rows.append((f"{scenario.id} official", scenario, all_seeds(scenario.id, "official")[: args.seeds]))
    policies = ["distilled"] + (["rollout"] if args.rollout else []) + args.model
    print("policy - STD in % of STD's mean (negative: less than STD); makespan with its 95% CI")
    print(f"{'seeds':26s} {'n':>3s} {'STD ms':>7s} {'policy':10s} {'makespan [95% CI]':>24s} {'MFT':>7s} "
          f"{'traffic':>8s} {'distance':>8s}")
    for label, scenario, seeds in rows:
        std = run(scenario, seeds, "std")
        base = sum(r["makespan"] for r in std) / len(std)
        for name in policies:
            mine = run(scenario, seeds, name)
            cells = {}
            for m in MEASURES:
                d = paired_difference([r[m] for r in mine], [r[m] for r in std])
                b = sum(r[m] for r in std) / len(std)
                cells[m] = (100 * d.mean / b, 100 * d.ci_low / b, 100 * d.ci_high / b)
            ms = cells["makespan"]
            shown = name.name if isinstance(name, Path) else name
            print(f"{label:26s} {len(seeds):3d} {base:7.1f} {shown:10s} {ms[0]:+7.2f}% [{ms[1]:+6.2f}, {ms[2]:+6.2f}] "
                  f"{cells['mft'][0]:+6.2f}% {cells['traffic'][0]:+7.2f}% {cells['distance'][0]:+7.2f}%")


if __name__ == "__main__":
    main()
