"""Every committed leaderboard entry reproduces from its committed policy file, on a sample of its seeds.

A hand-made or stale entry (numbers no policy file gives) fails here, in CI, not only under `warehouse-marl
verify`. Each entry is re-run in the sandbox on two of its seeds per scenario: the first, and one drawn afresh on
every run (printed on failure), so no seed but the first can be known in advance; any difference in any measure
of a sampled replication fails the test.
"""

from __future__ import annotations

import json
import random
import shutil
from pathlib import Path

import pytest

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation import leaderboard as lb
from warehouse_marl.evaluation import submission

ROOT = Path(__file__).resolve().parents[1]
BOARD = ROOT / "leaderboard"


def committed_entries() -> list[tuple[str, Path]]:
    """``(track, entry file)`` for every entry committed on the repository's board."""
    return [(track, path) for track in lb.TRACKS
            for path in sorted((lb.track_dir(BOARD, track) / "entries").glob("*.json"))]


def sampled(entry: dict, picks: list[int]) -> dict:
    """The entry with only the replications at ``picks`` (indices into each scenario's seeds)."""
    return {**entry, "scenarios": {sid: {**block, "per_replication": [block["per_replication"][i] for i in picks]}
                                   for sid, block in entry["scenarios"].items()}}


def entry_problems(board: Path, entry: dict, rng: random.Random) -> list[str]:
    """Why ``entry`` is not what its committed policy file gives on a sample of its seeds (``[]``: it is)."""
    name = entry["name"]
    files = submission.baseline_files(board, entry)
    if files is None:
        return [f"{name}: its policy file {entry['policy_file']!r} (and weights, if any) with the entry's sha256 is "
                f"not committed in {board / 'baselines'}"]
    picks = sorted({0, rng.randrange(entry["replications"])})
    result = submission.rescore(sampled(entry, picks), *files, sample=len(picks))
    return [f"{name} (replications {[i + 1 for i in picks]}): {d}" for d in result.differences]


def test_the_board_has_entries_in_both_tracks():
    tracks = {track for track, _ in committed_entries()}
    assert tracks == set(lb.TRACKS)


@pytest.mark.parametrize("track, path", committed_entries(), ids=lambda v: getattr(v, "stem", v))
def test_committed_entry_reproduces_on_a_sample_of_its_seeds(track, path):
    entry = lb.load_entry(path)
    assert entry["track"] == track
    assert entry_problems(BOARD, entry, random.Random()) == []


def forged_std_entry() -> dict:
    """The committed STD entry with every per-seed makespan 12% lower and every derived field recomputed with the
    package's own functions, so that the schema and the board accept it."""
    entry = json.loads(lb.entry_path(BOARD, "std").read_text())
    forged = {**entry, "name": "forged", "scenarios": {}}
    for sid, block in entry["scenarios"].items():
        std_rows = block["per_replication"]
        rows = [{**r, "makespan": int(r["makespan"] * 0.88)} for r in std_rows]
        rebuilt = submission.scenario_block(get_scenario(sid), rows, std_rows, block["truncated"])
        forged["scenarios"][sid] = {key: rebuilt.get(key, block[key]) for key in block}
    return lb.validate_entry(forged, "forged.json")


def test_a_forged_entry_fails_the_committed_entries_check(tmp_path):
    board = tmp_path / "leaderboard"
    shutil.copytree(BOARD / "baselines", board / "baselines")
    forged = forged_std_entry()
    problems = entry_problems(board, forged, random.Random(0))
    assert problems and all(p.startswith("forged (replications") and "makespan" in p for p in problems), problems


def test_an_entry_whose_policy_file_is_not_committed_fails(tmp_path):
    (tmp_path / "baselines").mkdir()
    forged = forged_std_entry()
    problems = entry_problems(tmp_path, forged, random.Random(0))
    assert len(problems) == 1 and "is not committed" in problems[0]
