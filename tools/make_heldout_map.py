"""Generate ``baselines/distilled/S2H.txt``: a held-out map of S2's kind that no dispatcher was trained on.

The ``distilled`` dispatcher is trained on S1 and S2 only; its model card reports it against STD on this map,
to show that what it learned is not tied to the two maps' geometry. It is the S2 generator
(``tools/make_maps.py``, :func:`make_s2`) with other parameters: 4 rack blocks 12 ft wide instead of 5 of 10 ft,
so 3 aisles 5 ft wide at other columns, racks shifted 6 ft down and 8 ft shorter, shelf locations every 3 ft, and
the two dock areas moved (4 dock locations each, 3 ft apart, centred at columns 28 and 70). The output is
deterministic.

Usage: ``python tools/make_heldout_map.py [--out baselines/distilled/S2H.txt]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_maps import make_s2, render  # noqa: E402  (a sibling script, not a package)

HEADER = {
    "name": "S2H",
    "source": "warehouse_marl held-out map of S2's kind for the distilled dispatcher; tools/make_heldout_map.py",
    "notes": "regular layout like S2 with shifted racks: 4 rack blocks 12 ft wide and 56 ft long, 3 aisles 5 ft "
    "wide with shelf locations every 3 ft on both faces, 2 dock areas of 4 dock locations 3 ft apart on the bottom "
    "wall; not used in training",
}


def make_s2h():
    """The held-out grid (module docstring)."""
    return make_s2(blocks=4, block_width=12, aisle_width=5, rack_top=16, rack_length=56, shelf_spacing=3,
                   dock_count=4, dock_spacing=3, dock_centres=(28, 70))


def main() -> None:
    """Write the map."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="baselines/distilled/S2H.txt", help="the map file to write")
    args = parser.parse_args()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render(make_s2h(), HEADER))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
