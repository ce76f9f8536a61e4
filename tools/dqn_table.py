"""The model card's DQN-vs-STD table (``baselines/paper_dqn/README.md``) from ``evaluate --json`` output.

    warehouse-marl evaluate --scenario all --policy std,paper-dqn,planner --replications 100 --json > out.json
    python tools/dqn_table.py out.json

prints, in Markdown, each policy after the first against the first (paired
differences, first minus other, with 95% t intervals), the paper's DQN
differences next to ``paper-dqn`` rows, and every policy's fallback rate.
"""

from __future__ import annotations

import argparse
import json
import sys

from warehouse_marl.evaluation.stats import paired_difference

MEASURES = (("traffic", "traffic"), ("distance", "distance (ft)"), ("makespan", "makespan"), ("mft", "MFT"))

# The paper's STD - DQN differences (Tables 2-5): (Diff., Diff. %) per measure.
PAPER_DIFF = {
    "S1A2-v0": {"traffic": (5.59, 21.62), "distance": (-72.25, -4.08), "makespan": (30.86, 5.37),
                "mft": (26.73, 7.14)},
    "S2A3-v0": {"traffic": (4.07, 18.95), "distance": (-57.94, -2.38), "makespan": (16.53, 3.99),
                "mft": (17.22, 7.04)},
    "S2A4-v0": {"traffic": (8.50, 28.81), "distance": (-77.94, -3.20), "makespan": (34.00, 9.86),
                "mft": (25.08, 12.54)},
}


def table(results: list[dict]) -> str:
    """Markdown rows: scenario, measure, each policy's mean, and each comparison's Diff. [95% CI] and Diff. %."""
    names = list(results[0]["policies"])
    base, others = names[0], names[1:]
    header = ["Scenario", "Measure", *names]
    for other in others:
        header += [f"{base} - {other} [95% CI]", "%"]
    if "paper-dqn" in others:
        header.append("paper's Diff. (%)")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for entry in results:
        scenario, policies = entry["scenario"], entry["policies"]
        for key, label in MEASURES:
            row = [scenario, label] + [f"{policies[n][key]['mean']:.2f}" for n in names]
            for other in others:
                d = paired_difference([r[key] for r in policies[base]["per_replication"]],
                                      [r[key] for r in policies[other]["per_replication"]])
                row += [f"{d.mean:+.2f} [{d.ci_low:+.2f}, {d.ci_high:+.2f}]", f"{d.percent:+.2f}"]
            if "paper-dqn" in others:
                diff, percent = PAPER_DIFF.get(scenario, {}).get(key, (float("nan"), float("nan")))
                row.append(f"{diff:+.2f} ({percent:+.2f})")
            lines.append("| " + " | ".join(row) + " |")
    fallbacks = []
    for entry in results:
        for name, stats in entry["policies"].items():
            if "fallback_rate" in stats:
                fallbacks.append(f"{entry['scenario']} {name}: {stats['fallback_rate']:.1%}")
    if fallbacks:
        lines += ["", "Fallbacks to STD (share of decisions): " + "; ".join(fallbacks) + "."]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json_file", help="output of warehouse-marl evaluate --json ('-' for stdin)")
    args = parser.parse_args(argv)
    try:
        text = sys.stdin.read() if args.json_file == "-" else open(args.json_file).read()
        results = json.loads(text)["results"]
        print(table(results))
    except (OSError, ValueError, KeyError, IndexError) as exc:
        print(f"dqn_table: {args.json_file}: not evaluate --json output ({exc!r})", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
