"""Lifelong entries: a policy file scored on the lifelong track's scenarios, as :func:`.submission.submit` scores
the paper's, written to the lifelong track's folder and ranked there (:func:`~.leaderboard.rank_track`)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from warehouse_marl.core.scenarios import Scenario, get_scenario
from warehouse_marl.evaluation import backends as _backends
from warehouse_marl.evaluation import leaderboard as lb
from warehouse_marl.evaluation.limits import Limits
from warehouse_marl.evaluation.submission import (
    OFFICIAL_REPLICATIONS,
    SubmissionError,
    SubmitResult,
    _check_paths,
    board_before_scoring,
    build_entry,
    check_leaderboard_dir,
    publish_entry,
    score_policy,
    validate_name,
)
from warehouse_marl.evaluation.worker import DEFAULT_MEMORY_LIMIT

LIFELONG_FOLDER = lb.TRACK_FOLDERS["lifelong"]
"""Where :func:`submit_lifelong` writes its entries, inside the leaderboard folder: ``lifelong/entries/NAME.json``
(:func:`~.leaderboard.track_dir`)."""


def lifelong_scenarios() -> list[Scenario]:
    """The lifelong track's ranked scenarios (:data:`~.leaderboard.TRACK_SCENARIOS`), as registered."""
    return [get_scenario(sid) for sid in lb.TRACK_SCENARIOS["lifelong"]]


def submit_lifelong(
    policy_file: str | Path,
    name: str,
    scenarios: Sequence[Scenario] | None = None,
    weights: str | Path | None = None,
    directory: str | Path = "leaderboard",
    workers: int = 1,
    overwrite: bool = False,
    limits: Limits = Limits(),
    progress: bool = True,
    replications: int = OFFICIAL_REPLICATIONS,
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    backend: str | _backends.RayBackend | None = None,
) -> SubmitResult:
    """Score a policy file on lifelong scenarios (official seeds, paired with STD, the same sandbox as
    :func:`~.submission.submit`), write its entry to ``DIRECTORY/lifelong/entries/NAME.json`` and regenerate the
    board (both tracks' README tables and the charts).

    The entry has the paper track's layout with ``track`` ``"lifelong"``, each scenario's block with the lifelong
    measures (:func:`~.submission.scenario_block`). It is ranked among the lifelong track's entries by the mean
    over its scenarios of the primary measure's ratio to STD (:func:`~.leaderboard.rank_track`); an entry missing
    some of the track's scenarios ranks after the complete ones.

    Args:
        scenarios: Lifelong scenarios (default: :func:`lifelong_scenarios`, the track's six).
        (the others as :func:`~.submission.submit`)

    Returns:
        What was written and the entry's rank (:class:`~.submission.SubmitResult`).

    Raises:
        SubmissionError: Bad arguments, a scenario not of the lifelong track, or the name taken without
            ``overwrite``.
        SubmissionRejected: The policy failed; nothing was written.
        warehouse_marl.evaluation.leaderboard.EntryError: An existing entry is invalid.
        warehouse_marl.evaluation.leaderboard.LeaderboardError: The entries cannot share a table.
    """
    validate_name(name)
    _check_paths(policy_file, weights)
    scenarios = list(scenarios) if scenarios is not None else lifelong_scenarios()
    paper = [s.id for s in scenarios if s.track != "lifelong"]
    if not scenarios or paper:
        raise SubmissionError(f"submit_lifelong takes lifelong scenarios only, got {', '.join(paper) or 'none'}")
    if workers < 1:
        raise SubmissionError(f"--workers must be >= 1, got {workers}")
    directory = check_leaderboard_dir(directory)
    check_leaderboard_dir(lb.track_dir(directory, "lifelong"))
    target = lb.entry_path(lb.track_dir(directory, "lifelong"), name)
    if target.exists() and not overwrite:
        raise SubmissionError(f"entry {name!r} already exists ({target}); pass --overwrite to replace it")
    others, paper_entries = board_before_scoring(directory, "lifelong", name, replications)
    result, std_rows = score_policy(policy_file, weights, scenarios, "official", replications, workers, limits,
                                    progress, label=f"scoring {name}", memory_limit=memory_limit, backend=backend)
    path, weights_path = _check_paths(policy_file, weights)
    used = workers if _backends.resolve_backend(backend) is None else (result.workers or 1)
    entry = build_entry(name, path, weights_path, scenarios, "official", replications, result, std_rows, used,
                        limits)
    return publish_entry(directory, entry, others, paper_entries, overwrite)


__all__ = ["LIFELONG_FOLDER", "lifelong_scenarios", "submit_lifelong"]
