"""A small leaderboard folder of both tracks and the site built from it, shared by tests/test_site.py and
tests/test_site_browser.py (each test module builds it once).

The board is scored here, on the first few official seeds, rather than read from leaderboard/: the tests then
check the site against entries of the current schema whatever state the committed entries are in. It has three
paper entries and two lifelong ones; one paper entry's policy file (an example's) is left out of its baselines/
(its page shows "no replay").
"""

from __future__ import annotations

import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BASELINES = REPO / "leaderboard" / "baselines"

PAPER_ENTRIES = {"std": BASELINES / "std.py", "rollout": BASELINES / "rollout.py",
                 "nearest-idle-aware": REPO / "leaderboard" / "examples" / "nearest_idle_aware.py"}
"""Paper entries of the test board: name -> policy file."""

LIFELONG_ENTRIES = {"std": BASELINES / "std.py", "random": BASELINES / "random.py"}
"""Lifelong entries of the test board."""

UNCOMMITTED = "nearest-idle-aware"
"""The paper entry whose policy file is not copied into the test board's baselines/ (the others' are)."""

PAPER_REPLICATIONS = 3
LIFELONG_REPLICATIONS = 2


def _score(folder: Path, policy: Path, name: str, scenarios, replications: int) -> None:
    """Score ``policy`` on ``scenarios`` and write its entry into its track's folder (no README, no chart)."""
    from warehouse_marl.evaluation import leaderboard as lb
    from warehouse_marl.evaluation.limits import Limits
    from warehouse_marl.evaluation.submission import build_entry, score_policy, write_entry

    result, std_rows = score_policy(policy, None, scenarios, "official", replications, 1, Limits(), False,
                                    label=name)
    entry = build_entry(name, policy, None, scenarios, "official", replications, result, std_rows, 1, Limits())
    target = lb.entry_path(lb.track_dir(folder, entry["track"]), name)
    target.parent.mkdir(parents=True, exist_ok=True)
    write_entry(entry, target)


def make_board(folder: Path) -> Path:
    """Score the test board into ``folder`` (a new leaderboard folder) and return it."""
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.evaluation import leaderboard as lb

    folder = Path(folder)
    (folder / "baselines").mkdir(parents=True)
    tracks = {t: [get_scenario(sid) for sid in lb.TRACK_SCENARIOS[t]] for t in lb.TRACKS}
    for name, file in PAPER_ENTRIES.items():
        _score(folder, file, name, tracks["paper"], PAPER_REPLICATIONS)
    for name, file in LIFELONG_ENTRIES.items():
        _score(folder, file, name, tracks["lifelong"], LIFELONG_REPLICATIONS)
    for name, file in {**PAPER_ENTRIES, **LIFELONG_ENTRIES}.items():
        if name != UNCOMMITTED:
            shutil.copy(file, folder / "baselines" / file.name)
    return folder


def build_test_site(tmp: Path) -> tuple[Path, Path, object]:
    """``(board, site, SiteResult)``: the test board scored into ``tmp/board`` and its site built in ``tmp/site``
    (replays on, cached in ``tmp/cache``)."""
    from warehouse_marl.evaluation.site import build_site

    board = make_board(Path(tmp) / "board")
    site = Path(tmp) / "site"
    result = build_site(site, board, cache_dir=Path(tmp) / "cache")
    return board, site, result


_SHARED: dict = {}


def shared_site(tmp_path_factory) -> tuple[Path, Path, object]:
    """:func:`build_test_site` once per test session (both site test modules call it with pytest's factory)."""
    if "site" not in _SHARED:
        _SHARED["site"] = build_test_site(tmp_path_factory.mktemp("site-build"))
    return _SHARED["site"]


def local_references(site: Path) -> dict[str, list[str]]:
    """Per page of the site (relative path): every ``href`` and ``src`` it holds, in order."""
    from html.parser import HTMLParser

    class _Refs(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.refs: list[str] = []

        def handle_starttag(self, tag, attrs) -> None:
            self.refs += [value for key, value in attrs if key in ("href", "src") and value is not None]

    out = {}
    for page in sorted(site.rglob("*.html")):
        parser = _Refs()
        parser.feed(page.read_text(encoding="utf-8"))
        out[page.relative_to(site).as_posix()] = parser.refs
    return out
