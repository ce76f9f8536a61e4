"""The leaderboard's static site (``warehouse-marl leaderboard --html``) without a browser: its pages and links,
bad input, and the atomic write. The site is built once per session from a small scored board
(tests/site_fixtures.py); tests/test_site_browser.py opens the same site in Chromium."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from tests.site_fixtures import LIFELONG_ENTRIES, PAPER_ENTRIES, UNCOMMITTED, local_references, shared_site
from warehouse_marl.cli import main
from warehouse_marl.evaluation import leaderboard as lb
from warehouse_marl.evaluation.site import MARKER, SiteError, build_site, pages

TRACK_ENTRIES = {"paper": PAPER_ENTRIES, "lifelong": LIFELONG_ENTRIES}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    return shared_site(tmp_path_factory)


@pytest.fixture
def quick_charts(monkeypatch):
    """The paired-difference chart as a stub, for the tests that build the site again and do not look at it."""
    stub = (Path(__file__).resolve().parents[1] / "leaderboard" / "chart.png").read_bytes()
    monkeypatch.setattr(lb, "render_chart", lambda entries: stub)


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_pages_exist_and_marker(built):
    board, site, result = built
    assert (site / MARKER).is_file()
    expected = {"index.html"}
    for track, entries in TRACK_ENTRIES.items():
        expected |= {f"entries/{track}/{name}.html" for name in entries}
        expected |= {f"scenarios/{sid}.html" for sid in lb.TRACK_SCENARIOS[track]}
    written = {p.relative_to(site).as_posix() for p in site.rglob("*.html")}
    assert written == expected
    assert sorted(result.pages) == sorted(expected)
    assert all((site / image).is_file() and (site / image).stat().st_size > 0 for image in result.images)
    assert not [p for p in site.parent.iterdir() if ".partial-" in p.name or ".old-" in p.name]


def test_every_local_link_and_image_resolves(built):
    _, site, _ = built
    refs = local_references(site)
    checked = 0
    for page, values in refs.items():
        for value in values:
            assert not re.match(r"^[a-z]+:", value) or value.startswith("data:"), f"{page}: external {value!r}"
            assert not value.startswith("/"), f"{page}: absolute link {value!r}"
            if value.startswith("data:"):
                continue
            path, _, fragment = value.partition("#")
            target = (site / page).parent / path if path else site / page
            assert target.resolve().is_file(), f"{page}: {value!r} does not resolve"
            assert target.resolve().is_relative_to(site.resolve()), f"{page}: {value!r} leaves the site"
            if fragment:
                assert f'id="{fragment}"' in target.read_text(encoding="utf-8"), f"{page}: no #{fragment}"
            checked += 1
    assert checked > 50


def test_nothing_fetched_from_elsewhere(built):
    _, site, _ = built
    for path in [*site.rglob("*.html"), *site.rglob("*.css"), *site.rglob("*.js")]:
        text = path.read_text(encoding="utf-8")
        assert "fetch(" not in text and "XMLHttpRequest" not in text and "@import" not in text, path
        assert not re.search(r"""(src|href)=["']https?:""", text), path


def test_index_tables_have_one_row_per_entry(built):
    _, site, _ = built
    html = (site / "index.html").read_text(encoding="utf-8")
    for track, entries in TRACK_ENTRIES.items():
        table = html.split(f'id="table-{track}"', 1)[1].split("</table>", 1)[0]
        body = table.split("<tbody>", 1)[1]
        assert body.count("<tr>") == len(entries)
        for name in entries:
            assert f'href="entries/{track}/{name}.html"' in body
    assert html.count('class="marker"') >= 2  # the uncommitted entry's dagger and the note under its table
    assert 'images/compute-paper.png' in html and 'images/chart-lifelong.png' in html


def test_entry_pages_replay_or_say_why_not(built):
    _, site, _ = built
    for track, entries in TRACK_ENTRIES.items():
        for name in entries:
            html = (site / "entries" / track / f"{name}.html").read_text(encoding="utf-8")
            assert f"images/seeds-{track}-{name}.png" in html
            if name == UNCOMMITTED:
                assert "no replay: the policy file is not in the repository" in html
                assert not (site / "images" / f"replay-{track}-{name}.gif").exists()
            else:
                gif = site / "images" / f"replay-{track}-{name}.gif"
                assert gif.read_bytes()[:6] == b"GIF89a"
                assert f"images/replay-{track}-{name}.gif" in html
                assert (site / "files" / f"{Path(entries[name]).name}.txt").is_file()


def test_scenario_pages_show_rules_and_reference_numbers(built):
    _, site, _ = built
    html = (site / "scenarios" / "S2A8-P85B-v0.html").read_text(encoding="utf-8")
    assert "images/map-S2A8-P85B-v0.png" in html
    assert "Breakdowns" in html and "probability 0.001" in html and "5,000 steps" in html
    assert "STD&#39;s mean" in html or "STD's mean" in html
    paper = (site / "scenarios" / "S2A4-v0.html").read_text(encoding="utf-8")
    assert "20, all known at t = 0" in paper and "Lower bound" in paper
    # the shipped best-known solutions cover the board's seeds: their mean, and each entry's gap closed against it
    assert "Best known (with traffic)" in paper and "of best-known" in paper
    assert "Best known" not in html  # a lifelong scenario has none


def test_cli_rebuilds_a_generated_site_and_reports(built, tmp_path, monkeypatch, capsys, quick_charts):
    board, site, _ = built
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))  # not the user's cache
    shutil.copytree(site.parent / "cache", tmp_path / "xdg" / "warehouse_marl")  # the fixture's replays
    out = tmp_path / "out"
    shutil.copytree(site, out)  # a generated site: replaced without --force
    (out / "stale.html").write_text("old")
    assert main(["leaderboard", "--leaderboard-dir", str(board), "--html", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert re.search(r"^Wrote \d+ pages, \d+ images to .* in [0-9.]+ s\.$", stdout.splitlines()[-1])
    assert "entries/paper/rollout.html" in stdout.splitlines()
    assert not (out / "stale.html").exists() and (out / MARKER).is_file()


def test_bad_targets_are_one_line_errors(built, tmp_path, capsys):
    board, _, _ = built
    a_file = tmp_path / "a-file"
    a_file.write_text("keep")
    assert main(["leaderboard", "--leaderboard-dir", str(board), "--html", str(a_file)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "is a file" in err and a_file.read_text() == "keep"
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main(["leaderboard", "--leaderboard-dir", str(board), "--html", str(foreign)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--force" in err and _listing(foreign) == {"notes.txt": b"mine"}


def test_force_replaces_a_foreign_folder(built, tmp_path, quick_charts):
    board, _, _ = built
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(SiteError):
        build_site(foreign, board, with_replays=False, cache_dir=tmp_path / "cache")
    build_site(foreign, board, force=True, with_replays=False, cache_dir=tmp_path / "cache")
    assert not (foreign / "notes.txt").exists() and (foreign / "index.html").is_file()
    assert "this site was built without replays" in (foreign / "entries/paper/std.html").read_text()


@pytest.mark.parametrize("edit, field", [
    (lambda e: e.update(schema_version=e["schema_version"] - 1), "schema_version"),
    (lambda e: e.update(track="bogus"), "track"),
])
def test_an_invalid_entry_is_one_line_and_leaves_the_site(built, tmp_path, capsys, edit, field):
    board, site, _ = built
    copy = shutil.copytree(board, tmp_path / "board")
    path = copy / "entries" / "std.json"
    entry = json.loads(path.read_text())
    edit(entry)
    path.write_text(json.dumps(entry))
    out = shutil.copytree(site, tmp_path / "out")
    before = _listing(out)
    assert main(["leaderboard", "--leaderboard-dir", str(copy), "--html", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(path) in err and f"field {field}" in err
    assert _listing(out) == before


def test_a_failure_mid_build_leaves_the_site_as_it_was(built, tmp_path, monkeypatch, quick_charts):
    board, site, _ = built
    out = shutil.copytree(site, tmp_path / "out")
    before = _listing(out)
    real = pages.write_page

    def failing(folder, relpath, template, **context):
        if relpath.startswith("entries/lifelong/"):  # late: most of the site is written by then
            raise OSError("disk full")
        return real(folder, relpath, template, **context)

    monkeypatch.setattr(pages, "write_page", failing)
    with pytest.raises(OSError, match="disk full"):
        build_site(out, board, with_replays=False, cache_dir=site.parent / "cache")
    assert _listing(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left beside it


def test_model_cards_are_found_by_name_or_policy_file(tmp_path):
    from warehouse_marl.evaluation.site.build import _model_card

    (tmp_path / "baselines" / "paper_dqn").mkdir(parents=True)
    (tmp_path / "baselines" / "paper_dqn" / "README.md").write_text("# card\n")
    assert _model_card(tmp_path, {"name": "paper-dqn-shield", "policy_file": "x.py"}) == "baselines/paper_dqn/README.md"
    assert _model_card(tmp_path, {"name": "mine", "policy_file": "paper_dqn.py"}) == "baselines/paper_dqn/README.md"
    assert _model_card(tmp_path, {"name": "std", "policy_file": "std.py"}) is None
