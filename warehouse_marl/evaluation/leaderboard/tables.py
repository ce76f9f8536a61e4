"""The leaderboard as tables: Markdown for ``leaderboard/README.md``, plain text for a terminal.

Both show the ranking (:mod:`.ranking`), then a table per scenario laid out
like the paper's Tables 2-5. Where the shipped bounds file has a proven lower
bound on makespan for every seed of a scenario, the tables get a "lower bound"
row with its mean and each entry's gap closed; without bounds the column shows
"-" and there is no row.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from warehouse_marl.evaluation.leaderboard.ranking import (
    entry_gap_closed,
    format_lookahead,
    lower_bounds,
    rank,
    scenario_ids_of,
)
from warehouse_marl.evaluation.leaderboard.schema import _registered
from warehouse_marl.evaluation.runner import MEASURES, gap_closed
from warehouse_marl.evaluation.text_table import text_table

# (measure key, title, unit) in the order of the paper's Tables 2-5.
MEASURE_TITLES = {
    "traffic": ("Traffic", "events"),
    "distance": ("Distance", "ft"),
    "makespan": ("Makespan", "time steps"),
    "mft": ("MFT", "time steps"),
}

BOUND_LABEL = "lower bound (traffic-free optimum)"
"""The name of the tables' lower-bound row."""

_NONE = "-"  # a cell with nothing to show (no bound shipped, or not applicable to the row)


def _f(value, digits: int = 2) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _ci(low, high, digits: int = 2) -> str:
    if low is None or high is None or math.isnan(low) or math.isnan(high):
        return "n/a"
    return f"[{low:.{digits}f}, {high:.{digits}f}]"


def _gap(value: float, bound: float | None) -> str:
    """A gap-closed cell: ``"12.3%"``, ``"-"`` without a bound, ``"n/a"`` where undefined."""
    if bound is None:
        return _NONE
    return "n/a" if math.isnan(value) else f"{100.0 * value:.1f}%"


def _scenario_description(sid: str) -> str:
    scenario = _registered(sid)
    return scenario.description if scenario is not None else "not a registered scenario"


def _std_makespan(entries: Sequence[dict], sid: str) -> float | None:
    """STD's mean makespan on a scenario (every entry carries the same one)."""
    block = next(e["scenarios"][sid] for e in entries if sid in e["scenarios"])
    return block["vs_std"]["makespan"]["std_mean"]


def _ranking_table(entries: Sequence[dict], ranked: Sequence[dict], bounds: dict[str, float | None]
                   ) -> tuple[list[str], list[list[str]]]:
    """The ranking's header and rows: the bound row first (if any bound is shipped), then the entries."""
    sids = scenario_ids_of(entries)
    header = ["Rank", "Entry", "Look-ahead", "Score"]
    for sid in sids:
        header += [sid, "gap closed"]
    header += ["Package", "Date"]
    rows = []
    if any(b is not None for b in bounds.values()):
        ratios, per = [], []
        for sid in sids:
            std_mean, bound = _std_makespan(entries, sid), bounds[sid]
            if bound is None or not std_mean:
                per += [_NONE, _NONE]
                continue
            ratios.append(bound / std_mean)
            per += [_f(bound / std_mean, 3), _gap(gap_closed(std_mean, bound, bound), bound)]
        score = _f(math.fsum(ratios) / len(ratios), 3) if len(ratios) == len(sids) else _NONE
        rows.append([_NONE, BOUND_LABEL, _NONE, score, *per, _NONE, _NONE])
    for i, r in enumerate(ranked, 1):
        e = r["entry"]
        per = []
        for sid in sids:
            if sid in r["per_scenario"]:
                ratio, lo, hi = r["per_scenario"][sid]
                per += [f"{_f(ratio, 3)} {_ci(lo, hi, 3)}", _gap(entry_gap_closed(e["scenarios"][sid], bounds[sid]),
                                                                   bounds[sid])]
            else:
                per += ["(not scored)", _NONE]
        score = _f(r["score"], 3) + ("" if r["complete"] else " (partial)")
        rows.append([str(i), e["name"], format_lookahead(e["lookahead"]), score, *per, e["package_version"],
                     e["date"][:10]])
    return header, rows


def _scenario_table(entries: Sequence[dict], ranked: Sequence[dict], sid: str, bound: float | None
                    ) -> tuple[list[str], list[list[list[str]]]]:
    """One scenario's header and rows; each cell is a list of lines (mean over (std), Diff. over (std) and CI).

    Columns: entry, look-ahead, then per measure its mean, Diff. and Diff. %,
    with the gap closed after makespan's. The bound row (first, if a bound is
    shipped) has the mean bound and STD - bound in the makespan columns.
    """
    header = ["Entry", "Look-ahead"]
    for m in MEASURES:
        title, unit = MEASURE_TITLES[m]
        header += [f"{title} ({unit})", "Diff.", "Diff. %"] + (["Gap closed"] if m == "makespan" else [])
    rows = []
    std_mean = _std_makespan(entries, sid)
    if bound is not None:
        row = [[BOUND_LABEL], [_NONE]]
        for m in MEASURES:
            if m != "makespan":
                row += [[_NONE], [_NONE], [_NONE]]
                continue
            diff = None if std_mean is None else std_mean - bound
            percent = None if not std_mean else 100.0 * diff / std_mean
            closed = math.nan if std_mean is None else gap_closed(std_mean, bound, bound)  # 100% unless STD is optimal
            row += [[_f(bound)], [_f(diff)], [_f(percent)], [_gap(closed, bound)]]
        rows.append(row)
    for r in ranked:
        block = r["entry"]["scenarios"].get(sid)
        if block is None:
            continue
        row = [[r["entry"]["name"]], [format_lookahead(block["lookahead"])]]
        for m in MEASURES:
            s, d = block["metrics"][m], block["vs_std"][m]
            row.append([_f(s["mean"]), f"({_f(s['std'])})"])
            row.append([_f(d["mean"]), f"({_f(d['std'])})", _ci(d["ci_low"], d["ci_high"])])
            row.append([_f(d["percent"])])
            if m == "makespan":
                row.append([_gap(entry_gap_closed(block, bound), bound)])
        rows.append(row)
    return header, rows


def _bound_sentence(bounds: dict[str, float | None]) -> str:
    if not any(b is not None for b in bounds.values()):
        return "Gap closed: \"-\", as no lower bounds on makespan are shipped for these seeds (`maps/bounds.json`)."
    return ("Gap closed = (STD's mean makespan - the entry's) / (STD's - the mean lower bound) on the same seeds: "
            f"0% is STD, 100% reaches the bound. The {BOUND_LABEL} row is the mean over the seeds of the proven "
            "lower bound on each seed's makespan (`maps/bounds.json`; no dispatcher can beat it), its score the "
            "floor of any entry's score; \"-\" where no bound is shipped.")


_LOOKAHEAD_SENTENCE = (
    "Look-ahead = simulator forks per decision, counted by the harness: \"none\" for a rule or a learned policy; "
    "a policy that looks ahead uses the simulator as a model of the future, which a deployed dispatcher does not have."
)


def render_markdown(entries: Sequence[dict], chart_name: str | None = "chart.png",
                    bounds_path: str | Path | None = None) -> str:
    """The generated part of ``README.md``: the ranking, the chart and a table per scenario.

    Args:
        entries: Validated entries (:func:`load_entries`).
        chart_name: The chart's file name next to the README, or ``None`` for no image.
        bounds_path: The lower-bounds file (default: the shipped one; see :func:`lower_bounds`).

    Returns:
        Markdown text ending with a newline.

    Raises:
        LeaderboardError: The bounds file exists but is malformed.
    """
    ranked = rank(entries)
    sids = scenario_ids_of(entries)
    lines = ["## Ranking", ""]
    if not entries:
        lines += ["No entries yet.", ""]
        return "\n".join(lines)
    bounds = lower_bounds(entries, bounds_path)
    first = entries[0]
    lines += [
        f"Score = mean over {', '.join(sids)} of (the entry's mean makespan / STD's mean makespan on the same seeds). "
        "Lower is better; STD scores 1.000. Per scenario: that ratio and its 95% confidence interval, then the gap "
        f"closed. All entries: the {first['seed_set']} seeds, {first['replications']} replications per scenario.",
        "",
        _bound_sentence(bounds) + " " + _LOOKAHEAD_SENTENCE,
        "",
    ]
    header, rows = _ranking_table(entries, ranked, bounds)
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|---:|---|---|---:|" + "---:|" * (2 * len(sids)) + "---|---|")
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    lines.append("")
    if chart_name:
        lines += [f"![Paired differences to STD with 95% confidence intervals]({chart_name})", ""]
    for sid in sids:
        block0 = next(e["scenarios"][sid] for e in entries if sid in e["scenarios"])
        lines += [
            f"### {sid}",
            "",
            f"{_scenario_description(sid)}; map sha256 `{block0['map_sha256'][:12]}`. Each cell: mean over "
            "(sample std). Diff. = STD - entry per seed (paired, as in the paper's Tables 2-5; positive means the "
            "entry has less), over its (std) and the 95% CI of its mean (Student t); Diff. % = 100 x Diff. / "
            "STD's mean. Gap closed and look-ahead as in the ranking.",
            "",
        ]
        header, rows = _scenario_table(entries, ranked, sid, bounds[sid])
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|---|---|" + "---:|" * (len(header) - 2))
        for row in rows:
            lines.append("| " + " | ".join("<br>".join(c) for c in row) + " |")
        lines.append("")
    lines += ["### Entries", "", "| Entry | Policy file (sha256) | Weights (sha256) | Wall time | Workers | Limits |",
              "|---|---|---|---:|---:|---|"]
    for r in ranked:
        e = r["entry"]
        weights = "none" if e["weights_file"] is None else f"`{e['weights_file']}` ({e['weights_sha256'][:12]})"
        lim = e["limits"]
        lines.append(
            f"| {e['name']} | `{e['policy_file']}` ({e['policy_sha256'][:12]}) | {weights} | {e['wall_time_s']:.1f} s "
            f"| {e['workers']} | {lim['decision_s']:g} s/decision, {lim['total_s']:g} s total |"
        )
    lines.append("")
    return "\n".join(lines)


def render_text(entries: Sequence[dict], bounds_path: str | Path | None = None) -> str:
    """The leaderboard as plain text for a terminal: the ranking, then a table per scenario.

    Per scenario, each entry takes three lines like the paper's tables: means,
    (stds), and the 95% CI of each paired Diff. (STD - entry). The lower-bound
    row and the gap closed are as in :func:`render_markdown`.

    Raises:
        LeaderboardError: The bounds file exists but is malformed.
    """
    if not entries:
        return "No entries yet.\n"
    ranked = rank(entries)
    sids = scenario_ids_of(entries)
    bounds = lower_bounds(entries, bounds_path)
    first = entries[0]
    out = [
        f"Leaderboard: {len(entries)} entries; {first['seed_set']} seeds, {first['replications']} replications per "
        "scenario.",
        "Score = mean over the scenarios of (mean makespan / STD's mean makespan on the same seeds); lower is "
        "better, STD = 1.000.",
        _bound_sentence(bounds).replace("`", ""),
        _LOOKAHEAD_SENTENCE,
        "",
    ]
    out += text_table(*_ranking_table(entries, ranked, bounds))
    out.append("")
    for sid in sids:
        header, cells = _scenario_table(entries, ranked, sid, bounds[sid])
        rows = []
        for row in cells:
            depth = max(len(c) for c in row)
            for k in range(depth):
                rows.append([c[k] if k < len(c) else "" for c in row])
        out.append(f"{sid}: mean over (std); Diff. = STD - entry (paired) over (std) and its 95% CI; "
                   "Diff. % of STD's mean")
        out += text_table(header, rows)
        out.append("")
    return "\n".join(out)
