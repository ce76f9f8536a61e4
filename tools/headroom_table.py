"""How much better than STD a dispatcher can be: tables from ``evaluate --json`` files and the shipped bounds.

    warehouse-marl evaluate --scenario all --policy std,rollout,rollout-flow,plan --replications 100 --json > a.json
    warehouse-marl evaluate --scenario all --policy std,paper-dqn,planner-traffic --replications 100 --json > b.json
    python tools/headroom_table.py a.json b.json            # docs/headroom.md's tables, Markdown
    python tools/headroom_table.py a.json b.json --readme   # one short makespan-only table

Every file must have ``std`` first and the same seeds; their policies are
merged per scenario. Each policy is compared with STD on the same seeds (paired
difference, other minus STD, as a percentage of STD's mean, with a 95% t
interval), and with the per-seed lower bound shipped in ``maps/bounds.json``:
the share of the gap it closes, ``(STD - policy) / (STD - bound)`` on mean
makespan. The paper's DQN differences (Tables 2-5) are shown for reference.
"""

from __future__ import annotations

import argparse
import json
import sys

from warehouse_marl.evaluation.bounds import seed_bounds
from warehouse_marl.evaluation.stats import mean, paired_difference

MEASURES = (("makespan", "makespan"), ("mft", "MFT"), ("traffic", "traffic"), ("distance", "distance"))

# The paper's DQN - STD differences as a percentage of STD (Tables 2-5, signs turned to "DQN minus STD").
PAPER_PERCENT = {
    "S1A2-v0": {"traffic": -21.62, "distance": 4.08, "makespan": -5.37, "mft": -7.14},
    "S2A3-v0": {"traffic": -18.95, "distance": 2.38, "makespan": -3.99, "mft": -7.04},
    "S2A4-v0": {"traffic": -28.81, "distance": 3.20, "makespan": -9.86, "mft": -12.54},
}


def merge(files: list[dict]) -> dict[str, dict]:
    """``{scenario: {policy: stats}}`` from several evaluate outputs, checked to share STD's seeds."""
    merged: dict[str, dict] = {}
    for data in files:
        for entry in data["results"]:
            policies = entry["policies"]
            if next(iter(policies)) != "std":
                raise ValueError(f"{entry['scenario']}: the first policy must be std, got {next(iter(policies))}")
            seeds = [r["seed"] for r in policies["std"]["per_replication"]]
            block = merged.setdefault(entry["scenario"], {})
            if block and [r["seed"] for r in block["std"]["per_replication"]] != seeds:
                raise ValueError(f"{entry['scenario']}: the files were run on different seeds")
            block.update(policies)
    return merged


def _percent(std_rows, rows, key) -> tuple[float, float, float]:
    """Other minus STD as a % of STD's mean, with its 95% interval."""
    d = paired_difference([r[key] for r in rows], [r[key] for r in std_rows])
    base = mean([r[key] for r in std_rows])
    return 100 * d.mean / base, 100 * d.ci_low / base, 100 * d.ci_high / base


def _lookahead(stats: dict) -> str:
    value = stats.get("lookahead")
    if value is None:
        return "?"
    return "none" if value == 0 else f"{value:.1f} forks/decision"


def full_tables(merged: dict[str, dict]) -> str:
    """Per scenario: every policy's four measures against STD, and the lower bound."""
    lines = []
    for sid, policies in merged.items():
        std_rows = policies["std"]["per_replication"]
        seeds = [r["seed"] for r in std_rows]
        bounds = seed_bounds(sid)
        bound = mean([bounds[s]["bound"] for s in seeds]) if all(s in bounds for s in seeds) else None
        std_makespan = policies["std"]["makespan"]["mean"]
        lines += [f"### {sid} ({len(seeds)} official seeds)", "",
                  "| policy | look-ahead | makespan | vs STD [95% CI] | MFT vs STD | traffic vs STD | "
                  "distance vs STD | gap closed |", "|---|---|---|---|---|---|---|---|"]
        for name, stats in policies.items():
            rows = stats["per_replication"]
            cells = [name, _lookahead(stats), f"{stats['makespan']['mean']:.1f}"]
            for key, _ in MEASURES:
                if name == "std":
                    cells.append("-")
                    continue
                pct, low, high = _percent(std_rows, rows, key)
                cells.append(f"{pct:+.1f}% [{low:+.1f}, {high:+.1f}]" if key == "makespan" else f"{pct:+.1f}%")
            gap = "-" if bound is None else f"{(std_makespan - stats['makespan']['mean']) / (std_makespan - bound):.0%}"
            lines.append("| " + " | ".join(cells + [gap]) + " |")
        paper = PAPER_PERCENT.get(sid)
        if paper:
            lines.append(f"| paper's DQN (its Tables 2-5, its own STD) | none | - | {paper['makespan']:+.2f}% | "
                         f"{paper['mft']:+.2f}% | {paper['traffic']:+.2f}% | {paper['distance']:+.2f}% | - |")
        if bound is not None:
            work = mean([bounds[s]["work_bound"] for s in seeds])
            optimal = sum(bounds[s]["optimal"] for s in seeds)
            lines.append(f"| **lower bound** (traffic-free optimum; work bound {work:.1f}; {optimal}/{len(seeds)} "
                         f"proven optimal) | - | {bound:.1f} | {100 * (bound - std_makespan) / std_makespan:+.1f}% "
                         f"| - | - | - | 100% |")
        lines.append("")
    return "\n".join(lines)


def readme_table(merged: dict[str, dict]) -> str:
    """One row per policy: makespan vs STD per scenario (a short table; the README's is tools/results_doc.py's)."""
    sids = list(merged)
    names = list(dict.fromkeys(n for p in merged.values() for n in p))
    lines = ["| policy | look-ahead | " + " | ".join(f"{s.split('-')[0]} makespan vs STD" for s in sids) + " |",
             "|---|---|" + "---|" * len(sids)]
    for name in names:
        cells = [name, _lookahead(merged[sids[0]].get(name, {}))]
        for sid in sids:
            policies = merged[sid]
            if name not in policies:
                cells.append("")
            elif name == "std":
                cells.append(f"{policies['std']['makespan']['mean']:.1f}")
            else:
                pct, low, high = _percent(policies["std"]["per_replication"], policies[name]["per_replication"],
                                          "makespan")
                cells.append(f"{pct:+.1f}% [{low:+.1f}, {high:+.1f}]")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("| paper's DQN (its Table 4, against its own STD) | none | " + " | ".join(
        f"{PAPER_PERCENT[s]['makespan']:+.2f}%" if s in PAPER_PERCENT else "" for s in sids) + " |")
    cells = ["lower bound (traffic-free optimum)", "-"]
    for sid in sids:
        seeds = [r["seed"] for r in merged[sid]["std"]["per_replication"]]
        bounds = seed_bounds(sid)
        std_makespan = merged[sid]["std"]["makespan"]["mean"]
        if all(s in bounds for s in seeds):
            bound = mean([bounds[s]["bound"] for s in seeds])
            cells.append(f"{100 * (bound - std_makespan) / std_makespan:+.1f}%")
        else:
            cells.append("-")
    lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json_files", nargs="+", help="outputs of warehouse-marl evaluate --json, std first in each")
    parser.add_argument("--readme", action="store_true", help="print one short makespan-only table instead")
    args = parser.parse_args(argv)
    try:
        merged = merge([json.loads(open(path).read()) for path in args.json_files])
    except (OSError, ValueError, KeyError, StopIteration) as exc:
        print(f"headroom_table: {' '.join(args.json_files)}: not evaluate --json output ({exc!r})", file=sys.stderr)
        return 2
    print(readme_table(merged) if args.readme else full_tables(merged))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
