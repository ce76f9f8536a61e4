"""Warehouse maps: parsing, validation and the per-map lookup tables.

A map is a plain-text file (format in ``maps/README.md``)::

    name: S2
    source: hand-designed regular layout
    notes: free text

    ##########
    #..S..S..#
    #..#..#..#
    #..D..D..#
    ##########

Header lines ``key: value`` come first, then one blank line, then the grid, one
glyph a cell, 1 ft x 1 ft each. Cells are ``(row, col)``; their flat index is
``cell = row * width + col``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

OBSTACLE, FLOOR, SHELF, DOCK = 0, 1, 2, 3
"""Cell kinds, the values of :attr:`WarehouseMap.kinds`."""

GLYPHS = {"#": OBSTACLE, ".": FLOOR, "S": SHELF, "D": DOCK}
"""The legend: ``#`` obstacle (rack, wall, clutter), ``.`` floor, ``S`` shelf
location, ``D`` dock location. Shelf and dock locations are floor an AMR stands
on to pick up or drop off a pallet."""

REQUIRED_HEADER = ("name", "source", "notes")

# Neighbour order N, S, W, E: also the tie-break order of every shortest route.
_STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))


class MapError(ValueError):
    """A map file or grid is invalid; the message starts with ``file:row:col``."""


@dataclass(frozen=True, eq=False)
class WarehouseMap:
    """A validated warehouse grid and the tables every simulation of it shares.

    Attributes:
        name: The header's ``name``.
        header: Every header field, in file order.
        kinds: ``(height, width) int8`` cell kinds (``OBSTACLE`` .. ``DOCK``).
        sha256: Hex digest of the file's bytes (of the canonical text for a
            map built from a string), tying results to exact map bytes.
        source_path: Where it was read from, or ``None``.
    """

    name: str
    header: dict[str, str]
    kinds: np.ndarray
    sha256: str
    source_path: Path | None = None
    # Derived tables, filled in __post_init__.
    passable: np.ndarray = field(init=False, repr=False)  # (height*width,) bool
    neighbours: np.ndarray = field(init=False, repr=False)  # (height*width, 4) int32, -1 = none
    shelf_cells: np.ndarray = field(init=False, repr=False)  # (num_shelves,) int32
    dock_cells: np.ndarray = field(init=False, repr=False)  # (num_docks,) int32
    start_cells: np.ndarray = field(init=False, repr=False)  # (num_starts,) int32
    rows: np.ndarray = field(init=False, repr=False)  # (height*width,) int32 row of each cell
    cols: np.ndarray = field(init=False, repr=False)  # (height*width,) int32 col of each cell

    def __post_init__(self) -> None:
        height, width = self.kinds.shape
        flat = self.kinds.ravel()
        passable = flat != OBSTACLE
        rows, cols = np.divmod(np.arange(height * width, dtype=np.int32), width)
        neighbours = np.full((height * width, 4), -1, dtype=np.int32)
        for k, (dr, dc) in enumerate(_STEPS):
            r, c = rows + dr, cols + dc
            inside = (r >= 0) & (r < height) & (c >= 0) & (c < width)
            target = np.where(inside, r * width + c, 0)
            ok = inside & passable & passable[target]
            neighbours[ok, k] = target[ok]
        component = _component(neighbours, np.flatnonzero(flat >= SHELF), passable)
        starts = np.flatnonzero((flat == FLOOR) & component).astype(np.int32)
        for name, value in (
            ("passable", passable),
            ("neighbours", neighbours),
            ("shelf_cells", np.flatnonzero(flat == SHELF).astype(np.int32)),
            ("dock_cells", np.flatnonzero(flat == DOCK).astype(np.int32)),
            ("start_cells", starts),
            ("rows", rows),
            ("cols", cols),
        ):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        self.kinds.setflags(write=False)

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` in cells (feet)."""
        return self.kinds.shape

    @property
    def num_cells(self) -> int:
        """``height * width``."""
        return self.kinds.size

    def cell(self, row: int, col: int) -> int:
        """Flat index of ``(row, col)``."""
        return row * self.kinds.shape[1] + col

    def rc(self, cells) -> np.ndarray:
        """``(..., 2)`` int32 ``(row, col)`` of flat cell indices."""
        cells = np.asarray(cells)
        return np.stack([self.rows[cells], self.cols[cells]], axis=-1)

    def to_text(self) -> str:
        """The map in file format (header, blank line, grid)."""
        inverse = {v: k for k, v in GLYPHS.items()}
        lines = [f"{k}: {v}" for k, v in self.header.items()] + [""]
        lines += ["".join(inverse[v] for v in row) for row in self.kinds.tolist()]
        return "\n".join(lines) + "\n"


def _component(neighbours: np.ndarray, seeds: np.ndarray, passable: np.ndarray) -> np.ndarray:
    """Cells 4-connected to ``seeds[0]`` (all False if there are no seeds)."""
    reached = np.zeros(len(passable), dtype=bool)
    if len(seeds) == 0:
        return reached
    frontier = seeds[:1]
    reached[frontier] = True
    while len(frontier):
        nxt = neighbours[frontier].ravel()
        nxt = np.unique(nxt[nxt >= 0])
        frontier = nxt[~reached[nxt]]
        reached[frontier] = True
    return reached


_BOM = b"\xef\xbb\xbf"  # UTF-8's byte-order mark


def parse_map(text: str, filename: str = "<string>", sha256: str | None = None) -> WarehouseMap:
    """Parse and validate map text.

    Args:
        text: The file's content.
        filename: Used in error messages.
        sha256: The digest to record; defaults to that of ``text`` encoded UTF-8.

    Raises:
        MapError: ``file:row:col: problem``, with ``row``/``col`` the 0-based grid
            cell (``file:0:0`` for problems of the whole file or its header).
    """
    lines = text.removeprefix("\ufeff").splitlines()
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip():
        key, sep, value = lines[i].partition(":")
        if not sep or not key.strip().isidentifier():
            raise MapError(
                f"{filename}:0:0: header line {i + 1} is not 'key: value' ({lines[i]!r}); "
                "the header ends at the first blank line"
            )
        header[key.strip()] = value.strip()
        i += 1
    for key in REQUIRED_HEADER:
        if key not in header:
            raise MapError(f"{filename}:0:0: header lacks '{key}:' (needs {', '.join(REQUIRED_HEADER)})")
    grid = [line.rstrip("\n\r") for line in lines[i + 1 :]]
    while grid and not grid[-1].strip():
        grid.pop()
    if not grid:
        raise MapError(f"{filename}:0:0: no grid after the header's blank line")
    width = len(grid[0])
    kinds = np.empty((len(grid), width), dtype=np.int8)
    for r, row in enumerate(grid):
        if len(row) != width:
            col = min(len(row), width)
            raise MapError(f"{filename}:{r}:{col}: ragged row: {len(row)} glyphs, row 0 has {width}")
        for c, glyph in enumerate(row):
            if glyph not in GLYPHS:
                legend = " ".join(repr(g) for g in GLYPHS)
                raise MapError(f"{filename}:{r}:{c}: unknown glyph {glyph!r} (legend: {legend})")
            kinds[r, c] = GLYPHS[glyph]
    for kind, label in ((SHELF, "shelf ('S')"), (DOCK, "dock ('D')")):
        if not (kinds == kind).any():
            raise MapError(f"{filename}:0:0: no {label} location")
    digest = sha256 or hashlib.sha256(text.encode("utf-8")).hexdigest()
    wmap = WarehouseMap(header["name"], header, kinds, digest, None)
    targets = np.flatnonzero(kinds.ravel() >= SHELF)
    reached = _component(wmap.neighbours, targets, wmap.passable)
    stranded = targets[~reached[targets]]
    if len(stranded):
        r, c = divmod(int(stranded[0]), width)
        raise MapError(
            f"{filename}:{r}:{c}: {'shelf' if kinds[r, c] == SHELF else 'dock'} location not reachable "
            f"from the one at {tuple(int(v) for v in divmod(int(targets[0]), width))} "
            f"({len(stranded)} such location(s))"
        )
    if len(wmap.start_cells) == 0:
        raise MapError(f"{filename}:0:0: no floor ('.') cell connected to the shelf and dock locations")
    return wmap


def map_sha256(data: bytes) -> str:
    """The sha256 a map file's bytes give the map: of the bytes after a UTF-8 byte-order mark, if there is one."""
    return hashlib.sha256(data.removeprefix(_BOM)).hexdigest()


def load_map(path: str | Path) -> WarehouseMap:
    """Read and validate a map file (see :func:`parse_map`); a UTF-8 byte-order mark at its start is ignored."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MapError(f"{path}:0:0: cannot read map file ({exc.strerror})") from None
    digest = map_sha256(data)
    data = data.removeprefix(_BOM)  # as Windows editors save UTF-8: the same map, and sha256, as without it
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapError(f"{path}:0:0: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    wmap = parse_map(text, str(path), digest)
    object.__setattr__(wmap, "source_path", path)
    return wmap
