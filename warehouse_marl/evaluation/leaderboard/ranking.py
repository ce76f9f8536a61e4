"""Ranking the entries of a leaderboard, and the numbers its tables and chart show next to the score.

An entry's **score** is the mean, over the scenarios, of its mean makespan
divided by STD's mean makespan on the same seeds. Lower is better; STD scores
1.000. Two more things are shown, neither of which changes the ranking:

- **look-ahead**: the simulator forks per decision that the harness counted
  while the policy ran (``lookahead`` in the entry). A rule or a learned policy
  makes none ("none"); a policy that plans through the simulator uses a model
  of the future that a deployed dispatcher does not have, and the board says so.
- **the lower bound and the gap closed**: where the shipped bounds file
  (:mod:`warehouse_marl.evaluation.bounds`) has a proven lower bound on
  makespan for every seed of a scenario (the traffic-free optimum), each
  entry's **gap closed** = (STD's mean makespan - the entry's) / (STD's - the
  mean bound): 0% for STD, 100% at the bound.
- **the best-known solutions**: where the shipped best-known file
  (:mod:`warehouse_marl.evaluation.best_known`) has a solution for every seed, the
  mean best-known makespan *with* traffic, an upper bound on the best
  dispatcher's: with the lower bound it brackets the optimum, and each entry's gap
  closed is also given against it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from warehouse_marl.evaluation.leaderboard.store import LeaderboardError
from warehouse_marl.evaluation.runner import gap_closed, lower_bound


def scenario_ids_of(entries: Sequence[dict]) -> list[str]:
    """The scenario ids that appear in any entry, sorted."""
    return sorted({sid for e in entries for sid in e["scenarios"]})


def relative_makespan(block: dict) -> tuple[float, float, float]:
    """``(ratio, ci_low, ci_high)``: mean makespan over STD's on the same seeds, with its 95% CI.

    The interval is the paired difference's, divided by STD's mean (which is
    held fixed): ``1 - (STD - entry) / STD``. NaN where STD's mean is 0 or the
    interval is undefined (one replication).
    """
    d = block["vs_std"]["makespan"]
    std_mean, own = d["std_mean"], block["metrics"]["makespan"]["mean"]
    if not std_mean:
        return math.nan, math.nan, math.nan
    ratio = own / std_mean
    if d["ci_low"] is None or d["ci_high"] is None:
        return ratio, math.nan, math.nan
    return ratio, 1.0 - d["ci_high"] / std_mean, 1.0 - d["ci_low"] / std_mean


def rank(entries: Sequence[dict]) -> list[dict]:
    """The entries in ranking order, each as ``{"entry", "score", "per_scenario", "complete"}``.

    ``score`` is the mean over the entry's scenarios of :func:`relative_makespan`
    (lower is better, STD is 1). Entries missing a scenario that others have
    (``complete`` false) rank after the complete ones; ties go by name.
    """
    sids = scenario_ids_of(entries)
    ranked = []
    for entry in entries:
        per = {sid: relative_makespan(entry["scenarios"][sid]) for sid in sids if sid in entry["scenarios"]}
        ratios = [r for r, _, _ in per.values()]
        score = math.nan if not ratios or any(math.isnan(r) for r in ratios) else math.fsum(ratios) / len(ratios)
        ranked.append({"entry": entry, "score": score, "per_scenario": per, "complete": len(per) == len(sids)})
    ranked.sort(key=lambda r: (not r["complete"], math.isnan(r["score"]), r["score"] if not math.isnan(r["score"])
                               else 0.0, r["entry"]["name"]))
    return ranked


def lower_bounds(entries: Sequence[dict], bounds_path: str | Path | None = None) -> dict[str, float | None]:
    """Per scenario of the entries, the mean shipped lower bound on makespan over their seeds, or ``None``.

    The seeds are the entries' (one seed set for all, :func:`check_compatible`).
    ``None`` where the bounds file (default: the shipped ``maps/bounds.json``)
    is missing or lacks a bound for one of the seeds.

    Raises:
        LeaderboardError: The bounds file exists but is malformed.
    """
    out: dict[str, float | None] = {}
    for sid in scenario_ids_of(entries):
        block = next(e["scenarios"][sid] for e in entries if sid in e["scenarios"])
        try:
            bound = lower_bound(sid, [r["seed"] for r in block["per_replication"]], bounds_path)
        except ValueError as exc:
            raise LeaderboardError(f"the lower bounds cannot be read: {exc}") from None
        out[sid] = None if bound is None else bound["mean"]
    return out


def best_known_means(entries: Sequence[dict], path: str | Path | None = None) -> dict[str, float | None]:
    """Per scenario of the entries, the mean shipped best-known makespan over their seeds, or ``None`` where the
    best-known file (default: the shipped ``maps/best_known.json``) lacks one of the seeds or the scenario.

    Raises:
        LeaderboardError: The best-known file exists but is malformed.
    """
    from warehouse_marl.evaluation.best_known import BestKnownError, seed_best_known
    from warehouse_marl.evaluation.leaderboard.schema import _registered

    out: dict[str, float | None] = {}
    for sid in scenario_ids_of(entries):
        block = next(e["scenarios"][sid] for e in entries if sid in e["scenarios"])
        seeds = [int(r["seed"]) for r in block["per_replication"]]
        scenario = _registered(sid)
        try:
            table = seed_best_known(scenario, path) if scenario is not None else {}
        except BestKnownError as exc:
            raise LeaderboardError(f"the best-known solutions cannot be read: {exc}") from None
        out[sid] = (math.fsum(table[s]["makespan"] for s in seeds) / len(seeds)
                    if seeds and all(s in table for s in seeds) else None)
    return out


def entry_gap_closed(block: dict, bound: float | None) -> float:
    """An entry's share of the gap between STD and the lower bound closed on one scenario (NaN: undefined).

    ``(STD's mean makespan - the entry's) / (STD's - bound)``, see
    :func:`warehouse_marl.evaluation.runner.gap_closed`.
    """
    std_mean, own = block["vs_std"]["makespan"]["std_mean"], block["metrics"]["makespan"]["mean"]
    if bound is None or std_mean is None or own is None:
        return math.nan
    return gap_closed(std_mean, own, bound)


def format_lookahead(lookahead: dict) -> str:
    """A ``lookahead`` object as a table cell: ``"none"`` without forks, else ``"11.3 forks/decision"``."""
    if not lookahead["forks"]:
        return "none"
    ratio = lookahead["forks_per_decision"]
    return f"{ratio:.1f} forks/decision" if ratio >= 0.1 else f"{ratio:.2g} forks/decision"
