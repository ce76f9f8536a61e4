"""The site's pictures drawn here: an entry's per-seed scatter against STD and a scenario's map; and STD's per-seed
rows they need (run in-process on the official seeds, cached).

matplotlib draws on its Agg canvas directly (no pyplot, no global backend change), as the leaderboard's chart does.
"""

from __future__ import annotations

import io
import json
import math
import warnings
from pathlib import Path
from typing import Sequence

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation.site.cache import cache_key, cached

MEASURE_LABELS = {
    "makespan": "makespan (time steps)",
    "flow_mean": "mean flow time (time steps)",
    "throughput": "throughput (deliveries per 1,000 steps)",
}
"""Axis labels of the primary measures."""


def _figure(width: float, height: float, layout: str | None = None):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _png(fig) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", metadata={"Software": None})
    return buffer.getvalue()


def std_rows(sid: str, replications: int, cache_dir: Path | None) -> list[dict]:
    """STD's per-replication rows on the first ``replications`` official seeds of ``sid`` (trusted, in-process).

    Cached under ``cache_dir`` by the scenario's map and rules hashes, the seeds and the package version.
    """
    from warehouse_marl.evaluation.runner import evaluate

    scenario = get_scenario(sid)
    key = cache_key("std-rows", sid, scenario.map_sha256, scenario.config_sha256, replications)

    def make() -> bytes:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a truncated STD replication is still STD's number
            result = evaluate([scenario], ["std"], replications, "official", 1, progress=False)
        return json.dumps(result[0]["policies"]["std"]["per_replication"]).encode("utf-8")

    return json.loads(cached(cache_dir, f"{key}.json", make))


def per_seed_scatter(entry: dict, sids: Sequence[str], std: dict[str, list[dict]]) -> bytes:
    """A PNG: per scenario, the entry's primary measure on each seed against STD's on the same seed.

    The diagonal is "as STD"; for makespan and flow time a point below it is better than STD on that seed, for
    throughput a point above it.
    """
    sids = [sid for sid in sids if sid in entry["scenarios"]]
    cols = min(3, max(1, len(sids)))  # rows of three panels at most
    rows = max(1, math.ceil(len(sids) / cols))
    width, height = 3.3 * cols + 0.4, 3.5 * rows
    fig = _figure(width, height)
    if not sids:
        fig.text(0.5, 0.5, "not scored on this track's scenarios", ha="center", va="center")
        return _png(fig)
    # Fixed margins rather than a constrained layout: as good for a grid of square panels, and several times faster.
    fig.subplots_adjust(left=0.7 / width, right=1 - 0.15 / width, bottom=0.5 / height, top=1 - 0.35 / height,
                        wspace=0.45, hspace=0.45)
    grid = fig.subplots(rows, cols, squeeze=False)
    axes = [ax for line in grid for ax in line]
    for ax in axes[len(sids):]:
        ax.set_visible(False)
    for ax, sid in zip(axes, sids):
        measure = get_scenario(sid).primary
        own = {r["seed"]: r[measure] for r in entry["scenarios"][sid]["per_replication"]}
        pairs = [(r[measure], own[r["seed"]]) for r in std[sid] if r["seed"] in own
                 and r[measure] is not None and own[r["seed"]] is not None]
        xs, ys = [p[0] for p in pairs], [p[1] for p in pairs]
        if pairs:
            low, high = min(xs + ys), max(xs + ys)
            pad = 0.04 * (high - low or 1.0)
            ax.plot([low - pad, high + pad], [low - pad, high + pad], color="0.6", linewidth=1, label="= STD")
            ax.scatter(xs, ys, s=10, color="tab:blue", alpha=0.7, label=entry["name"])
            ax.set_xlim(low - pad, high + pad)
            ax.set_ylim(low - pad, high + pad)
            ax.set_aspect("equal")
        better = sum((y > x) if measure == "throughput" else (y < x) for x, y in pairs)
        ax.set_title(f"{sid}: better on {better} of {len(pairs)} seeds", fontsize=9)
        label = MEASURE_LABELS.get(measure, measure)
        ax.set_xlabel(f"STD: {label}", fontsize=8)
        ax.set_ylabel(f"{entry['name']}: {measure}", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(color="0.92")
    return _png(fig)


def map_png(sid: str, scale: int = 3) -> bytes:
    """A PNG of a scenario's map at the start of its first official seed (AMRs and the tasks then waiting)."""
    from PIL import Image

    from warehouse_marl.core.seeds import seeds_for
    from warehouse_marl.render.rgb import render_simulation

    scenario = get_scenario(sid)
    sim = scenario.simulation(int(seeds_for(sid, "official", 1)[0]))
    sim.advance(until=sim.time)
    image = render_simulation(sim, scale=scale)
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG")
    return buffer.getvalue()


def fmt(value, digits: int = 2) -> str:
    """A number for a table cell: ``"n/a"`` for ``None`` or NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}f}"


__all__ = ["MEASURE_LABELS", "fmt", "map_png", "per_seed_scatter", "std_rows"]
