"""A training run's logs: ``episodes.csv``, ``eval.csv`` and their plot, ``figure3.png``."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

EPISODE_FIELDS = ("episode", "timesteps", "outcome", "steps", "obstacle_hits", "traffic")  # episodes.csv
EVAL_FIELDS = ("timesteps", "episodes", "requests", "success", "conflict", "timeout", "mean_steps",
               "passes")  # eval.csv


def append_csv(path: Path, fields: Sequence[str], rows: Iterable[dict]) -> None:
    """Append ``rows`` to the CSV file ``path``, writing the header ``fields`` first if the file is new."""
    new = not path.exists()
    with path.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        if new:
            writer.writeheader()
        writer.writerows(rows)


def figure3(episodes_csv: Path, out: Path, title: str, window: int | None = None) -> None:
    """Success, obstacle, conflict and traffic rates per ``window`` training episodes (the paper's Figure 3).

    ``window`` defaults to the paper's 1000 for runs of 20,000 episodes or more, else about a twentieth of the run.
    """
    import matplotlib  # slow to import, and only the end of a run needs it

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    with episodes_csv.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return
    outcome = np.array([r["outcome"] for r in rows])
    obstacle = np.array([int(r["obstacle_hits"]) > 0 for r in rows])
    traffic = np.array([int(r["traffic"]) > 0 for r in rows])
    if window is None:
        window = 1000 if len(rows) >= 20_000 else max(1, len(rows) // 20)
    n = len(rows) // window
    if n == 0:
        window, n = 1, len(rows)
    x = (np.arange(n) + 1) * window
    series = {
        "success": (outcome == "success"),
        "obstacle": obstacle,
        "conflict": (outcome == "conflict"),
        "traffic": traffic,
    }
    fig = Figure(figsize=(7, 4), dpi=110)
    ax = fig.add_subplot()
    for label, values in series.items():
        rates = values[: n * window].reshape(n, window).mean(axis=1) * 100
        ax.plot(x, rates, label=f"{label} rate")
    ax.set_xlabel("training episodes")
    ax.set_ylabel(f"% of episodes (per {window})")
    ax.set_ylim(0, 100)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="center right")
    fig.tight_layout()
    fig.savefig(out)
