"""The board's two tracks: where each keeps its entries, what it ranks by, and whether an entry's files are committed.

- **paper**: S1A2, S2A3 and S2A4 (``scenario_ids("paper")``), ranked by makespan relative to STD (:mod:`.ranking`),
  entries in ``DIRECTORY/entries/``;
- **lifelong**: the six lifelong scenarios on the S1 and S2 maps (:data:`TRACK_SCENARIOS`), each ranked by its
  primary measure relative to STD (mean flow time: entry / STD; throughput, where higher is better: STD / entry,
  so that lower is better on both), entries in ``DIRECTORY/lifelong/entries/``. The W500 scenarios are not on
  the board (the harness runs them on the slow Python engine).

:func:`rank_track` ranks either track the same way: the score is the mean over the track's scenarios of that
ratio, each with the 95% interval of the paired difference mapped through it, the gap closed against the
scenario's bound (paper: the shipped traffic-free makespan bounds; lifelong:
:mod:`warehouse_marl.core.lifelong_bounds` on the entry's seeds), and the compute per decision the harness
measured (``scenarios[ID].compute``).
"""

from __future__ import annotations

import functools
import hashlib
import math
from pathlib import Path
from typing import Sequence

from warehouse_marl.core.measures import PRIMARY_MEASURES
from warehouse_marl.core.scenarios import TRACKS, scenario_ids
from warehouse_marl.evaluation.leaderboard.ranking import format_lookahead, lower_bounds, scenario_ids_of
from warehouse_marl.evaluation.leaderboard.schema import TRACK_FOLDERS, _registered, block_primary
from warehouse_marl.evaluation.leaderboard.store import LeaderboardError, load_entries
from warehouse_marl.evaluation.runner import gap_closed

TRACK_SCENARIOS: dict[str, tuple[str, ...]] = {
    "paper": tuple(scenario_ids("paper")),
    "lifelong": ("S1A3-P85-v0", "S2A4-P70-v0", "S2A4-P85-v0", "S2A4-P95-v0", "S2A8-P85B-v0", "S2A8-K12-v0"),
}
"""The scenario ids each track ranks (what ``make leaderboard`` scores every baseline on)."""

COMPUTE_COLUMNS = ("cpu_ms_median", "cpu_ms_p99", "wall_ms_median", "wall_ms_p99")
"""The compute fields copied into each :func:`rank_track` row's ``per_scenario[ID]``."""


def _check_track(track: str) -> None:
    if track not in TRACKS:
        raise ValueError(f"unknown track {track!r}; valid: {', '.join(TRACKS)}")


def track_dir(directory: str | Path, track: str) -> Path:
    """A track's folder inside a leaderboard folder (its entries are in ``<track_dir>/entries/``).

    paper: ``DIRECTORY``; lifelong: ``DIRECTORY/lifelong``.

    Raises:
        ValueError: Unknown track.
    """
    _check_track(track)
    sub = TRACK_FOLDERS[track]
    return Path(directory) / sub if sub else Path(directory)


def load_track(directory: str | Path, track: str, registry_check: bool = True) -> list[dict]:
    """A track's entries, validated (each must be of ``track``) and able to share a table; ``[]`` without a folder.

    Raises:
        ValueError: Unknown track.
        EntryError: An entry does not match the schema, or is of another track.
        LeaderboardError: Entries that cannot share a table (:func:`~.store.check_compatible`).
    """
    return load_entries(track_dir(directory, track), registry_check, track)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def baseline_files(directory: str | Path, entry: dict) -> tuple[Path, Path | None] | None:
    """The entry's policy (and weights) file in ``DIRECTORY/baselines/`` if its sha256 matches, else ``None``."""
    folder = Path(directory) / "baselines"
    policy = folder / entry["policy_file"]
    if not policy.is_file() or _sha256(policy) != entry["policy_sha256"]:
        return None
    if entry["weights_file"] is None:
        return policy, None
    weights = folder / entry["weights_file"]
    if not weights.is_file() or _sha256(weights) != entry["weights_sha256"]:
        return None
    return policy, weights


def policy_committed(entry: dict, directory: str | Path) -> bool:
    """Whether ``DIRECTORY/baselines/`` holds the entry's policy file (and weights, if any) with its sha256.

    ``directory`` is the leaderboard folder (both tracks share its ``baselines/``). Such an entry can be
    re-scored from the repository alone (``warehouse-marl verify``, ``leaderboard --check-sample``).
    """
    return baseline_files(directory, entry) is not None


def higher_is_better(measure: str) -> bool:
    """Whether more of a primary measure is better (throughput), so its ratio to STD is inverted."""
    return PRIMARY_MEASURES.get(measure) == "higher"


def primary_ratio(block: dict) -> tuple[float, float, float]:
    """``(ratio, ci_low, ci_high)`` of a scenario block's primary measure to STD's; lower is better, STD is 1.

    A lower-is-better measure (makespan, mean flow time): entry / STD, the interval
    ``1 - (the paired difference's interval) / STD``. Throughput (higher is better): STD / entry, the interval's
    ends mapped through ``STD / (STD - d)`` for ``d`` the paired difference STD - entry (infinite where an end
    reaches STD's mean). NaN where STD's mean or the entry's is missing or 0, or the interval is undefined.
    """
    measure = block_primary(block)
    d = block["vs_std"][measure]
    std_mean, own = d["std_mean"], block["metrics"][measure]["mean"]
    if not std_mean or own is None:
        return math.nan, math.nan, math.nan
    low, high = d["ci_low"], d["ci_high"]
    if not higher_is_better(measure):
        if low is None or high is None:
            return own / std_mean, math.nan, math.nan
        return own / std_mean, 1.0 - high / std_mean, 1.0 - low / std_mean
    if not own:
        return math.nan, math.nan, math.nan
    if low is None or high is None:
        return std_mean / own, math.nan, math.nan

    def through(diff: float) -> float:
        rest = std_mean - diff  # the entry's throughput at that end of the interval
        return std_mean / rest if rest > 0 else math.inf

    return std_mean / own, through(low), through(high)


def block_gap_closed(block: dict, bound: float | None) -> float:
    """The share of the gap between STD and the scenario's bound that an entry closes on its primary measure.

    Lower is better (bound below): ``(STD - entry) / (STD - bound)``; throughput (bound above):
    ``(entry - STD) / (bound - STD)``. 0 for STD, 1 at the bound; NaN where undefined.
    """
    measure = block_primary(block)
    std_mean, own = block["vs_std"][measure]["std_mean"], block["metrics"][measure]["mean"]
    if bound is None or std_mean is None or own is None:
        return math.nan
    if higher_is_better(measure):
        return gap_closed(-std_mean, -own, -bound)
    return gap_closed(std_mean, own, bound)


@functools.lru_cache(maxsize=64)
def _lifelong_bound_mean(sid: str, config_sha256: str, seeds: tuple[int, ...]) -> float | None:
    """The mean lifelong bound over ``seeds`` (cached: the six scenarios' 100 seeds take a few seconds)."""
    from warehouse_marl.core.lifelong_bounds import scenario_bounds

    values = scenario_bounds(_registered(sid), seeds)
    if not len(values) or not all(math.isfinite(v) for v in values):
        return None
    return math.fsum(float(v) for v in values) / len(values)


def track_bound_rows(entries: Sequence[dict], track: str, bounds_path: str | Path | None = None
                     ) -> dict[str, float | None]:
    """Per scenario of the entries, the mean bound on its primary measure over their seeds, or ``None``.

    paper: the shipped lower bounds on makespan (:func:`~.ranking.lower_bounds`, ``bounds_path``); lifelong:
    :func:`warehouse_marl.core.lifelong_bounds.scenario_bounds` of the registered scenario on the entries' seeds
    (``None`` for a scenario that is not registered), computed once per (scenario, seeds) in this process.

    Raises:
        ValueError: Unknown track.
        LeaderboardError: The paper's bounds file exists but is malformed.
    """
    _check_track(track)
    if track == "paper":
        return lower_bounds(entries, bounds_path)
    out: dict[str, float | None] = {}
    for sid in scenario_ids_of(entries):
        block = next(e["scenarios"][sid] for e in entries if sid in e["scenarios"])
        scenario = _registered(sid)
        if scenario is None or scenario.track != "lifelong":
            out[sid] = None
            continue
        seeds = tuple(int(r["seed"]) for r in block["per_replication"])
        try:
            out[sid] = _lifelong_bound_mean(sid, scenario.config_sha256, seeds)
        except (OSError, ValueError) as exc:
            raise LeaderboardError(f"the lifelong bounds of {sid} cannot be computed: {exc}") from None
    return out


def track_scenario_ids(entries: Sequence[dict], track: str) -> list[str]:
    """The scenario ids of the entries in the track's order: those of :data:`TRACK_SCENARIOS` first, as listed,
    then any others (a custom board's), sorted."""
    _check_track(track)
    present = set(scenario_ids_of(entries))
    listed = [sid for sid in TRACK_SCENARIOS[track] if sid in present]
    return listed + sorted(present - set(listed))


def rank_track(entries: Sequence[dict], track: str, bounds_path: str | Path | None = None,
               board_dir: str | Path | None = None) -> list[dict]:
    """A track's entries in ranking order, one row each.

    Each row: ``{"entry", "name", "rank", "score", "per_scenario", "lookahead", "ms_per_decision", "committed",
    "complete"}``. ``per_scenario[ID]`` has the primary ratio to STD and its interval (``ratio``, ``ci_low``,
    ``ci_high``: :func:`primary_ratio`), ``gap_closed`` (:func:`block_gap_closed`; NaN without a bound),
    ``measure`` (the primary measure), ``mean`` (the entry's mean of it), ``std_mean`` (STD's) and the compute
    per decision (:data:`COMPUTE_COLUMNS`). ``score`` is the mean of the ratios over the entry's scenarios (lower
    is better, STD is 1; NaN if one is undefined); ``ms_per_decision`` the mean over them of ``cpu_ms_median``;
    ``lookahead`` as :func:`~.ranking.format_lookahead`; ``committed``: :func:`policy_committed` in ``board_dir``
    (``True`` when ``board_dir`` is ``None``: not checked); ``complete``: the entry has every scenario that any
    entry has. Incomplete entries rank after complete ones, undefined scores last, ties by name.

    Raises:
        ValueError: Unknown track.
        LeaderboardError: A bounds file exists but is malformed.
    """
    sids = track_scenario_ids(entries, track)
    bounds = track_bound_rows(entries, track, bounds_path)
    rows = []
    for entry in entries:
        per = {}
        for sid in sids:
            block = entry["scenarios"].get(sid)
            if block is None:
                continue
            ratio, low, high = primary_ratio(block)
            measure = block_primary(block)
            compute = block["compute"]
            per[sid] = {
                "ratio": ratio, "ci_low": low, "ci_high": high, "gap_closed": block_gap_closed(block, bounds[sid]),
                "measure": measure, "mean": block["metrics"][measure]["mean"],
                "std_mean": block["vs_std"][measure]["std_mean"],
                **{key: float(compute[key]) for key in COMPUTE_COLUMNS},
            }
        ratios = [p["ratio"] for p in per.values()]
        score = math.nan if not ratios or any(math.isnan(r) for r in ratios) else math.fsum(ratios) / len(ratios)
        cpu = [p["cpu_ms_median"] for p in per.values()]
        rows.append({
            "entry": entry,
            "name": entry["name"],
            "rank": 0,
            "score": score,
            "per_scenario": per,
            "lookahead": format_lookahead(entry["lookahead"]),
            "ms_per_decision": math.fsum(cpu) / len(cpu) if cpu else math.nan,
            "committed": True if board_dir is None else policy_committed(entry, board_dir),
            "complete": len(per) == len(sids),
        })
    rows.sort(key=lambda r: (not r["complete"], math.isnan(r["score"]),
                             0.0 if math.isnan(r["score"]) else r["score"], r["name"]))
    for i, row in enumerate(rows, 1):
        row["rank"] = i
    return rows


__all__ = [
    "COMPUTE_COLUMNS", "TRACKS", "TRACK_SCENARIOS", "baseline_files", "block_gap_closed", "higher_is_better",
    "load_track", "policy_committed", "primary_ratio", "rank_track", "track_bound_rows", "track_dir",
    "track_scenario_ids",
]
