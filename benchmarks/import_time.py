"""Import time of the package's layers, each in a fresh interpreter, and the heavy libraries each one loads.

    python benchmarks/import_time.py [--repeats 7]

For every module below it starts ``python -c "import <module>"`` ``--repeats`` times and prints the median wall
time of the import alone (measured inside the child with ``time.perf_counter``), the number of
``warehouse_marl`` modules loaded, and which of numpy, gymnasium, pettingzoo, torch, matplotlib and pygame got
imported. ``numpy`` alone is the floor; ``warehouse_marl.core`` loads none of the heavy ones (``tests/test_layers.py``
checks it).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

MODULES = ("numpy", "warehouse_marl.core", "warehouse_marl", "warehouse_marl.envs", "warehouse_marl.cli")
HEAVY = ("numpy", "gymnasium", "pettingzoo", "torch", "matplotlib", "pygame")

_CHILD = """
import json, sys, time
t = time.perf_counter()
import {module}
elapsed = time.perf_counter() - t
print(json.dumps({{
    "s": elapsed,
    "own": sum(1 for m in sys.modules if m.split(".")[0] == "warehouse_marl"),
    "heavy": [h for h in {heavy!r} if h in sys.modules],
}}))
"""


def measure(module: str, repeats: int) -> dict:
    """Median import time of ``module`` over ``repeats`` fresh interpreters, with what it loaded."""
    runs = []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", _CHILD.format(module=module, heavy=HEAVY)],
                             capture_output=True, text=True, check=True).stdout
        runs.append(json.loads(out))
    return {"s": statistics.median(r["s"] for r in runs), "own": runs[-1]["own"], "heavy": runs[-1]["heavy"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="fresh interpreters per module (median reported)")
    args = parser.parse_args()
    print(f"{'module':<22} {'import s':>9} {'own modules':>12}  heavy libraries loaded")
    for module in MODULES:
        r = measure(module, args.repeats)
        print(f"{module:<22} {r['s']:>9.3f} {r['own']:>12}  {', '.join(r['heavy']) or '-'}")


if __name__ == "__main__":
    main()
