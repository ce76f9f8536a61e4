#!/usr/bin/env python3
"""Submit a policy to this leaderboard from a checkout, without installing the package.

The same as ``warehouse-marl submit`` (every flag is passed through; see
``--help``), except that the leaderboard folder defaults to the folder of this
script, wherever it is run from::

    python leaderboard/submit.py --check my_policy.py
    python leaderboard/submit.py my_policy.py --name my-team --workers 2
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # the checkout's warehouse_marl, when it is not installed

from warehouse_marl.cli import main  # noqa: E402 - after the path is set

if __name__ == "__main__":  # the guard also keeps spawned workers, which import this file, from running it
    argv = sys.argv[1:]
    if not any(a == "--leaderboard-dir" or a.startswith("--leaderboard-dir=") for a in argv):
        argv += ["--leaderboard-dir", str(HERE)]
    raise SystemExit(main(["submit", *argv]))
