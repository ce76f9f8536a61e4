"""Screenshots of the generated site for the README: docs/site_index.png and docs/site_rollout.png.

Opens SITE/index.html (and SITE/entries/paper/rollout.html) over file:// in headless Chromium driven by Selenium,
with Debian's /usr/bin/chromium and /usr/bin/chromedriver (or --chromium / --chromedriver); Selenium Manager is
never asked to download anything. Run by ``make site`` after ``warehouse-marl leaderboard --html site``.

    python tools/site_screenshot.py [--site site] [--out docs]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
OPTIONS = ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync")
"""Chromium's options: headless, and nothing that reaches the network on its own."""

SHOTS = {"site_index.png": "index.html", "site_rollout.png": "entries/paper/rollout.html"}
"""Screenshot file -> page of the site."""


def make_driver(profile: str, chromium: str = CHROMIUM, chromedriver: str = CHROMEDRIVER, width: int = 1400,
                height: int = 1000):
    """A headless Chromium WebDriver with a throwaway profile folder, its browser log kept."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for option in (*OPTIONS, f"--user-data-dir={profile}", f"--window-size={width},{height}"):
        options.add_argument(option)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(executable_path=chromedriver), options=options)


def full_page_screenshot(driver, path: Path, width: int = 1400) -> None:
    """Resize the window to the page's height (at most 4,000 px) and save a PNG of it."""
    driver.set_window_size(width, 800)  # measured at a small height: scrollHeight is at least the window's
    height = driver.execute_script("return document.documentElement.scrollHeight")
    driver.set_window_size(width, min(int(height) + 100, 4000))
    driver.save_screenshot(str(path))


def main(argv=None) -> int:
    """Write the screenshots; exit status 1 with one line if a page or the browser is missing."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--site", default="site", help="the generated site's folder (default: site)")
    parser.add_argument("--out", default="docs", help="where the PNGs go (default: docs)")
    parser.add_argument("--chromium", default=CHROMIUM, help=f"the browser (default: {CHROMIUM})")
    parser.add_argument("--chromedriver", default=CHROMEDRIVER, help=f"its driver (default: {CHROMEDRIVER})")
    args = parser.parse_args(argv)
    site, out = Path(args.site).resolve(), Path(args.out)
    for tool in (args.chromium, args.chromedriver):
        if not Path(tool).is_file():
            print(f"site_screenshot: {tool} is missing (tools/install_browser.sh installs Chromium)", file=sys.stderr)
            return 1
    pages = {shot: site / page for shot, page in SHOTS.items()}
    missing = [str(p) for p in pages.values() if not p.is_file()]
    if missing:
        print(f"site_screenshot: {missing[0]} is missing; build the site first (make site)", file=sys.stderr)
        return 1
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="site-screenshot-") as profile:
        driver = make_driver(profile, args.chromium, args.chromedriver)
        try:
            for shot, page in pages.items():
                driver.get(page.as_uri())
                full_page_screenshot(driver, out / shot)
                print(f"Wrote {out / shot}")
        finally:
            driver.quit()
    return 0


if __name__ == "__main__":
    sys.exit(main())
