"""Lifelong entries: a policy file scored on the lifelong track's scenarios, as :func:`.submission.submit` scores
the paper's, written beside the paper track's entries (not ranked yet)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from warehouse_marl.core.scenarios import Scenario
from warehouse_marl.evaluation import backends as _backends
from warehouse_marl.evaluation import leaderboard as lb
from warehouse_marl.evaluation.limits import Limits
from warehouse_marl.evaluation.submission import (
    OFFICIAL_REPLICATIONS,
    SubmissionError,
    _check_paths,
    build_entry,
    check_leaderboard_dir,
    score_policy,
    validate_name,
    write_entry,
)
from warehouse_marl.evaluation.worker import DEFAULT_MEMORY_LIMIT

LIFELONG_FOLDER = "lifelong"
"""Where :func:`submit_lifelong` writes its entries, inside the leaderboard folder: ``lifelong/entries/NAME.json``
(the lifelong track has no ranking, README table or chart yet)."""


def submit_lifelong(
    policy_file: str | Path,
    name: str,
    scenarios: Sequence[Scenario],
    weights: str | Path | None = None,
    directory: str | Path = "leaderboard",
    workers: int = 1,
    overwrite: bool = False,
    limits: Limits = Limits(),
    progress: bool = True,
    replications: int = OFFICIAL_REPLICATIONS,
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    backend: str | _backends.RayBackend | None = None,
) -> tuple[dict, Path]:
    """Score a policy file on lifelong scenarios (official seeds, paired with STD, the same sandbox as
    :func:`~.submission.submit`) and write its entry to ``DIRECTORY/lifelong/entries/NAME.json``.

    The entry has the paper track's layout, each scenario's block with the lifelong measures
    (:func:`~.submission.scenario_block`); it is not ranked and the leaderboard's README and chart are not touched.

    Returns:
        ``(entry, the file written)``.

    Raises:
        SubmissionError: Bad arguments, a scenario not of the lifelong track, or the name taken without
            ``overwrite``.
        SubmissionRejected: The policy failed; nothing was written.
    """
    validate_name(name)
    _check_paths(policy_file, weights)
    scenarios = list(scenarios)
    paper = [s.id for s in scenarios if s.track != "lifelong"]
    if not scenarios or paper:
        raise SubmissionError(f"submit_lifelong takes lifelong scenarios only, got {', '.join(paper) or 'none'}")
    if workers < 1:
        raise SubmissionError(f"--workers must be >= 1, got {workers}")
    folder = check_leaderboard_dir(Path(directory) / LIFELONG_FOLDER)
    target = lb.entry_path(folder, name)
    if target.exists() and not overwrite:
        raise SubmissionError(f"entry {name!r} already exists ({target}); pass --overwrite to replace it")
    result, std_rows = score_policy(policy_file, weights, scenarios, "official", replications, workers, limits,
                                    progress, label=f"scoring {name}", memory_limit=memory_limit, backend=backend)
    path, weights_path = _check_paths(policy_file, weights)
    used = workers if _backends.resolve_backend(backend) is None else (result.workers or 1)
    entry = build_entry(name, path, weights_path, scenarios, "official", replications, result, std_rows, used,
                        limits)
    lb.entries_dir(folder).mkdir(parents=True, exist_ok=True)
    return entry, write_entry(entry, target)

__all__ = ["LIFELONG_FOLDER", "submit_lifelong"]
