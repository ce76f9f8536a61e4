"""The learning curve of a distillation run: ``learning_curve.png``, drawn from its ``rounds.csv``."""

from __future__ import annotations

import csv
import json
from pathlib import Path


def learning_curve(rounds_csv: Path, out: Path, refit: dict | None = None) -> None:
    """Plot the dev-seed makespan ratio to STD (per scenario and mean) against training wall time, and the
    refit ensemble's (``refit``: its ``wall_s``, ``dev_ratio`` and ``dev_ratios``) as stars."""
    import matplotlib  # slow to import; only the plot needs it

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    with rounds_csv.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return
    wall = [float(r["wall_s"]) / 60 for r in rows]
    fig = Figure(figsize=(7, 4), dpi=110)
    ax = fig.add_subplot()
    per = [json.loads(r["dev_ratios"]) for r in rows]
    for sid in per[0]:
        line, = ax.plot(wall, [p[sid] for p in per], marker=".", alpha=0.6, label=sid)
        if refit is not None:
            ax.plot([refit["wall_s"] / 60], [refit["dev_ratios"][sid]], marker="*", ms=11, color=line.get_color())
    ax.plot(wall, [float(r["dev_ratio"]) for r in rows], marker="o", color="black", label="mean")
    if refit is not None:
        ax.plot([refit["wall_s"] / 60], [refit["dev_ratio"]], marker="*", ms=13, color="black", ls="",
                label=f"refit ensemble of {refit['members']} (stars)")
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("training wall time (min)")
    ax.set_ylabel("mean makespan / STD's (dev seeds)")
    ax.set_title("distilled dispatcher: DAgger rounds of the rollout's labels" + (", then the refit" if refit else ""),
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out)


__all__ = ["learning_curve"]
