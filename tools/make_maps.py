"""Generate the shipped maps ``maps/S1.txt``, ``maps/S2.txt`` and ``maps/W500.txt``.

The paper's Figure 2 is not available, so both maps are reconstructions of what
its text says (README, "Maps"): S1 a LiDAR-mapped real building, irregular,
with about 2 aisles and 1 dock area; S2 a regular virtual layout with about 4
aisles and 2 dock areas. The geometry parameters below were chosen by
calibration (``benchmarks/calibrate.py``). ``W500`` is not from the paper: a
500 x 500 ft example (2,000 shelf locations, 40 docks) for scaling studies
(``benchmarks/sim_scaling.py``). The output is deterministic.

Usage: ``python tools/make_maps.py [--out maps]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

SIZE = 110


def _grid() -> np.ndarray:
    grid = np.full((SIZE, SIZE), ".", dtype="<U1")
    grid[[0, -1], :] = "#"
    grid[:, [0, -1]] = "#"
    return grid


def _docks(grid: np.ndarray, row: int, centre: int, count: int, spacing: int) -> None:
    start = centre - (count - 1) * spacing // 2
    for k in range(count):
        grid[row, start + k * spacing] = "D"


def make_s2(
    blocks: int = 5,
    block_width: int = 10,
    aisle_width: int = 4,
    rack_top: int = 10,
    rack_length: int = 64,
    shelf_spacing: int = 2,
    dock_row: int = 105,
    dock_count: int = 5,
    dock_spacing: int = 2,
    dock_centres: tuple[int, int] = (36, 74),
) -> np.ndarray:
    """S2: a regular layout of rack blocks with aisles between them and two dock areas."""
    grid = _grid()
    left = (SIZE - blocks * block_width - (blocks - 1) * aisle_width) // 2
    rows = slice(rack_top, rack_top + rack_length)
    for b in range(blocks):
        c0 = left + b * (block_width + aisle_width)
        grid[rows, c0 : c0 + block_width] = "#"
        if b < blocks - 1:
            a0, a1 = c0 + block_width, c0 + block_width + aisle_width - 1  # the aisle's two rack faces
            for r in range(rack_top + 1, rack_top + rack_length - 1, shelf_spacing):
                grid[r, a0] = grid[r, a1] = "S"
    for centre in dock_centres:
        _docks(grid, dock_row, centre, dock_count, dock_spacing)
    return grid


def _jagged(rng: np.random.Generator, length: int, amplitude: int) -> np.ndarray:
    """A slowly wandering integer offset, like a wall traced by a LiDAR scan."""
    steps = rng.choice([-1, 0, 0, 0, 0, 1], size=length)
    return np.clip(np.cumsum(steps), -amplitude, amplitude)


def make_s1(
    seed: int = 2019,
    hall: tuple[int, int, int, int] = (12, 98, 14, 96),
    notch: tuple[int, int] = (30, 24),
    rack_cols: tuple[tuple[int, int], ...] = ((30, 37), (42, 51), (56, 63)),
    rack_rows: tuple[int, int] = (22, 78),
    shelf_spacing: int = 2,
    dock_row: int = 90,
    dock_cols: tuple[int, ...] = (76, 77, 78, 79),
    dock_alcove: tuple[int, int] | None = (0, 8),
    num_pillars: int = 10,
    num_clutter: int = 28,
    speckle: float = 0.02,
) -> np.ndarray:
    """S1: an irregular building as a LiDAR map shows it.

    Jagged outer walls with a notch cut out of one corner, three rack rows
    forming 2 aisles (shelf locations on both faces), one dock area by the
    bottom wall, pillars, scattered clutter (pallets, boxes) and speckle: the
    isolated obstacle pixels of a scan.
    """
    rng = np.random.default_rng(seed)
    grid = np.full((SIZE, SIZE), "#", dtype="<U1")  # outside the building is unknown space
    top, bottom, left, right = hall
    west, east = _jagged(rng, SIZE, 2), _jagged(rng, SIZE, 2)
    north, south = _jagged(rng, SIZE, 2), _jagged(rng, SIZE, 1)
    for r in range(top - 2, bottom + 3):
        for c in range(left - 2, right + 3):
            inside = (left + west[r] < c < right + east[r]) and (top + north[c] < r < bottom + south[c])
            if inside:
                grid[r, c] = "."
    grid[top - 2 : top + notch[0], right - notch[1] : right + 3] = "#"  # the north-east corner is an office
    r0, r1 = rack_rows
    for c0, c1 in rack_cols:
        grid[r0:r1, c0 : c1 + 1] = "#"
    for (_, a0), (a1, _) in zip(rack_cols, rack_cols[1:]):  # aisles between consecutive rack rows
        for r in range(r0 + 1, r1 - 1, shelf_spacing):
            grid[r, a0 + 1] = grid[r, a1 - 1] = "S"
    protected = grid != "."  # keep clutter off racks, shelves and the dock area's approach
    protected[r0 - 3 : r1 + 3, rack_cols[0][0] - 3 : rack_cols[-1][1] + 4] = True
    protected[dock_row - 8 :, min(dock_cols) - 5 : max(dock_cols) + 6] = True
    free = np.argwhere(~protected)
    for r, c in free[rng.choice(len(free), size=num_pillars, replace=False)]:
        grid[r : r + 2, c : c + 2] = "#"
    for r, c in free[rng.choice(len(free), size=num_clutter, replace=False)]:
        h, w = rng.integers(1, 4, size=2)
        grid[r : r + h, c : c + w] = "#"
    dots = np.argwhere(grid == ".")
    for r, c in dots[rng.random(len(dots)) < speckle]:
        if protected[r, c]:
            continue
        walls = (grid[r - 1 : r + 2, c - 1 : c + 2] == "#").sum()
        if walls >= 2:  # speckle clings to surfaces, as in a scan
            grid[r, c] = "#"
    if dock_alcove is not None:  # a bay walled on both sides: AMRs going in and out pass each other
        extra, depth = dock_alcove
        c0, c1 = min(dock_cols) - extra - 1, max(dock_cols) + extra + 1
        grid[dock_row - depth : dock_row + 1, [c0, c1]] = "#"
        grid[dock_row - depth : dock_row + 1, c0 + 1 : c1] = "."
        grid[dock_row + 1 : dock_row + 3, c0 : c1 + 1] = "#"
    for c in dock_cols:
        grid[dock_row, c] = "D"
    return grid


def make_w500(
    size: int = 500,
    band_tops: tuple[int, int] = (40, 270),
    band_length: int = 202,
    blocks: int = 11,
    block_width: int = 30,
    aisle_width: int = 6,
    shelf_spacing: int = 4,
    dock_row: int = 490,
    dock_centres: tuple[int, ...] = (100, 200, 300, 400),
    dock_count: int = 10,
    dock_spacing: int = 3,
) -> np.ndarray:
    """W500 (not from the paper): two bands of rack blocks, 20 aisles, 2,000 shelf locations, 4 dock areas of 10."""
    grid = np.full((size, size), ".", dtype="<U1")
    grid[[0, -1], :] = "#"
    grid[:, [0, -1]] = "#"
    left = (size - blocks * block_width - (blocks - 1) * aisle_width) // 2
    for top in band_tops:
        rows = slice(top, top + band_length)
        for b in range(blocks):
            c0 = left + b * (block_width + aisle_width)
            grid[rows, c0 : c0 + block_width] = "#"
            if b < blocks - 1:
                a0, a1 = c0 + block_width, c0 + block_width + aisle_width - 1
                for r in range(top + 1, top + band_length - 1, shelf_spacing):
                    grid[r, a0] = grid[r, a1] = "S"
    for centre in dock_centres:
        _docks(grid, dock_row, centre, dock_count, dock_spacing)
    return grid


def render(grid: np.ndarray, header: dict[str, str]) -> str:
    lines = [f"{k}: {v}" for k, v in header.items()] + [""] + ["".join(row) for row in grid]
    return "\n".join(lines) + "\n"


S2_HEADER = {
    "name": "S2",
    "source": "warehouse_marl reconstruction of the paper's virtual environment S2 (Figure 2b); tools/make_maps.py",
    "notes": "regular layout: 5 rack blocks 10 ft wide and 64 ft long, 4 aisles 4 ft wide with shelf locations "
    "every 2 ft on both faces, 2 dock areas of 5 dock locations 2 ft apart on the bottom wall; calibrated under "
    "STD against Tables 2-5 (README)",
}


S1_HEADER = {
    "name": "S1",
    "source": "warehouse_marl reconstruction of the paper's LiDAR-mapped real warehouse S1 (Figure 2a); "
    "tools/make_maps.py",
    "notes": "irregular building: jagged walls, a notched corner, pillars, clutter and scan speckle; 3 rack rows "
    "forming 2 aisles 4 ft wide with shelf locations every 2 ft on both faces; 1 dock area of 4 adjacent dock "
    "locations in a walled bay on the bottom wall; calibrated under STD against Tables 2-5 (README)",
}


W500_HEADER = {
    "name": "W500",
    "source": "warehouse_marl example map, not from the paper; tools/make_maps.py",
    "notes": "500 x 500 ft: two bands of 11 rack blocks 30 ft wide and 202 ft long, 20 aisles 6 ft wide with shelf "
    "locations every 4 ft on both faces (2,000), 4 dock areas of 10 dock locations 3 ft apart near the bottom "
    "wall (40); for scaling studies, uncalibrated",
}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "maps",
                        help="folder to write S1.txt, S2.txt and W500.txt into")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "S1.txt").write_text(render(make_s1(), S1_HEADER))
    (args.out / "S2.txt").write_text(render(make_s2(), S2_HEADER))
    (args.out / "W500.txt").write_text(render(make_w500(), W500_HEADER))


if __name__ == "__main__":
    main()
