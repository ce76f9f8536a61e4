"""The human-readable report of ``warehouse-marl evaluate``: the paper's Tables 2-5 as text, and for lifelong
scenarios the same layout for the lifelong measures."""

from __future__ import annotations

import math
from typing import Sequence

# (measure key, table title, unit) in the order of the paper's Tables 2-5.
_TABLES = (
    ("traffic", "Traffic", "events"),
    ("distance", "Distance", "ft"),
    ("makespan", "Makespan", "time steps"),
    ("mft", "MFT, mean flow time", "time steps"),
)

# The lifelong scenarios' tables (key, title, unit, decimals): the paper's traffic and distance, then the lifelong
# measures (warehouse_marl.core.measures); makespan and MFT are left out (a lifelong replication ends at its
# horizon, and flow_mean is MFT over the measured window).
_LIFELONG_TABLES = (
    ("traffic", "Traffic", "events", 2),
    ("distance", "Distance", "ft", 2),
    ("throughput", "Throughput", "deliveries per 1,000 steps", 2),
    ("flow_mean", "Flow time, mean", "time steps", 2),
    ("flow_p95", "Flow time, 95th percentile", "time steps", 2),
    ("wait_mean", "Wait from arrival to dispatch, mean", "time steps", 2),
    ("backlog", "Backlog at the end", "tasks", 2),
    ("utilisation", "Utilisation", "share of AMR-time on a task", 3),
    ("lost_steps", "Lost to breakdowns and delays", "AMR-steps", 2),
)

PRIMARY_MARK = " *"
"""Appended to a scenario's name in the table of its primary measure."""


def _num(value: float, decimals: int = 2) -> str:
    return "n/a" if math.isnan(value) else f"{value:.{decimals}f}"


def _measure_table(entries: Sequence[dict], policies: list[str], key: str, decimals: int = 2,
                   primary: bool = False) -> tuple[list[str], list[list[str]], list | None]:
    """One measure's table: a row pair per scenario (mean over (std) per policy; paired Diff. columns against
    the first policy); ``primary``: mark the scenarios whose primary measure this is."""
    from warehouse_marl.evaluation.stats import paired_difference

    base, others = policies[0], policies[1:]
    groups = [("", 1)] * (1 + len(policies))  # a label over each other policy's three Diff. columns
    header = ["Scenario", *policies]
    for other in others:
        groups.append((f"{base} - {other}", 3))
        header += ["Diff.", "Diff. %", "95% CI of Diff."]
    rows = []
    for entry in entries:
        stats = entry["policies"]
        name = entry["scenario"] + (PRIMARY_MARK if primary and entry.get("primary") == key else "")
        top = [name] + [_num(stats[p][key]["mean"], decimals) for p in policies]
        bottom = [""] + [f"({_num(stats[p][key]['std'], decimals)})" for p in policies]
        values = {p: [r[key] for r in stats[p]["per_replication"]] for p in policies}
        for other in others:
            diff = paired_difference(values[base], values[other])
            ci = ("n/a" if math.isnan(diff.ci_low)
                  else f"[{_num(diff.ci_low, decimals)}, {_num(diff.ci_high, decimals)}]")
            top += [_num(diff.mean, decimals), _num(diff.percent), ci]
            bottom += [f"({_num(diff.std, decimals)})", "", ""]
        rows += [top, bottom]
    return header, rows, groups if others else None


def format_report(results: Sequence[dict]) -> str:
    """The human-readable report of :func:`warehouse_marl.evaluation.evaluate` results.

    One table per measure, laid out like the paper's Tables 2-5: a row pair per
    scenario, each policy's mean over its (std), and, when there are several
    policies, for each other policy the paired Diff. (first minus it) over its
    (std), Diff. % of the first policy's mean and the 95% confidence interval.
    Under the makespan table, for each scenario with a ``"lower_bound"``
    (:func:`~warehouse_marl.evaluation.runner.attach_lower_bounds`), the mean
    bound and each policy's gap closed, (first policy - it) / (first policy -
    bound) on mean makespan. Lifelong scenarios (``"track": "lifelong"``) get
    their own tables after the paper's, in the same layout: traffic, distance
    and the lifelong measures, each scenario's primary measure marked with
    ``*``. Then each policy's look-ahead per scenario.

    Args:
        results: The list :func:`~warehouse_marl.evaluation.evaluate` returns,
            optionally with ``"lower_bound"`` per scenario.

    Returns:
        The text, ending with a newline.
    """
    # Imported when a report is made, not with the command line's parser (startup time).
    from warehouse_marl.evaluation.leaderboard import BOUND_LABEL, format_lookahead
    from warehouse_marl.evaluation.runner import gap_closed
    from warehouse_marl.evaluation.text_table import text_table

    first = results[0]
    policies = list(first["policies"])
    base, others = policies[0], policies[1:]
    paper = [entry for entry in results if entry.get("track", "paper") != "lifelong"]
    lifelong = [entry for entry in results if entry.get("track", "paper") == "lifelong"]
    lines = [
        f"Seed set: {first['seed_set']}; {first['replications']} replications per scenario and policy "
        f"(paired: every policy runs on the same seeds).",
        "",
    ]
    for key, title, unit in _TABLES if paper else ():
        header, rows, groups = _measure_table(paper, policies, key)
        lines.append(f"{title} ({unit}): mean over (std)")
        lines += text_table(header, rows, groups=groups)
        if key == "makespan":
            for entry in paper:
                bound = entry.get("lower_bound")
                if bound is None:
                    continue
                stats = entry["policies"]
                closed = []
                for p in policies:
                    value = gap_closed(stats[base]["makespan"]["mean"], stats[p]["makespan"]["mean"], bound["mean"])
                    closed.append(f"{p} {'n/a' if math.isnan(value) else f'{100 * value:.1f}%'}")
                lines.append(
                    f"{entry['scenario']}: {BOUND_LABEL} {_num(bound['mean'])}, mean over the "
                    f"{len(bound['per_seed'])} seeds; gap closed = ({base} - policy) / ({base} - bound): "
                    + ", ".join(closed) + "."
                )
        lines.append("")
    if lifelong:
        lines.append("Lifelong scenarios: measured over the window from the warm-up to the horizon; "
                     f"{PRIMARY_MARK.strip()} marks a scenario's primary measure.")
        lines.append("")
    for key, title, unit, decimals in _LIFELONG_TABLES if lifelong else ():
        header, rows, groups = _measure_table(lifelong, policies, key, decimals, primary=True)
        lines.append(f"{title} ({unit}): mean over (std)")
        lines += text_table(header, rows, groups=groups)
        lines.append("")
    counted = [(entry["scenario"], [(name, stats) for name, stats in entry["policies"].items() if "lookahead" in stats])
               for entry in results]  # results put together by hand (examples/) may lack the count
    if any(pairs for _, pairs in counted):
        lines.append("Look-ahead: simulator forks per decision, counted by the harness (none for a rule or a learned "
                     "policy).")
        for scenario, pairs in counted:
            cells = []
            for name, stats in pairs:
                forks = sum(r["forks"] for r in stats["per_replication"])
                cells.append(f"{name} {format_lookahead({'forks': forks, 'forks_per_decision': stats['lookahead']})}")
            if cells:
                lines.append(f"  {scenario}: " + ", ".join(cells) + ".")
        lines.append("")
    for entry in results:
        for name, stats in entry["policies"].items():
            if "fallback_rate" in stats:
                reps = stats["per_replication"]
                lines.append(
                    f"{entry['scenario']} {name}: fell back to STD in {sum(r['fallbacks'] for r in reps)} of "
                    f"{sum(r['decisions'] for r in reps)} decisions ({100 * stats['fallback_rate']:.1f}%)."
                )
    lines.append("Mean over (sample standard deviation, ddof=1) across the replications.")
    if others:
        names = ", ".join(repr(o) for o in others)
        lines.append(f"Diff. = {base!r} - other ({names}), per seed (paired): mean over (std).")
        lines.append(f"Diff. % = 100 x Diff. / mean of {base!r}; 95% CI of the mean Diff.: Student t, n-1 df.")
    if lifelong:
        from warehouse_marl.core.measures import PRIMARY_MEASURES

        marked = sorted({entry["primary"] for entry in lifelong if entry.get("primary") in PRIMARY_MEASURES})
        better = ", ".join(f"{name}: {PRIMARY_MEASURES[name]} is better" for name in marked)
        lines.append(f"{PRIMARY_MARK.strip()} the scenario's primary measure, the one it is ranked by ({better}).")
    return "\n".join(lines) + "\n"
