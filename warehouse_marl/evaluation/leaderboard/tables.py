"""The leaderboard as tables: Markdown for ``leaderboard/README.md``, plain text for a terminal.

Each track (:mod:`.tracks`) gets its ranking (:func:`~.tracks.rank_track`), then a table per scenario: the paper's
laid out like its Tables 2-5, the lifelong track's with the lifelong measures. Where a scenario has a bound (the
paper's shipped traffic-free makespan bounds; the lifelong bounds of :mod:`warehouse_marl.core.lifelong_bounds`),
the tables get a bound row and each entry's gap closed; without one the column shows "-" and there is no row.
The paper track's tables also get a best-known row (the mean of the shipped best-known makespans with traffic,
:mod:`warehouse_marl.evaluation.best_known`) and, per scenario, each entry's gap closed against it.
Every table shows the compute per decision the harness measured (CPU milliseconds, median and 99th percentile),
and an entry whose policy file is not committed beside the board is marked :data:`UNCOMMITTED_MARK`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from warehouse_marl.evaluation.leaderboard.ranking import best_known_means, entry_gap_closed, format_lookahead
from warehouse_marl.evaluation.leaderboard.schema import _registered
from warehouse_marl.evaluation.leaderboard.tracks import (
    TRACK_SCENARIOS,
    higher_is_better,
    rank_track,
    track_bound_rows,
    track_scenario_ids,
)
from warehouse_marl.evaluation.runner import LIFELONG_MEASURES, MEASURES, gap_closed
from warehouse_marl.evaluation.text_table import text_table

# (measure key, title, unit): the paper's four in the order of its Tables 2-5, then the lifelong ones.
MEASURE_TITLES = {
    "traffic": ("Traffic", "events"),
    "distance": ("Distance", "ft"),
    "makespan": ("Makespan", "time steps"),
    "mft": ("MFT", "time steps"),
    "throughput": ("Throughput", "deliveries/1,000 steps"),
    "flow_mean": ("Flow time", "time steps"),
    "flow_p95": ("Flow time p95", "time steps"),
    "wait_mean": ("Wait", "time steps"),
    "backlog": ("Backlog", "tasks"),
    "utilisation": ("Utilisation", "share"),
    "lost_steps": ("Lost", "AMR-steps"),
}

TRACK_MEASURES = {"paper": MEASURES, "lifelong": ("traffic", *LIFELONG_MEASURES)}
"""The measures of each track's per-scenario tables, in order."""

TRACK_TITLES = {"paper": "Paper track", "lifelong": "Lifelong track"}
"""Each track's heading in the generated README."""

BOUND_LABEL = "lower bound (traffic-free optimum)"
"""The name of the paper tables' bound row."""

BEST_KNOWN_LABEL = "best known (with traffic)"
"""The name of the paper tables' best-known row."""

LIFELONG_BOUND_LABEL = "bound (no dispatcher beats it)"
"""The name of the lifelong tables' bound row."""

UNCOMMITTED_MARK = "\u2020"
"""After an entry's name: its policy file (or weights) with the entry's sha256 is not in ``baselines/``."""

_NONE = "-"  # a cell with nothing to show (no bound, or not applicable to the row)


def _f(value, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return "inf" if isinstance(value, float) and math.isinf(value) else f"{value:.{digits}f}"


def _ci(low, high, digits: int = 2) -> str:
    if low is None or high is None or math.isnan(low) or math.isnan(high):
        return "n/a"
    return f"[{_f(low, digits)}, {_f(high, digits)}]"


def _gap(value: float, bound: float | None) -> str:
    """A gap-closed cell: ``"12.3%"``, ``"-"`` without a bound, ``"n/a"`` where undefined."""
    if bound is None:
        return _NONE
    return "n/a" if math.isnan(value) else f"{100.0 * value:.1f}%"


def _ms(median: float, p99: float | None = None) -> str:
    """A compute cell: CPU ms per decision, ``"0.41"`` or with the 99th percentile ``"0.41 (p99 2.3)"``."""
    def one(v: float) -> str:
        return "n/a" if math.isnan(v) else f"{v:.3g}" if v < 10 else f"{v:.0f}"
    return one(median) if p99 is None else f"{one(median)} (p99 {one(p99)})"


def _label(row: dict) -> str:
    return row["name"] + ("" if row["committed"] else f" {UNCOMMITTED_MARK}")


def _bound_label(track: str) -> str:
    return BOUND_LABEL if track == "paper" else LIFELONG_BOUND_LABEL


def _scenario_description(sid: str) -> str:
    scenario = _registered(sid)
    return scenario.description if scenario is not None else "not a registered scenario"


def _std_primary(entries: Sequence[dict], sid: str) -> tuple[str, float | None]:
    """A scenario's primary measure and STD's mean of it (every entry carries the same one)."""
    block = next(e["scenarios"][sid] for e in entries if sid in e["scenarios"])
    measure = block.get("primary", "makespan")
    return measure, block["vs_std"][measure]["std_mean"]


def _bound_ratio(measure: str, std_mean: float | None, bound: float | None) -> float | None:
    """The bound as an entry's ratio to STD would be (lower is better): ``bound / STD``, or ``STD / bound``."""
    if bound is None or not std_mean or (higher_is_better(measure) and not bound):
        return None
    return std_mean / bound if higher_is_better(measure) else bound / std_mean


def _bound_gap(measure: str, std_mean: float | None, bound: float) -> float:
    """The bound's own gap closed: 100% unless STD is at the bound."""
    if std_mean is None:
        return math.nan
    if higher_is_better(measure):
        return gap_closed(-std_mean, -bound, -bound)
    return gap_closed(std_mean, bound, bound)


def _best_known(entries: Sequence[dict], track: str) -> dict[str, float | None]:
    """Per scenario, the mean best-known makespan (:func:`~.ranking.best_known_means`; paper track only)."""
    return best_known_means(entries) if track == "paper" else {sid: None for sid in track_scenario_ids(entries, track)}


def _reference_row(entries: Sequence[dict], sids: Sequence[str], label: str, values: dict[str, float | None],
                   bounds: dict[str, float | None], gap_of) -> list[str]:
    """An unranked ranking row for reference values per scenario (the bound, the best-known): its score and, per
    scenario, its ratio to STD and ``gap_of(sid, measure, std_mean)`` as the gap closed; "-" where it has none."""
    ratios, per = [], []
    for sid in sids:
        measure, std_mean = _std_primary(entries, sid)
        ratio = _bound_ratio(measure, std_mean, values[sid])
        if ratio is None:
            per += [_NONE, _NONE]
            continue
        ratios.append(ratio)
        per += [_f(ratio, 3), _gap(gap_of(sid, measure, std_mean), bounds[sid])]
    score = _f(math.fsum(ratios) / len(ratios), 3) if len(ratios) == len(sids) else _NONE
    return [_NONE, label, _NONE, score, *per, _NONE, _NONE, _NONE]


def _ranking_table(entries: Sequence[dict], ranked: Sequence[dict], bounds: dict[str, float | None], track: str,
                   best: dict[str, float | None] | None = None) -> tuple[list[str], list[list[str]]]:
    """The ranking's header and rows: the bound row first (if any bound), the best-known row (if any), then the
    entries."""
    sids = track_scenario_ids(entries, track)
    header = ["Rank", "Entry", "Look-ahead", "Score"]
    for sid in sids:
        header += [sid, "gap closed"]
    header += ["ms/decision", "Package", "Date"]
    rows = []
    if any(b is not None for b in bounds.values()):
        rows.append(_reference_row(entries, sids, _bound_label(track), bounds, bounds,
                                   lambda sid, measure, std_mean: _bound_gap(measure, std_mean, bounds[sid])))
    if best and any(b is not None for b in best.values()):
        rows.append(_reference_row(
            entries, sids, BEST_KNOWN_LABEL, best, bounds, lambda sid, measure, std_mean: math.nan
            if bounds[sid] is None else gap_closed(std_mean, best[sid], bounds[sid])))
    for r in ranked:
        e = r["entry"]
        per = []
        for sid in sids:
            p = r["per_scenario"].get(sid)
            if p is None:
                per += ["(not scored)", _NONE]
                continue
            per += [f"{_f(p['ratio'], 3)} {_ci(p['ci_low'], p['ci_high'], 3)}", _gap(p["gap_closed"], bounds[sid])]
        score = _f(r["score"], 3) + ("" if r["complete"] else " (partial)")
        rows.append([str(r["rank"]), _label(r), r["lookahead"], score, *per, _ms(r["ms_per_decision"]),
                     e["package_version"], e["date"][:10]])
    return header, rows


def _scenario_table(entries: Sequence[dict], ranked: Sequence[dict], sid: str, bound: float | None, track: str,
                    best: float | None = None) -> tuple[list[str], list[list[list[str]]]]:
    """One scenario's header and rows; each cell is a list of lines (mean over (std), Diff. over (std) and CI).

    Columns: entry, look-ahead, then per measure of the track (:data:`TRACK_MEASURES`) its mean, Diff. and (paper)
    Diff. %, the gap closed after the primary measure's (paper: then the gap closed against ``best``, the mean
    best-known makespan), and last the CPU ms per decision. The bound row (first, if there is a bound) has the
    mean bound and STD - bound in the primary measure's columns; the best-known row (paper, if ``best``) the same.
    """
    primary, std_mean = _std_primary(entries, sid)
    paper = track == "paper"
    header = ["Entry", "Look-ahead"]
    for m in TRACK_MEASURES[track]:
        title, unit = MEASURE_TITLES[m]
        header += [f"{title} ({unit})", "Diff."] + (["Diff. %"] if paper else [])
        if m == primary:
            header += ["Gap closed"] + (["Gap closed (best-known)"] if paper else [])
    header.append("ms/decision")
    best = best if paper else None
    rows = []
    for is_best, label, value in ((False, _bound_label(track), bound), (True, BEST_KNOWN_LABEL, best)):
        if value is None:
            continue
        row = [[label], [_NONE]]
        for m in TRACK_MEASURES[track]:
            if m != primary:
                row += [[_NONE]] * (3 if paper else 2)
                continue
            diff = None if std_mean is None else std_mean - value
            row += [[_f(value)], [_f(diff)]]
            if paper:
                row.append([_f(None if not std_mean else 100.0 * diff / std_mean)])
            if not is_best:
                row.append([_gap(_bound_gap(primary, std_mean, bound), bound)])
            else:
                row.append([_gap(math.nan if bound is None or std_mean is None else gap_closed(std_mean, best, bound),
                                 bound)])
            if paper:
                row.append([_gap(1.0, best) if is_best else _NONE])
        row.append([_NONE])
        rows.append(row)
    for r in ranked:
        block = r["entry"]["scenarios"].get(sid)
        if block is None:
            continue
        row = [[_label(r)], [format_lookahead(block["lookahead"])]]
        for m in TRACK_MEASURES[track]:
            s, d = block["metrics"][m], block["vs_std"][m]
            row.append([_f(s["mean"]), f"({_f(s['std'])})"])
            row.append([_f(d["mean"]), f"({_f(d['std'])})", _ci(d["ci_low"], d["ci_high"])])
            if paper:
                row.append([_f(d["percent"])])
            if m == primary:
                row.append([_gap(r["per_scenario"][sid]["gap_closed"], bound)])
                if paper:
                    row.append([_gap(entry_gap_closed(block, best), best)])
        p = r["per_scenario"][sid]
        row.append([_ms(p["cpu_ms_median"]), f"(p99 {_ms(p['cpu_ms_p99'])})"])
        rows.append(row)
    return header, rows


def _bound_sentence(bounds: dict[str, float | None], track: str, best: dict[str, float | None] | None = None) -> str:
    if track == "lifelong":
        if not any(b is not None for b in bounds.values()):
            return "Gap closed: \"-\", as these scenarios have no bound (they are not registered)."
        return ("Gap closed, on the primary measure: mean flow time (STD's - the entry's) / (STD's - the bound), "
                "throughput (the entry's - STD's) / (the bound - STD's), on the same seeds: 0% is STD, 100% reaches "
                f"the bound. The {LIFELONG_BOUND_LABEL} row is the mean over the seeds of each seed's bound "
                "(`warehouse_marl/core/lifelong_bounds.py`: a lower bound on mean flow time, an upper bound on "
                "throughput, from the seed's tasks and arrival times alone), its score the floor of any entry's.")
    if not any(b is not None for b in bounds.values()):
        return "Gap closed: \"-\", as no lower bounds on makespan are shipped for these seeds (`maps/bounds.json`)."
    return ("Gap closed = (STD's mean makespan - the entry's) / (STD's - the mean lower bound) on the same seeds: "
            f"0% is STD, 100% reaches the bound. The {BOUND_LABEL} row is the mean over the seeds of the proven "
            "lower bound on each seed's makespan (`maps/bounds.json`; no dispatcher can beat it), its score the "
            "floor of any entry's score; \"-\" where no bound is shipped." + (_BEST_KNOWN_SENTENCE if best and any(
                b is not None for b in best.values()) else ""))


def _score_sentence(track: str, sids: Sequence[str]) -> str:
    if track == "paper":
        return (f"Score = mean over {', '.join(sids)} of (the entry's mean makespan / STD's mean makespan on the same "
                "seeds). Lower is better; STD scores 1.000. Per scenario: that ratio and its 95% confidence interval, "
                "then the gap closed.")
    return (f"Score = mean over {', '.join(sids)} of the entry's ratio to STD on the scenario's primary measure, on "
            "the same seeds: mean flow time, the entry's / STD's; throughput (more is better), STD's / the entry's; "
            "so lower is better on both and STD scores 1.000. Per scenario: that ratio and its 95% confidence "
            "interval (the paired difference's, mapped through the ratio), then the gap closed.")


_BEST_KNOWN_SENTENCE = (
    f" The {BEST_KNOWN_LABEL} row is the mean over the seeds of the least makespan found *with* traffic "
    "(`maps/best_known.json`, `warehouse-marl best-known`: a dispatch that replays to it), so the best possible "
    "dispatch lies between the two rows; Gap closed (best-known) = (STD's mean makespan - the entry's) / (STD's - "
    "the best-known mean): 100% matches the best-known solutions."
)

_LOOKAHEAD_SENTENCE = (
    "Look-ahead = simulator forks per decision, counted by the harness: \"none\" for a rule or a learned policy; "
    "a policy that looks ahead uses the simulator as a model of the future, which a deployed dispatcher does not have."
)

_COMPUTE_SENTENCE = (
    "ms/decision = the CPU milliseconds of the policy's process per decision, measured by the harness from outside "
    "it (the round trip of a request included): in the ranking the mean over the scenarios of each one's median, "
    "in the scenario tables the median and the 99th percentile. It depends on the machine that scored the entry."
)

_UNCOMMITTED_SENTENCE = (
    f"{UNCOMMITTED_MARK} The entry's policy file (or weights) with the sha256 it records is not in `baselines/` "
    "beside this board, so it cannot be re-scored from the repository alone (`warehouse-marl verify`)."
)


def _markdown_table(header: Sequence[str], rows: Sequence[Sequence], align: str) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", align]
    for row in rows:
        lines.append("| " + " | ".join(c if isinstance(c, str) else "<br>".join(c) for c in row) + " |")
    return lines


def render_track_markdown(entries: Sequence[dict], track: str, chart_name: str | None = "chart.png",
                          compute_chart_name: str | None = None, bounds_path: str | Path | None = None,
                          board_dir: str | Path | None = None, level: int = 2) -> str:
    """One track's part of the generated README: its ranking, charts, a table per scenario and the entries.

    Args:
        entries: The track's validated entries.
        track: ``"paper"`` or ``"lifelong"``.
        chart_name: The paired-difference chart's path relative to the README, or ``None`` for none.
        compute_chart_name: The compute chart's path relative to the README, or ``None`` for none.
        bounds_path: The paper's lower-bounds file (default: the shipped one).
        board_dir: The leaderboard folder whose ``baselines/`` marks committed entries (``None``: not checked).
        level: The Markdown heading level of the track's title.

    Raises:
        LeaderboardError: A bounds file exists but is malformed.
    """
    h = "#" * level
    lines = [f"{h} {TRACK_TITLES[track]}", ""]
    if not entries:
        lines += [f"No entries yet. Scored on {', '.join(TRACK_SCENARIOS[track])}.", ""]
        return "\n".join(lines)
    ranked = rank_track(entries, track, bounds_path, board_dir)
    bounds = track_bound_rows(entries, track, bounds_path)
    best = _best_known(entries, track)
    sids = track_scenario_ids(entries, track)
    first = entries[0]
    lines += [
        _score_sentence(track, sids) + f" All entries: the {first['seed_set']} seeds, {first['replications']} "
        "replications per scenario.",
        "",
        " ".join((_bound_sentence(bounds, track, best), _LOOKAHEAD_SENTENCE, _COMPUTE_SENTENCE)),
        "",
    ]
    header, rows = _ranking_table(entries, ranked, bounds, track, best)
    lines += _markdown_table(header, rows, "|---:|---|---|---:|" + "---:|" * (2 * len(sids) + 1) + "---|---|")
    lines.append("")
    if not all(r["committed"] for r in ranked):
        lines += [_UNCOMMITTED_SENTENCE, ""]
    if chart_name:
        lines += [f"![Paired differences to STD with 95% confidence intervals]({chart_name})", ""]
    if compute_chart_name:
        lines += [f"![Score against CPU ms per decision, the Pareto front marked]({compute_chart_name})", ""]
    for sid in sids:
        block0 = next(e["scenarios"][sid] for e in entries if sid in e["scenarios"])
        primary = block0.get("primary", "makespan")
        paper = track == "paper"
        lines += [
            f"{h}# {sid}",
            "",
            f"{_scenario_description(sid)}; map sha256 `{block0['map_sha256'][:12]}`"
            + ("" if paper else f"; ranked by {MEASURE_TITLES[primary][0].lower()} (`{primary}`)")
            + ". Each cell: mean over (sample std). Diff. = STD - entry per seed (paired"
            + (", as in the paper's Tables 2-5" if paper else "")
            + "; positive means the entry has less), over its (std) and the 95% CI of its mean (Student t)"
            + ("; Diff. % = 100 x Diff. / STD's mean" if paper else "")
            + ". Gap closed, look-ahead and ms/decision as in the ranking.",
            "",
        ]
        header, rows = _scenario_table(entries, ranked, sid, bounds[sid], track, best[sid])
        lines += _markdown_table(header, rows, "|---|---|" + "---:|" * (len(header) - 2))
        lines.append("")
    lines += [f"{h}# {TRACK_TITLES[track].split()[0]} entries", "",
              "| Entry | Policy file (sha256) | Weights (sha256) | Wall time | Workers | Limits |",
              "|---|---|---|---:|---:|---|"]
    for r in ranked:
        e = r["entry"]
        weights = "none" if e["weights_file"] is None else f"`{e['weights_file']}` ({e['weights_sha256'][:12]})"
        lim = e["limits"]
        lines.append(
            f"| {_label(r)} | `{e['policy_file']}` ({e['policy_sha256'][:12]}) | {weights} | {e['wall_time_s']:.1f} s "
            f"| {e['workers']} | {lim['decision_s']:g} s/decision, {lim['total_s']:g} s total |"
        )
    lines.append("")
    return "\n".join(lines)


def render_markdown(entries: Sequence[dict], chart_name: str | None = "chart.png",
                    bounds_path: str | Path | None = None, lifelong: Sequence[dict] | None = None,
                    board_dir: str | Path | None = None, compute_charts: bool = False,
                    lifelong_chart_name: str | None = "lifelong/chart.png") -> str:
    """The generated part of ``README.md``: each track's ranking, charts and tables (:func:`render_track_markdown`).

    Args:
        entries: The paper track's validated entries (:func:`~.store.load_entries`).
        chart_name: The paper chart's file name next to the README, or ``None`` for no images at all.
        bounds_path: The lower-bounds file (default: the shipped one; see :func:`~.ranking.lower_bounds`).
        lifelong: The lifelong track's entries (:func:`~.tracks.load_track`); ``None``: no lifelong section.
        board_dir: The leaderboard folder, to mark entries whose policy file is not committed (``None``: no marks).
        compute_charts: Link ``compute-paper.png`` and ``compute-lifelong.png`` next to the README.
        lifelong_chart_name: The lifelong paired-difference chart's path (shown only with ``chart_name``).

    Returns:
        Markdown text ending with a newline.

    Raises:
        LeaderboardError: A bounds file exists but is malformed.
    """
    parts = [render_track_markdown(entries, "paper", chart_name,
                                   "compute-paper.png" if compute_charts and chart_name else None, bounds_path,
                                   board_dir)]
    if lifelong is not None:
        parts.append(render_track_markdown(
            lifelong, "lifelong", lifelong_chart_name if chart_name else None,
            "compute-lifelong.png" if compute_charts and chart_name else None, bounds_path, board_dir))
    return "\n".join(parts)


def _text_track(entries: Sequence[dict], track: str, bounds_path, board_dir) -> list[str]:
    if not entries:
        return [f"{TRACK_TITLES[track]}: no entries yet.", ""]
    ranked = rank_track(entries, track, bounds_path, board_dir)
    sids = track_scenario_ids(entries, track)
    bounds = track_bound_rows(entries, track, bounds_path)
    best = _best_known(entries, track)
    first = entries[0]
    out = [
        (f"{TRACK_TITLES[track]}: {len(entries)} entries; {first['seed_set']} seeds, {first['replications']} "
         "replications per scenario."),
        _score_sentence(track, sids),
        _bound_sentence(bounds, track, best).replace("`", "").replace("*", ""),
        _LOOKAHEAD_SENTENCE,
        _COMPUTE_SENTENCE,
        "",
    ]
    out += text_table(*_ranking_table(entries, ranked, bounds, track, best))
    if not all(r["committed"] for r in ranked):
        out.append(_UNCOMMITTED_SENTENCE.replace("`", ""))
    out.append("")
    for sid in sids:
        header, cells = _scenario_table(entries, ranked, sid, bounds[sid], track, best[sid])
        rows = []
        for row in cells:
            depth = max(len(c) for c in row)
            for k in range(depth):
                rows.append([c[k] if k < len(c) else "" for c in row])
        out.append(f"{sid}: mean over (std); Diff. = STD - entry (paired) over (std) and its 95% CI"
                   + ("; Diff. % of STD's mean" if track == "paper" else ""))
        out += text_table(header, rows)
        out.append("")
    return out


def render_text(entries: Sequence[dict], bounds_path: str | Path | None = None,
                lifelong: Sequence[dict] | None = None, board_dir: str | Path | None = None) -> str:
    """The leaderboard as plain text for a terminal: per track, the ranking, then a table per scenario.

    Per scenario, each entry takes three lines like the paper's tables: means, (stds), and the 95% CI of each
    paired Diff. (STD - entry). The bound rows, the gap closed, the compute and the marks are as in
    :func:`render_markdown`; ``lifelong`` ``None`` prints the paper track only.

    Raises:
        LeaderboardError: A bounds file exists but is malformed.
    """
    if not entries and not lifelong:
        return "No entries yet.\n"
    out = _text_track(entries, "paper", bounds_path, board_dir)
    if lifelong is not None:
        out += _text_track(lifelong, "lifelong", bounds_path, board_dir)
    return "\n".join(out)
