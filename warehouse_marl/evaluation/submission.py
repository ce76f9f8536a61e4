"""Submissions: score a user's policy file and add it to the leaderboard.

:func:`submit` is what ``warehouse-marl submit my_policy.py --name NAME`` does:

1. check the arguments (the file, the weights, the name; an existing entry needs ``overwrite``) and that the
   leaderboard's current entries are valid, so a broken table is reported before minutes of scoring, not after;
2. run STD (the built-in ``std`` policy, trusted code, in this process or a pool) on the same seeds, for the
   paired differences;
3. run the policy file in separate processes with time limits (:mod:`warehouse_marl.evaluation.harness`) on
   S1A2, S2A3 and S2A4 with the official seeds, 100 replications each; any failure rejects the submission and
   nothing is written;

   with ``backend="ray"``, steps 2 and 3 run on a Ray cluster instead, one Ray task per (scenario, seed),
   the policy under the same harness on every node (:mod:`warehouse_marl.evaluation.backends` says how),
   with the same numbers;
4. build the entry (schema: :mod:`warehouse_marl.evaluation.leaderboard`),
   with the look-ahead the sandbox counted (simulator forks per decision) and
   the compute per decision it measured, validate it, and render both tracks'
   README tables and the charts in memory (:func:`publish_entry`);
5. write ``entries/NAME.json``, the charts and ``README.md``, each
   atomically (temporary file, then rename).

:func:`warehouse_marl.evaluation.lifelong_entries.submit_lifelong` does the
same for the lifelong track (``lifelong/entries/NAME.json``).

:func:`check` runs steps 2-3 on a few *dev* seeds and writes nothing: a quick
validation before the real run.
"""

from __future__ import annotations

import hashlib
import math
import os
import warnings
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

from warehouse_marl._version import __version__
from warehouse_marl.core.scenarios import Scenario, get_scenario, paper_scenario_ids
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.evaluation import backends as _backends
from warehouse_marl.evaluation import leaderboard as lb
from warehouse_marl.evaluation.compute import COMPUTE_FIELDS
from warehouse_marl.evaluation.harness import SandboxResult, run_policy_file
from warehouse_marl.evaluation.leaderboard import iter_entry_json, write_entry
from warehouse_marl.evaluation.limits import Limits
from warehouse_marl.evaluation.policy_file import check_policy_path
from warehouse_marl.evaluation.rejection import SubmissionRejected
from warehouse_marl.evaluation.runner import LIFELONG_MEASURES, MEASURES, evaluate, forks_per_decision, measures_of
from warehouse_marl.evaluation.stats import json_safe, mean, paired_difference, summarize
from warehouse_marl.evaluation.text_table import text_table
from warehouse_marl.evaluation.worker import DEFAULT_MEMORY_LIMIT

LEADERBOARD_SCENARIOS = tuple(get_scenario(sid).name for sid in paper_scenario_ids())
"""The scenarios every entry is scored on (their latest versions): the paper's, ``("S1A2", "S2A3", "S2A4")``."""

OFFICIAL_REPLICATIONS = 100
"""Replications per scenario of an entry: the whole official seed set."""

CHECK_REPLICATIONS = 5
"""Replications per scenario of ``submit --check`` (dev seeds)."""

BASELINE = "std"
"""The registered policy every entry is paired against."""


class SubmissionError(ValueError):
    """A bad argument to a submission (file, weights, name, existing entry); nothing was run or written."""


@dataclass(frozen=True)
class SubmitResult:
    """What :func:`submit` did.

    Attributes:
        entry: The entry written.
        entry_path: Its file.
        written: Every file written, in order (entry, charts, README).
        rank: The entry's place in its track's new ranking (1 is best).
        num_entries: Entries in that ranking.
        score: The entry's score (mean ratio to STD on the primary measure; STD is 1).
    """

    entry: dict
    entry_path: Path
    written: list[Path]
    rank: int
    num_entries: int
    score: float


# --------------------------------------------------------------------------- arguments
def validate_name(name: str) -> str:
    """An entry name, checked against :data:`~warehouse_marl.evaluation.leaderboard.NAME_PATTERN`.

    Raises:
        SubmissionError: Not a valid name; the message says what is allowed.
    """
    if not isinstance(name, str) or not lb.NAME_PATTERN.match(name):
        raise SubmissionError(
            f"--name {name!r}: use 1-64 lowercase letters, digits, '.', '_' or '-', starting with a letter or digit "
            "(it becomes the file name entries/NAME.json)"
        )
    return name


def _check_paths(policy_file, weights) -> tuple[Path, Path | None]:
    try:
        path = check_policy_path(policy_file)
    except ValueError as exc:
        raise SubmissionError(str(exc)) from None
    weights_path = None
    if weights is not None:
        weights_path = Path(weights).expanduser()
        if not weights_path.is_file():
            raise SubmissionError(f"--weights {str(weights)!r}: no such file")
        weights_path = weights_path.resolve()
    return path, weights_path


def check_leaderboard_dir(directory: str | Path) -> Path:
    """The leaderboard folder, checked before any scoring: minutes of it must not end in a failed write.

    It and its ``entries/`` may not exist yet (:func:`submit` creates them), but each, or else the nearest
    folder above it that exists, must be a folder this process can write in.

    Raises:
        SubmissionError: A file where a folder must be, or a folder that cannot be written; the message
            names the ``--leaderboard-dir`` given.
    """
    directory = Path(directory)
    for folder in (directory, lb.entries_dir(directory)):
        existing = next(p for p in (folder, *folder.parents) if p.exists())  # "." or "/" at the latest
        if not existing.is_dir():
            which = "" if existing == directory else f"{str(existing)!r} "
            raise SubmissionError(f"--leaderboard-dir {str(directory)!r}: {which}is not a folder")
        if not os.access(existing, os.W_OK | os.X_OK):
            raise SubmissionError(f"--leaderboard-dir {str(directory)!r}: cannot write in {str(existing)!r}")
    return directory


def leaderboard_scenarios() -> list[Scenario]:
    """The latest registered versions of :data:`LEADERBOARD_SCENARIOS`."""
    return [get_scenario(name) for name in LEADERBOARD_SCENARIOS]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# --------------------------------------------------------------------------- scoring
def _std_rows(scenarios: Sequence[Scenario], seed_set: str, replications: int, workers: int,
              backend=None) -> list[list[dict]]:
    """STD's per-replication measures on each scenario's seeds (trusted code: no sandbox), on ``backend``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a truncated STD replication is still STD's number
        results = evaluate(scenarios, [BASELINE], replications, seed_set, workers, progress=False,
                           backend=backend or "process")
    return [r["policies"][BASELINE]["per_replication"] for r in results]


def lookahead_block(forks: int, decisions: int) -> dict:
    """An entry's ``lookahead`` object: the simulator forks made inside the policy's calls, the calls, their ratio."""
    forks, decisions = int(forks), int(decisions)
    return {"forks": forks, "decisions": decisions, "forks_per_decision": forks_per_decision(forks, decisions)}


def simulator_block(scenarios: Sequence[Scenario]) -> dict:
    """An entry's ``simulator`` object: the package, and per scenario the map's and the rules' sha256."""
    return {
        "package_version": __version__,
        "scenarios": {
            s.id: {"map_sha256": s.map_sha256 or s.load_map().sha256, "config_sha256": s.config_sha256}
            for s in scenarios
        },
    }


def scenario_block(scenario: Scenario, rows: Sequence[dict], std_rows: Sequence[dict], truncated: int,
                   compute: dict | None = None) -> dict:
    """An entry's ``scenarios[ID]`` object from the policy's and STD's replications on the same seeds.

    A lifelong scenario's block also has ``track`` and ``primary``, and its ``metrics`` and ``vs_std`` cover the
    lifelong measures too (:func:`~warehouse_marl.evaluation.runner.measures_of`). ``compute``: the harness's
    per-decision compute summary of the scenario (:data:`~warehouse_marl.evaluation.compute.COMPUTE_FIELDS`;
    every entry has it), left out of the block when ``None`` (a block rebuilt from rows alone).
    """
    if [r["seed"] for r in rows] != [r["seed"] for r in std_rows]:
        raise ValueError(f"{scenario.id}: the policy's and STD's replications are not on the same seeds")
    metrics, diffs = {}, {}
    for m in measures_of(scenario):
        values = [r[m] for r in rows]
        base = [r[m] for r in std_rows]
        metrics[m] = summarize(values)
        diffs[m] = {"std_mean": mean(base), **paired_difference(base, values, lb.CONFIDENCE).as_dict()}
    track = {"track": scenario.track, "primary": scenario.primary} if scenario.track == "lifelong" else {}
    return json_safe({
        **track,
        "map_sha256": scenario.map_sha256 or scenario.load_map().sha256,
        "truncated": int(truncated),
        "lookahead": lookahead_block(sum(r["forks"] for r in rows), sum(r["decisions"] for r in rows)),
        **({} if compute is None else {"compute": {key: compute[key] for key in COMPUTE_FIELDS}}),
        "metrics": metrics,
        "per_replication": [dict(r) for r in rows],
        "vs_std": diffs,
    })


def build_entry(
    name: str,
    policy_file: Path,
    weights: Path | None,
    scenarios: Sequence[Scenario],
    seed_set: str,
    replications: int,
    result: SandboxResult,
    std_rows: Sequence[Sequence[dict]],
    workers: int,
    limits: Limits,
    date: datetime | None = None,
) -> dict:
    """The entry (schema: :mod:`warehouse_marl.evaluation.leaderboard`) of a scored policy.

    Its ``track`` is the scenarios' (one track for all); each scenario's ``compute`` is the sandbox's
    (``result.compute``, in the order of ``scenarios``).

    Raises:
        ValueError: Scenarios of both tracks.
    """
    date = date or datetime.now(timezone.utc)
    tracks = sorted({s.track for s in scenarios})
    if len(tracks) != 1:
        raise ValueError(f"an entry holds one track's scenarios, got {', '.join(s.id for s in scenarios) or 'none'}")
    blocks = {
        s.id: scenario_block(s, rows, std, trunc, compute)
        for s, rows, std, trunc, compute in zip(scenarios, result.per_replication, std_rows, result.truncated,
                                                result.compute)
    }
    return {
        "schema_version": lb.SCHEMA_VERSION,
        "track": tracks[0],
        "name": name,
        "policy_file": policy_file.name,
        "policy_sha256": result.policy_sha256 or _sha256(policy_file),  # hashed before the run, what ran
        "weights_file": None if weights is None else weights.name,
        "weights_sha256": None if weights is None else (result.weights_sha256 or _sha256(weights)),
        "package_version": __version__,
        "simulator": simulator_block(scenarios),
        "seed_set": seed_set,
        "replications": replications,
        "date": date.astimezone(timezone.utc).strftime(lb.DATE_FORMAT),
        "wall_time_s": round(result.wall_time_s, 2),
        "workers": workers,
        "limits": limits.as_dict(),
        "lookahead": lookahead_block(sum(b["lookahead"]["forks"] for b in blocks.values()),
                                     sum(b["lookahead"]["decisions"] for b in blocks.values())),
        "scenarios": blocks,
    }


def score_policy(
    policy_file: str | Path,
    weights: str | Path | None = None,
    scenarios: Sequence[Scenario] | None = None,
    seed_set: str = "official",
    replications: int = OFFICIAL_REPLICATIONS,
    workers: int = 1,
    limits: Limits = Limits(),
    progress: bool = True,
    label: str = "scoring",
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    backend: str | _backends.RayBackend | None = None,
) -> tuple[SandboxResult, list[list[dict]]]:
    """Run STD and, sandboxed, the policy file on the first ``replications`` seeds of each scenario.

    ``backend``: ``None`` or ``"process"`` (``workers`` processes here), or ``"ray"`` / a
    :class:`~warehouse_marl.evaluation.backends.RayBackend` (both runs on Ray, one session;
    ``workers`` not used); the numbers are the same.

    Returns:
        ``(sandbox result, STD's per-replication rows per scenario)``.

    Raises:
        SubmissionError: Bad file or weights path.
        SubmissionRejected: The policy failed.
        warehouse_marl.core.MapError: A scenario's map is missing or changed.
        warehouse_marl.evaluation.backends.BackendError: On Ray: Ray is missing or unreachable.
    """
    path, weights_path = _check_paths(policy_file, weights)
    scenarios = list(scenarios) if scenarios is not None else leaderboard_scenarios()
    seeds = [seeds_for(s.id, seed_set, replications) for s in scenarios]
    ray_backend = _backends.resolve_backend(backend)
    if ray_backend is None:
        std_rows = _std_rows(scenarios, seed_set, replications, workers)
        result = run_policy_file(path, scenarios, seeds, weights_path, workers, limits, progress, label,
                                 memory_limit)
        return result, std_rows
    with _backends.ray_session(ray_backend):
        std_rows = _std_rows(scenarios, seed_set, replications, workers, ray_backend)
        result = _backends.run_policy_file_on_ray(ray_backend, path, scenarios, seeds, weights_path, limits,
                                                  progress, label, memory_limit)
    return result, std_rows


# --------------------------------------------------------------------------- submit and check
def submit(
    policy_file: str | Path,
    name: str,
    weights: str | Path | None = None,
    directory: str | Path = "leaderboard",
    workers: int = 1,
    overwrite: bool = False,
    limits: Limits = Limits(),
    progress: bool = True,
    scenarios: Sequence[Scenario] | None = None,
    replications: int = OFFICIAL_REPLICATIONS,
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    backend: str | _backends.RayBackend | None = None,
) -> SubmitResult:
    """Score a policy file and add its entry to a leaderboard folder (see the module docstring).

    Args:
        policy_file: The ``.py`` file defining ``make_policy(weights_path)``.
        name: The entry's name (:func:`validate_name`).
        weights: A file passed to ``make_policy`` by path, recorded by sha256.
        directory: The leaderboard folder (created if missing; checked before scoring).
        workers: Worker processes; the entry is identical for any number.
        overwrite: Replace an existing entry of the same name.
        limits: Time limits of the policy.
        progress: Show a progress bar on stderr.
        scenarios: Override the scenarios (tests, custom studies); default
            :data:`LEADERBOARD_SCENARIOS`.
        replications: Official seeds per scenario; default all 100.
        memory_limit: Each policy worker's address-space limit in bytes, ``None`` for none.
        backend: ``None`` / ``"process"`` (``workers`` processes here), or ``"ray"`` / a
            :class:`~warehouse_marl.evaluation.backends.RayBackend`: on a Ray cluster, the entry's numbers
            identical; its ``workers`` field is then the number of policy hosts (Ray actors) used.

    Raises:
        SubmissionError: Bad arguments (a ``directory`` that is a file or cannot be written, see
            :func:`check_leaderboard_dir`), or the name is taken without ``overwrite``.
        SubmissionRejected: The policy failed; nothing was written.
        warehouse_marl.evaluation.leaderboard.EntryError: An existing entry is invalid.
        warehouse_marl.evaluation.leaderboard.LeaderboardError: The entries cannot share a table.
    """
    validate_name(name)
    _check_paths(policy_file, weights)
    if workers < 1:
        raise SubmissionError(f"--workers must be >= 1, got {workers}")
    directory = check_leaderboard_dir(directory)
    target = lb.entry_path(directory, name)
    if target.exists() and not overwrite:
        raise SubmissionError(f"entry {name!r} already exists ({target}); pass --overwrite to replace it")
    others, other_track = board_before_scoring(directory, "paper", name, replications)
    scenarios = list(scenarios) if scenarios is not None else leaderboard_scenarios()
    result, std_rows = score_policy(policy_file, weights, scenarios, "official", replications, workers, limits,
                                    progress, label=f"scoring {name}", memory_limit=memory_limit, backend=backend)
    path, weights_path = _check_paths(policy_file, weights)
    used = workers if _backends.resolve_backend(backend) is None else (result.workers or 1)
    entry = build_entry(name, path, weights_path, scenarios, "official", replications, result, std_rows, used,
                        limits)
    return publish_entry(directory, entry, others, other_track, overwrite)


def board_before_scoring(directory: Path, track: str, name: str, replications: int) -> tuple[list, list]:
    """A track's other entries and the other track's, validated before any scoring (a broken board, a malformed
    bounds file or another number of replications is reported before minutes of scoring, not after).

    Raises:
        EntryError, LeaderboardError: As :func:`submit`.
    """
    others = [e for e in lb.load_track(directory, track) if e["name"] != name]
    other_track = lb.load_track(directory, "lifelong" if track == "paper" else "paper")  # the README shows both
    lb.track_bound_rows(others, track)
    for other in others[:1]:
        if other["replications"] != replications:
            raise lb.LeaderboardError(
                f"{lb.entry_path(lb.track_dir(directory, track), other['name'])}: field replications: "
                f"{other['replications']} differs from this run's {replications}; entries in one table must be "
                "scored on the same seeds"
            )
    return others, other_track


def publish_entry(directory: Path, entry: dict, others: Sequence[dict], other_track: Sequence[dict],
                  overwrite: bool) -> SubmitResult:
    """Validate a new entry with its track's others, render the board in memory, then write the entry, the charts
    and the README (each atomically); the entry's rank among its track's.

    Raises:
        SubmissionError: The name was taken while scoring, without ``overwrite``.
        EntryError, LeaderboardError: The entry is invalid or cannot share its track's table.
    """
    track, name = entry["track"], entry["name"]
    lb.validate_entry(entry, f"new entry {name!r}", track=track)
    entries = sorted([*others, entry], key=lambda e: e["name"])
    lb.check_compatible(entries)
    paper, lifelong = (entries, list(other_track)) if track == "paper" else (list(other_track), entries)
    files = lb.board_files(directory, paper, lifelong)
    target = lb.entry_path(lb.track_dir(directory, track), name)
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.exists() and not overwrite:  # someone else took the name while we were scoring
        raise SubmissionError(f"entry {name!r} already exists ({target}); pass --overwrite to replace it")
    written = [write_entry(entry, target), *lb.write_board_files(files)]
    ranked = lb.rank_track(entries, track)
    row = next(r for r in ranked if r["name"] == name)
    return SubmitResult(entry, target, written, row["rank"], len(entries), row["score"])


def check(
    policy_file: str | Path,
    weights: str | Path | None = None,
    workers: int = 1,
    limits: Limits = Limits(),
    progress: bool = True,
    scenarios: Sequence[Scenario] | None = None,
    replications: int = CHECK_REPLICATIONS,
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    backend: str | _backends.RayBackend | None = None,
) -> list[dict]:
    """A quick validation of a policy file on the first dev seeds; writes nothing.

    The same sandbox and limits as :func:`submit`, on ``replications`` *dev*
    seeds per scenario (never the official ones), on ``backend`` (as :func:`submit`).

    Returns:
        Per scenario, the ``scenarios[ID]`` block an entry would have (on dev
        seeds), with ``"scenario"`` added.

    Raises:
        SubmissionError: Bad file or weights path.
        SubmissionRejected: The policy failed.
    """
    scenarios = list(scenarios) if scenarios is not None else leaderboard_scenarios()
    result, std_rows = score_policy(policy_file, weights, scenarios, "dev", replications, workers, limits, progress,
                                    label="checking", memory_limit=memory_limit, backend=backend)
    return [
        {"scenario": s.id, **scenario_block(s, rows, std, trunc, compute)}
        for s, rows, std, trunc, compute in zip(scenarios, result.per_replication, std_rows, result.truncated,
                                                result.compute)
    ]


# --------------------------------------------------------------------------- re-scoring an entry
@dataclass(frozen=True)
class Difference:
    """One way a re-scored entry differs from the committed one.

    Attributes:
        field: What differs: a per-replication measure (``makespan``, ...), ``std_mean.M`` (STD's mean on the
            entry's seeds), or ``policy_sha256`` / ``weights_sha256`` (the files given are not the entry's).
        scenario: The scenario id, ``None`` for a file.
        seed: The seed, ``None`` where the field is not per replication.
        entry: The entry's value.
        rescored: The value now.
    """

    field: str
    scenario: str | None
    seed: int | None
    entry: object
    rescored: object

    def __str__(self) -> str:
        where = "" if self.scenario is None else f", scenario {self.scenario}"
        where += "" if self.seed is None else f", seed {self.seed}"
        return f"{self.field}{where}: entry {self.entry!r}, re-scored {self.rescored!r}"


@dataclass(frozen=True)
class RescoreResult:
    """What :func:`rescore` compared: the differences (none: the entry reproduces) and how much it ran."""

    differences: list[Difference]
    replications: int
    scenarios: list[str]


def rescore(
    entry: dict,
    policy_file: str | Path,
    weights: str | Path | None = None,
    workers: int = 1,
    sample: int | None = None,
    progress: bool = False,
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    backend: str | _backends.RayBackend | None = None,
) -> RescoreResult:
    """Score an entry's policy again on the entry's seeds and compare replication by replication.

    Args:
        entry: A validated entry.
        policy_file: The policy file (its sha256 is compared with the entry's; it is re-scored either way).
        weights: The weights file, if the entry has one.
        workers: Worker processes.
        sample: Re-run only the first ``sample`` seeds of each scenario (``None``: all, and STD's means too).
        progress: Show a progress bar.
        memory_limit: The workers' address-space limit.
        backend: ``None`` / ``"process"``, or ``"ray"`` / a :class:`~warehouse_marl.evaluation.backends.RayBackend`
            (as :func:`submit`).

    Raises:
        SubmissionError: Bad file or weights path.
        SubmissionRejected: The policy failed now.
    """
    ray_backend = _backends.resolve_backend(backend)
    if ray_backend is not None:
        with _backends.ray_session(ray_backend):
            return _rescore(entry, policy_file, weights, workers, sample, progress, memory_limit, ray_backend)
    return _rescore(entry, policy_file, weights, workers, sample, progress, memory_limit, None)


def _rescore(entry, policy_file, weights, workers, sample, progress, memory_limit, ray_backend) -> RescoreResult:
    """:func:`rescore` on the process pool (``ray_backend`` ``None``) or on Ray (in an open session)."""
    path, weights_path = _check_paths(policy_file, weights)
    differences = []
    for key, file in (("policy_sha256", path), ("weights_sha256", weights_path)):
        actual = None if file is None else _sha256(file)
        if actual != entry[key]:
            differences.append(Difference(key, None, None, entry[key], actual))
    sids = list(entry["scenarios"])
    scenarios = [get_scenario(sid) for sid in sids]
    n = entry["replications"] if sample is None else max(0, min(int(sample), entry["replications"]))
    if n == 0:
        return RescoreResult(differences, 0, sids)
    seeds = [[r["seed"] for r in entry["scenarios"][sid]["per_replication"][:n]] for sid in sids]
    limits = Limits(**entry["limits"])
    label = f"re-scoring {entry['name']}"
    if ray_backend is None:
        result = run_policy_file(path, scenarios, seeds, weights_path, workers, limits, progress, label, memory_limit)
    else:
        result = _backends.run_policy_file_on_ray(ray_backend, path, scenarios, seeds, weights_path, limits,
                                                  progress, label, memory_limit)
    for sid, rows in zip(sids, result.per_replication):  # replications only: compute depends on the machine
        fields = lb.replication_fields(entry["scenarios"][sid].get("track") == "lifelong")
        for old, new in zip(entry["scenarios"][sid]["per_replication"], rows):
            new = json_safe(new)
            for key in fields:
                if old[key] != new[key]:
                    differences.append(Difference(key, sid, old["seed"], old[key], new[key]))
    if sample is None:
        for sid, std in zip(sids, _std_rows(scenarios, "official", n, workers, ray_backend)):
            differences += std_mean_differences(sid, std, entry["scenarios"][sid]["vs_std"])
    return RescoreResult(differences, n * len(sids), sids)


def std_mean_differences(scenario_id: str, std_rows: Sequence[dict], vs_std: dict) -> list[Difference]:
    """Where STD's means now differ from those an entry recorded for a scenario (``vs_std[M]["std_mean"]``).

    An entry's paired differences are only as good as its STD: a change to the simulator or to STD shows here
    even for an entry whose own replications still reproduce.

    Args:
        scenario_id: The scenario, for the differences.
        std_rows: STD's per-replication measures now, on the entry's seeds.
        vs_std: The entry's ``scenarios[ID]["vs_std"]``.

    Returns:
        One ``std_mean.M`` difference per measure whose mean is not the recorded one (to ``rel_tol=1e-9``);
        a mean with a missing or NaN value is ``None``, as the entry records it.
    """
    differences = []
    for m in (m for m in (*MEASURES, *LIFELONG_MEASURES) if m in vs_std):
        values = [r[m] for r in std_rows]
        now = None if any(v is None or (isinstance(v, float) and math.isnan(v)) for v in values) else mean(values)
        was = vs_std[m]["std_mean"]
        if (now is None) != (was is None) or (now is not None and not math.isclose(now, was, rel_tol=1e-9)):
            differences.append(Difference(f"std_mean.{m}", scenario_id, None, was, now))
    return differences


def baseline_files(directory: str | Path, entry: dict) -> tuple[Path, Path | None] | None:
    """The entry's policy (and weights) file in ``DIRECTORY/baselines/`` if its sha256 matches, else ``None``
    (:func:`warehouse_marl.evaluation.leaderboard.baseline_files`)."""
    return lb.baseline_files(directory, entry)


def format_check(blocks: Sequence[dict]) -> str:
    """A short text report of :func:`check`: per scenario, the policy's and STD's means, and its look-ahead.

    The paper's scenarios share one table of the paper's four measures; lifelong scenarios get a second one, of
    traffic and the lifelong measures (the primary one marked ``*``)."""
    n = len(blocks[0]["per_replication"]) if blocks else 0
    lines = [f"Check passed: {n} dev replications per scenario ran without error; nothing was written.", ""]
    paper = [b for b in blocks if b.get("track", "paper") != "lifelong"]
    lifelong = [b for b in blocks if b.get("track", "paper") == "lifelong"]
    groups = [(g, m) for g, m in ((paper, MEASURES), (lifelong, ("traffic", *LIFELONG_MEASURES))) if g]
    for i, (group, measures) in enumerate(groups):
        if i:
            lines.append("")
        header = ["Scenario"]
        for m in measures:
            header += [m + (" *" if any(b.get("primary") == m for b in group) else ""), "STD"]
        header.append("look-ahead")
        rows = []
        for b in group:
            cells = [b["scenario"]]
            for m in measures:
                digits = 3 if m == "utilisation" else 2
                cells += [_fmt(b["metrics"][m]["mean"], digits), _fmt(b["vs_std"][m]["std_mean"], digits)]
            cells.append(lb.format_lookahead(b["lookahead"]))
            rows.append(cells)
        lines += text_table(header, rows)
        if group is lifelong:
            lines.append("* a scenario's primary measure (what it is ranked by).")
    truncated = sum(b["truncated"] for b in blocks)
    if truncated:
        lines.append(f"warning: {truncated} replication(s) hit max_steps before delivering every task")
    lines.append("")
    lines.append("Means of the policy and of STD on the same dev seeds (not the official ones); submit without --check "
                 "to score on the official seeds. Look-ahead: simulator forks per decision, counted by the harness.")
    return "\n".join(lines) + "\n"


def _fmt(value, digits: int = 2) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


__all__ = [
    "BASELINE",
    "CHECK_REPLICATIONS",
    "LEADERBOARD_SCENARIOS",
    "OFFICIAL_REPLICATIONS",
    "Difference",
    "RescoreResult",
    "SubmissionError",
    "SubmissionRejected",
    "SubmitResult",
    "baseline_files",
    "board_before_scoring",
    "build_entry",
    "check",
    "check_leaderboard_dir",
    "format_check",
    "iter_entry_json",
    "leaderboard_scenarios",
    "lookahead_block",
    "publish_entry",
    "rescore",
    "scenario_block",
    "score_policy",
    "simulator_block",
    "std_mean_differences",
    "submit",
    "validate_name",
    "write_entry",
]
