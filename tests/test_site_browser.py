"""The leaderboard site in a real browser: headless Chromium driven by Selenium opens the generated pages over
file:// and checks what a person sees (one row per entry, sorting by a column's heading, every image loaded, every
link a page, no console errors).

Debian's /usr/bin/chromium and /usr/bin/chromedriver are used (``tools/install_browser.sh`` installs them);
Selenium Manager is never asked to download a browser. Without them the tests skip, unless
WAREHOUSE_MARL_REQUIRE_BROWSER=1 (CI), when they fail. WAREHOUSE_MARL_SCREENSHOTS=DIR: screenshots of the index
and the rollout entry's page are written there.
"""

from __future__ import annotations

import os
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from tests.site_fixtures import LIFELONG_ENTRIES, PAPER_ENTRIES, shared_site

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
OPTIONS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync")
TRACK_ENTRIES = {"paper": PAPER_ENTRIES, "lifelong": LIFELONG_ENTRIES}


def _missing() -> str | None:
    """Why the browser tests cannot run here, or ``None``."""
    for tool in (CHROMIUM, CHROMEDRIVER):
        if not tool.is_file():
            return f"{tool} is missing (tools/install_browser.sh installs Chromium and its driver)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e \".[test]\")"
    return None


def _require_browser() -> None:
    """Skip the calling test without a browser, or fail it where WAREHOUSE_MARL_REQUIRE_BROWSER=1."""
    why = _missing()
    if why is not None:
        if os.environ.get("WAREHOUSE_MARL_REQUIRE_BROWSER") == "1":
            pytest.fail(f"WAREHOUSE_MARL_REQUIRE_BROWSER=1 but {why}")
        pytest.skip(why)


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    _require_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for option in (*OPTIONS, f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}",
                   "--window-size=1400,1000"):
        options.add_argument(option)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    browser = webdriver.Chrome(service=Service(executable_path=str(CHROMEDRIVER)), options=options)
    try:
        yield browser
    finally:
        browser.quit()


@pytest.fixture(scope="module")
def site(tmp_path_factory, driver):
    return shared_site(tmp_path_factory)[1]


def _open(driver, path: Path) -> None:
    driver.get(path.as_uri())
    driver.execute_script("return document.readyState")  # get() waits for the load event: images included


def _column(driver, track: str, heading: str) -> list[str]:
    """The texts of one column of a track's table, top to bottom, found by its heading's text."""
    from selenium.webdriver.common.by import By

    table = driver.find_element(By.ID, f"table-{track}")
    headings = [th.text.split("\n")[0] for th in table.find_elements(By.CSS_SELECTOR, "thead th")]
    col = headings.index(heading)
    return [row.find_elements(By.TAG_NAME, "td")[col].text for row in table.find_elements(By.CSS_SELECTOR, "tbody tr")]


def _click_heading(driver, track: str, heading: str) -> None:
    from selenium.webdriver.common.by import By

    for th in driver.find_elements(By.CSS_SELECTOR, f"#table-{track} thead th"):
        if th.text.split("\n")[0] == heading:
            th.click()
            return
    raise AssertionError(f"no heading {heading!r} in the {track} table")


def _severe(driver) -> list[str]:
    return [entry["message"] for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]


def _screenshot(driver, name: str) -> None:
    folder = os.environ.get("WAREHOUSE_MARL_SCREENSHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(Path(folder) / name))


def test_one_row_per_entry_in_each_track(driver, site):
    _open(driver, site / "index.html")
    for track, entries in TRACK_ENTRIES.items():
        names = _column(driver, track, "Entry")
        assert len(names) == len(entries)
        assert {n.rstrip(" †") for n in names} == set(entries)
        assert _column(driver, track, "Rank") == [str(i) for i in range(1, len(entries) + 1)]
    _screenshot(driver, "site_index.png")
    assert _severe(driver) == []


def test_clicking_a_heading_sorts_both_ways(driver, site):
    _open(driver, site / "index.html")
    for track in TRACK_ENTRIES:
        scores = [float(s) for s in _column(driver, track, "Score")]
        _click_heading(driver, track, "Score")
        assert [float(s) for s in _column(driver, track, "Score")] == sorted(scores)
        _click_heading(driver, track, "Score")
        down = [float(s) for s in _column(driver, track, "Score")]
        assert down == sorted(scores, reverse=True) and down != scores  # the rows moved
        _click_heading(driver, track, "Entry")
        names = _column(driver, track, "Entry")
        assert names == sorted(names, key=str.lower)
    assert _severe(driver) == []


def _images_loaded(driver) -> list[tuple[str, int]]:
    return driver.execute_script(
        "return Array.from(document.images).map(function (i) { return [i.src, i.complete ? i.naturalWidth : 0]; });")


def test_every_image_loads_on_the_index_and_an_entry_page(driver, site):
    for page in ("index.html", "entries/paper/rollout.html", "entries/lifelong/std.html", "scenarios/S2A4-v0.html"):
        _open(driver, site / page)
        images = _images_loaded(driver)
        assert images, page
        assert [src for src, width in images if width <= 0] == [], page
        if page == "entries/paper/rollout.html":
            assert any(src.endswith(".gif") for src, _ in images)
            _screenshot(driver, "site_rollout.png")
    assert _severe(driver) == []


def test_every_link_on_the_index_opens_a_page(driver, site):
    from selenium.webdriver.common.by import By

    _open(driver, site / "index.html")
    hrefs = sorted({a.get_attribute("href") for a in driver.find_elements(By.CSS_SELECTOR, "a[href]")})
    local = [h for h in hrefs if h.startswith("file://")]
    assert len(local) == len(hrefs)  # nothing links off the site
    assert len(local) >= 1 + sum(len(e) for e in TRACK_ENTRIES.values())
    for href in local:
        path = Path(unquote(urlparse(href).path))
        assert path.is_file(), href
        driver.get(href)
        assert "warehouse_marl leaderboard" in driver.title, href
        heading = driver.find_element(By.TAG_NAME, "h1").text
        assert heading and "not found" not in heading.lower(), href
        if path.parent.name in TRACK_ENTRIES:  # an entry page: its own name is its heading
            assert heading.startswith(path.stem), href
    assert _severe(driver) == []


def test_the_policy_file_link_shows_the_file(driver, site):
    from selenium.webdriver.common.by import By

    _open(driver, site / "entries" / "paper" / "rollout.html")
    driver.find_element(By.LINK_TEXT, "rollout.py").click()
    assert "make_policy" in driver.find_element(By.TAG_NAME, "body").text
    assert _severe(driver) == []


def test_a_missing_browser_skips_or_fails_as_configured(monkeypatch, tmp_path):
    """Without Chromium the tests skip; with WAREHOUSE_MARL_REQUIRE_BROWSER=1 (CI) they fail instead."""
    import sys

    monkeypatch.setattr(sys.modules[__name__], "CHROMIUM", tmp_path / "no-chromium")
    monkeypatch.delenv("WAREHOUSE_MARL_REQUIRE_BROWSER", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no-chromium is missing"):
        _require_browser()
    monkeypatch.setenv("WAREHOUSE_MARL_REQUIRE_BROWSER", "1")
    with pytest.raises(pytest.fail.Exception, match="WAREHOUSE_MARL_REQUIRE_BROWSER=1 but"):
        _require_browser()
