"""The leaderboard's charts: each entry's paired difference to STD with its 95% CI (``chart.png``, per track's
folder), and per track the score against the compute per decision (``compute-paper.png``, ``compute-lifelong.png``).

matplotlib is imported when a chart is drawn, not with the leaderboard, so
reading and printing a leaderboard does not load it.
"""

from __future__ import annotations

import io
import math
from typing import Sequence

from warehouse_marl.evaluation.leaderboard.pareto import pareto_front
from warehouse_marl.evaluation.leaderboard.tables import MEASURE_TITLES
from warehouse_marl.evaluation.leaderboard.tracks import rank_track, track_scenario_ids
from warehouse_marl.evaluation.runner import MEASURES

CHART_MEASURES = {"paper": MEASURES, "lifelong": ("flow_mean", "throughput", "wait_mean", "traffic")}
"""The rows of each track's paired-difference chart (:func:`render_chart`)."""


def render_chart(entries: Sequence[dict]) -> bytes:
    """A PNG: per measure and scenario, each entry's change vs STD in % with its 95% CI.

    The change is ``100 * (entry - STD) / STD``, from the paired difference
    (negative: the entry has less, which is better for every measure but
    throughput). The entries are one track's: the paper's four measures, or
    the lifelong :data:`CHART_MEASURES`. Drawn with matplotlib's Agg canvas
    directly (no pyplot, no global backend change).
    """
    # Imported here so that loading the leaderboard (and the command line) does not load matplotlib.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    track = entries[0].get("track", "paper") if entries else "paper"
    ranked = rank_track(entries, track)
    sids = track_scenario_ids(entries, track)
    names = [r["entry"]["name"] for r in ranked]
    if not entries:
        fig = Figure(figsize=(6, 1.5), dpi=100)
        FigureCanvasAgg(fig)
        fig.text(0.5, 0.5, "No entries yet", ha="center", va="center")
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", metadata={"Software": None})
        return buffer.getvalue()
    measures = CHART_MEASURES[track]
    n_rows, n_cols = len(measures), max(1, len(sids))
    height = 1.2 + len(measures) * (0.6 + 0.32 * max(1, len(names)))
    fig = Figure(figsize=(4.2 * n_cols + 1.2, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, n_cols, squeeze=False, sharey=True)
    for i, m in enumerate(measures):
        for j in range(n_cols):
            ax = axes[i][j]
            if j >= len(sids):
                ax.set_visible(False)
                continue
            sid = sids[j]
            xs, lows, highs, ys = [], [], [], []
            for y, r in enumerate(ranked):
                block = r["entry"]["scenarios"].get(sid)
                if block is None:
                    continue
                d = block["vs_std"][m]
                if not d["std_mean"] or d["mean"] is None:
                    continue
                x = -100.0 * d["mean"] / d["std_mean"]
                lo = -100.0 * d["ci_high"] / d["std_mean"] if d["ci_high"] is not None else x
                hi = -100.0 * d["ci_low"] / d["std_mean"] if d["ci_low"] is not None else x
                xs.append(x)
                lows.append(x - lo)
                highs.append(hi - x)
                ys.append(y)
            ax.axvline(0.0, color="0.6", linewidth=1)
            if xs:
                ax.errorbar(xs, ys, xerr=[lows, highs], fmt="o", color="tab:blue", ecolor="tab:blue", capsize=3)
            ax.set_yticks(range(len(names)), names)
            ax.set_ylim(len(names) - 0.5, -0.5)
            title = MEASURE_TITLES[m][0]
            ax.set_title(f"{sid}: {title}", fontsize=10)
            ax.grid(axis="x", color="0.9")
            if i == n_rows - 1:
                ax.set_xlabel("change vs STD, % (95% CI)")
    note = "" if "throughput" not in measures else "; more throughput is better"
    fig.suptitle(f"Paired difference to STD on the same seeds (negative = less than STD{note})", fontsize=11)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()


def _label_offsets(xs: Sequence[float], ys: Sequence[float], names: Sequence[str],
                   size: tuple[float, float] = (470.0, 270.0)) -> list[int]:
    """The vertical offset in points of each point's label in the compute chart, so that no two labels overprint.

    Each label starts 5 points right of its point; the first offset of 4, -8, 16, -20, 28, ... points whose box
    (about 4.5 points a character wide, 8 high) meets no box placed before it is taken. ``size`` is the plot
    area in points (x on a log scale), enough to tell which labels would meet.
    """
    lx = [math.log10(x) for x in xs]
    span_x, span_y = (max(lx) - min(lx)) or 1.0, (max(ys) - min(ys)) or 1.0
    placed: list[tuple[float, float, float, float]] = []
    offsets: list[int] = []
    for x, y, name in zip(lx, ys, names):
        px, py = (x - min(lx)) / span_x * size[0] + 5, (y - min(ys)) / span_y * size[1]
        for k in range(12):
            dy = 4 + 12 * ((k + 1) // 2) * (1 if k % 2 == 0 else -1)
            box = (px, py + dy, px + 4.5 * len(name), py + dy + 8)
            if not any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3] for b in placed):
                break
        placed.append(box)
        offsets.append(dy)
    return offsets


def render_compute_chart(ranked: Sequence[dict], track: str) -> bytes:
    """A PNG: each entry's score against its CPU milliseconds per decision (log x), the Pareto front marked.

    ``ranked`` are :func:`~.tracks.rank_track` rows of ``track``. Lower is better on both axes; the front
    (:func:`~.pareto.pareto_front`: no entry is better on both) is drawn as filled points joined by a step line,
    the others hollow; every point is labelled with its entry's name. Rows without a score or a positive
    compute are left out (a log axis has no 0). Drawn with matplotlib's Agg canvas directly, as :func:`render_chart`.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    points = [(r["ms_per_decision"], r["score"], r["name"]) for r in ranked
              if math.isfinite(r["score"]) and math.isfinite(r["ms_per_decision"]) and r["ms_per_decision"] > 0]
    title = f"{track} track: score against compute per decision"
    if not points:
        fig = Figure(figsize=(6, 1.5), dpi=100)
        FigureCanvasAgg(fig)
        fig.text(0.5, 0.5, f"{title}: no entries yet", ha="center", va="center")
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", metadata={"Software": None})
        return buffer.getvalue()
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    front = pareto_front(xs, ys)
    fig = Figure(figsize=(7.5, 5.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    on = sorted((x, y) for x, y, f in zip(xs, ys, front) if f)
    if on:
        ax.step([x for x, _ in on], [y for _, y in on], where="post", color="tab:orange", linewidth=1.2,
                label="Pareto front (no entry better on both)")
    ax.scatter([x for x, f in zip(xs, front) if f], [y for y, f in zip(ys, front) if f], color="tab:orange",
               zorder=3)
    ax.scatter([x for x, f in zip(xs, front) if not f], [y for y, f in zip(ys, front) if not f],
               facecolors="none", edgecolors="tab:blue", zorder=3)
    for (x, y, name), dy in zip(points, _label_offsets(xs, ys, [p[2] for p in points])):
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(5, dy), fontsize=8)
    ax.axhline(1.0, color="0.6", linewidth=1)
    ax.set_xscale("log")
    ax.set_xlabel("CPU ms per decision (median, mean over the scenarios; log scale)")
    ax.set_ylabel("score (ratio to STD; lower is better)")
    ax.set_title(title, fontsize=11)
    ax.grid(color="0.9")
    if on:
        ax.legend(fontsize=8, loc="best")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()
