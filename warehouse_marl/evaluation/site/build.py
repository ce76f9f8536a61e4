"""Building the site: read both tracks, draw the pictures, fill the templates, and move the site into place at once.

The site is written into a temporary folder next to the target and renamed over it when complete, so a failure
(a bad entry, a policy that fails when its replay is recorded, a full disk) leaves the target as it was. A
generated site holds :data:`MARKER`; a non-empty folder without it is refused unless ``force``, so a typo cannot
replace someone's folder.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Callable

from warehouse_marl._version import __version__
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation import leaderboard as lb
from warehouse_marl.evaluation.site import pages, plots, replays
from warehouse_marl.evaluation.site.cache import default_cache_dir

MARKER = ".warehouse-marl-site"
"""The file that marks a folder as a site written by :func:`build_site` (it may be replaced without ``force``)."""

TRACK_TITLES = {"paper": "Paper track", "lifelong": "Lifelong track"}
"""Each track's heading."""

_TRACK_ABOUT = {
    "paper": "The paper's three scenarios (S1A2, S2A3, S2A4): 20 tasks known at t = 0, ranked by makespan.",
    "lifelong": "Tasks keep arriving until a horizon of 5,000 steps: ranked by mean flow time (Poisson arrivals) or "
                "throughput (a pool of tasks, inverted so that lower is better).",
}

_DEFAULT_REPLICATIONS = 100  # STD's seeds on a scenario no entry has scored yet: the official count


class SiteError(ValueError):
    """The site cannot be written where asked (a file, or a folder of something else); one line."""


@dataclass
class SiteResult:
    """What :func:`build_site` wrote.

    Attributes:
        out: The site's folder.
        pages: The HTML pages, relative to ``out``.
        images: The PNG and GIF files, relative to ``out``.
        seconds: The generation time.
    """

    out: Path
    pages: list[str] = field(default_factory=list)
    images: list[str] = field(default_factory=list)
    seconds: float = 0.0


def check_target(out: str | Path, force: bool = False) -> Path:
    """``out`` as a path, checked to be writable as a site: missing, empty, a generated site, or ``force``.

    Raises:
        SiteError: ``out`` is a file, or a non-empty folder without :data:`MARKER` (and not ``force``).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SiteError(f"--html {str(out)!r}: is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file() and not force:
        raise SiteError(f"--html {str(out)!r}: a non-empty folder that is not a generated site (no {MARKER}); "
                        "pass --force to replace it")
    if not out.parent.is_dir():
        raise SiteError(f"--html {str(out)!r}: the folder {str(out.parent)!r} does not exist")
    return out


def _model_card(repo: Path, entry: dict) -> str | None:
    """The repository path of an entry's model card, if there is one: ``baselines/<folder>/README.md`` for the
    folder named like the entry or its policy file, or a prefix of that name (``paper_dqn_shield`` ->
    ``paper_dqn``)."""
    names = [entry["name"].replace("-", "_"), Path(entry["policy_file"]).stem]
    for name in names:
        parts = name.split("_")
        for k in range(len(parts), 0, -1):
            folder = "_".join(parts[:k])
            if (repo / "baselines" / folder / "README.md").is_file():
                return f"baselines/{folder}/README.md"
    return None


def _rules(scenario) -> list[tuple[str, str]]:
    """The rules that matter for a scenario, as (name, value) lines."""
    c = scenario.config
    rules = [("AMRs", str(c.num_amrs))]
    stream = c.stream
    if stream.kind == "batch":
        rules.append(("Tasks", f"{c.num_tasks}, all known at t = 0; the replication ends at the last delivery "
                               f"(at most {c.max_steps:,} steps)"))
    elif stream.kind == "poisson":
        rate = f"{stream.rate:g} tasks per step" if stream.rate is not None else f"piecewise rates {stream.rates}"
        rules.append(("Arrivals", f"Poisson, {rate}"))
    elif stream.kind == "pool":
        rules.append(("Arrivals", f"a pool of {stream.pool_size} tasks; each delivery reveals the next"))
    else:
        rules.append(("Arrivals", f"a trace ({stream.trace})"))
    if c.horizon is not None:
        rules.append(("Horizon", f"{c.horizon:,} steps, the first {c.warmup:,} left out of the measures"))
    if c.max_visible is not None:
        rules.append(("Visible tasks", f"the oldest {c.max_visible} unassigned tasks"))
    rules.append(("Motion", f"{c.speed_cells} ft per step; loading {c.load_steps} and unloading {c.unload_steps} "
                            "steps"))
    rules.append(("Retrievals", f"{100 * c.retrieval_prob:g}% of tasks (the rest are storage)"))
    t = c.traffic
    rules.append(("Traffic", f"closer than {t.radius_ft:g} ft: a traffic event, and a hold of {t.hold_steps} steps "
                             f"({t.holders} AMRs)"))
    for label, d in (("Breakdowns", c.breakdowns), ("Delays", c.delays)):
        rules.append((label, "none" if d is None else
                      f"probability {d.prob:g} per AMR and step, {d.min_steps}-{d.max_steps} steps"))
    if c.breakdowns is not None:
        rules.append(("Task of a broken-down AMR", c.on_breakdown))
    rules.append(("Primary measure", scenario.primary))
    return rules


def _mean(values) -> float:
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return math.fsum(values) / len(values) if values else math.nan


def _copy_static(site: Path) -> list[str]:
    out = site / "static"
    out.mkdir()
    names = []
    for item in resources.files(__package__).joinpath("static").iterdir():
        if item.name.endswith((".css", ".js")):
            (out / item.name).write_bytes(item.read_bytes())
            names.append(f"static/{item.name}")
    return names


def _write(site: Path, relpath: str, data: bytes, written: list[str]) -> str:
    path = site / relpath
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    written.append(relpath)
    return relpath


def _load_tracks(board_dir: Path, bounds_path) -> list[dict]:
    """Per track: its entries (validated), ranked rows, bounds and (paper) mean best-known makespans."""
    tracks = []
    for track in lb.TRACKS:
        entries = lb.load_track(board_dir, track)
        rows = lb.rank_track(entries, track, bounds_path, board_dir)
        for row in rows:  # the p99 beside the median, over the same scenarios
            row["ms_p99"] = _mean(p["cpu_ms_p99"] for p in row["per_scenario"].values())
        sids = lb.track_scenario_ids(entries, track)  # the table's columns: the scenarios the entries have
        tracks.append({"id": track, "title": TRACK_TITLES.get(track, track), "about": _TRACK_ABOUT.get(track, ""),
                       "sids": sids, "entries": entries, "rows": rows,
                       "pages": list(dict.fromkeys([*lb.TRACK_SCENARIOS[track], *sids])),  # a page each
                       "bounds": lb.track_bound_rows(entries, track, bounds_path),
                       "best_known": lb.best_known_means(entries) if track == "paper" else {},
                       "uncommitted": any(not r["committed"] for r in rows)})
    return tracks


def _build(site: Path, board_dir: Path, tracks: list[dict], cache_dir: Path | None, with_replays: bool,
           log: Callable[[str], None]) -> SiteResult:
    result = SiteResult(out=site)
    images = result.images
    _copy_static(site)
    common = {"nav_tracks": [t["id"] for t in tracks], "version": __version__}
    repo = board_dir.resolve().parent
    for t in tracks:
        replications = t["entries"][0]["replications"] if t["entries"] else _DEFAULT_REPLICATIONS
        log(f"{t['id']} track: STD on {len(t['pages'])} scenarios")
        std = {sid: plots.std_rows(sid, replications, cache_dir) for sid in t["pages"]}
        t["scenarios"] = []
        for sid in t["pages"]:
            scenario = get_scenario(sid)
            wmap = scenario.load_map()
            t["scenarios"].append({
                "id": sid, "description": scenario.description, "measure": scenario.primary,
                "measure_label": plots.MEASURE_LABELS.get(scenario.primary, scenario.primary),
                "map_name": Path(scenario.map_path).name, "map_sha256": wmap.sha256, "height": wmap.shape[0],
                "width": wmap.shape[1],
            })
        if t["rows"]:
            t["compute_chart"] = _write(site, f"images/compute-{t['id']}.png",
                                        lb.render_compute_chart(t["rows"], t["id"]), images)
            t["diff_chart"] = _write(site, f"images/chart-{t['id']}.png", lb.render_chart(t["entries"]), images)
        for s in t["scenarios"]:
            sid = s["id"]
            map_image = _write(site, f"images/map-{sid}.png", plots.map_png(sid), images)
            rows = [(r, r["per_scenario"][sid]) for r in t["rows"] if sid in r["per_scenario"]]
            std_mean = _mean(r[s["measure"]] for r in std[sid])
            best = t["best_known"].get(sid)
            best_gaps = None if best is None else {
                r["name"]: lb.entry_gap_closed(r["entry"]["scenarios"][sid], best) for r, _ in rows}
            result.pages.append(pages.write_page(
                site, f"scenarios/{sid}.html", "scenario.html", s=s, track=t, rows=rows, map_image=map_image,
                rules=_rules(get_scenario(sid)), std_mean=std_mean, bound=t["bounds"].get(sid), best=best,
                best_gaps=best_gaps, replications=len(std[sid]), **common))
        for row in t["rows"]:
            result.pages.append(_entry_page(site, t, row, std, repo, board_dir, cache_dir, with_replays, images,
                                            common, log))
    result.pages.insert(0, pages.write_page(site, "index.html", "index.html", tracks=tracks, **common))
    return result


def _entry_page(site: Path, t: dict, row: dict, std: dict, repo: Path, board_dir: Path, cache_dir: Path | None,
                with_replays: bool, images: list[str], common: dict, log: Callable[[str], None]) -> str:
    e, name = row["entry"], row["name"]
    scenarios = []
    for sid in t["sids"]:
        if sid not in row["per_scenario"]:
            continue
        p, block = row["per_scenario"][sid], e["scenarios"][sid]
        scenarios.append({"id": sid, "measure": p["measure"], "p": p, "mean": block["metrics"][p["measure"]]["mean"],
                          "sd": block["metrics"][p["measure"]]["std"], "std_mean": p["std_mean"],
                          "diff": block["vs_std"][p["measure"]], "lookahead": lb.format_lookahead(block["lookahead"])})
    scatter = _write(site, f"images/seeds-{t['id']}-{name}.png", plots.per_seed_scatter(e, t["sids"], std), images)
    files = lb.baseline_files(board_dir, e) if row["committed"] else None
    policy_href = None
    if files is not None:
        policy_href = _write(site, f"files/{e['policy_file']}.txt", files[0].read_bytes(), [])
    sid, seed, steps = replays.replay_target(t["id"])
    replay, missing = None, "no replay: the policy file is not in the repository"
    if files is not None and not with_replays:
        missing = "no replay: this site was built without replays"
    elif files is not None:
        log(f"{t['id']} track: replay of {name} on {sid}, seed {seed}")
        gif = replays.replay_gif(e, t["id"], files[0], files[1], cache_dir)
        replay = _write(site, f"images/replay-{t['id']}-{name}.gif", gif, images)
    return pages.write_page(
        site, f"entries/{t['id']}/{name}.html", "entry.html", e=e, row=row, track=t, scenarios=scenarios,
        scatter=scatter, policy_href=policy_href, model_card=_model_card(repo, e), replay=replay,
        replay_missing=missing, replay_sid=sid, replay_seed=seed, replay_steps=steps, **common)


def build_site(
    out: str | Path,
    leaderboard_dir: str | Path = "leaderboard",
    *,
    force: bool = False,
    cache_dir: str | Path | None | bool = True,
    bounds_path: str | Path | None = None,
    with_replays: bool = True,
    log: Callable[[str], None] | None = None,
) -> SiteResult:
    """Write the leaderboard's static site into ``out`` (module docstring), replacing an earlier one atomically.

    Args:
        out: The site's folder (created; a generated site there is replaced).
        leaderboard_dir: The leaderboard folder (``entries/``, ``lifelong/entries/``, ``baselines/``).
        force: Replace ``out`` even when it is a non-empty folder that is not a generated site.
        cache_dir: Where replays and STD's rows are cached: ``True`` for :func:`default_cache_dir`, a folder, or
            ``None`` / ``False`` for no cache.
        bounds_path: The lower-bounds file (default: the shipped one).
        with_replays: Record and draw each committed entry's replay.
        log: Called with a line before each slow step (default: nothing).

    Returns:
        What was written, with paths relative to ``out``.

    Raises:
        SiteError: ``out`` cannot hold the site (:func:`check_target`), or the leaderboard folder is missing.
        EntryError, LeaderboardError: An entry is invalid; nothing was written.
        SubmissionRejected: A committed policy failed when its replay was recorded; nothing was written.
    """
    start = time.perf_counter()
    out = check_target(out, force)
    board_dir = Path(leaderboard_dir)
    if not board_dir.is_dir():
        raise SiteError(f"--leaderboard-dir {str(board_dir)!r}: no such folder")
    if cache_dir is True:
        cache_dir = default_cache_dir()
    cache = Path(cache_dir) if cache_dir else None
    tracks = _load_tracks(board_dir, bounds_path)  # every entry validated before anything is written
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    try:
        result = _build(tmp, board_dir, tracks, cache, with_replays, log or (lambda line: None))
        (tmp / MARKER).write_text(f"written by warehouse-marl {__version__}; safe to replace\n", encoding="utf-8")
        os.chmod(tmp, 0o755)  # mkdtemp makes it private; a site is for reading
        _swap(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    result.out = out
    result.seconds = time.perf_counter() - start
    return result


def _swap(new: Path, out: Path) -> None:
    """Move ``new`` to ``out``; an existing ``out`` is renamed aside first and removed after."""
    if not out.exists():
        os.replace(new, out)
        return
    old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old-"))
    os.replace(out, old / "site")
    try:
        os.replace(new, out)
    except BaseException:
        os.replace(old / "site", out)
        raise
    finally:
        shutil.rmtree(old, ignore_errors=True)


__all__ = ["MARKER", "TRACK_TITLES", "SiteError", "SiteResult", "build_site", "check_target"]
