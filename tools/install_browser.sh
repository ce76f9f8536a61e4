#!/usr/bin/env bash
# Headless Chromium and its WebDriver for the browser tests (tests/test_site_browser.py): Debian's chromium and
# chromium-driver, installed with apt-get where they are missing and the machine can (root, or sudo without a
# password). Elsewhere it says how and exits 0: the browser tests then skip.
set -euo pipefail
if command -v chromium >/dev/null && command -v chromedriver >/dev/null; then
    exit 0
fi
if command -v apt-get >/dev/null; then
    if [ "$(id -u)" = 0 ]; then
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null
        exit 0
    elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
        sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null
        exit 0
    fi
fi
echo "tools/install_browser.sh: no chromium/chromedriver and no way to install them here (Debian: apt-get install chromium chromium-driver); the browser tests will skip" >&2
