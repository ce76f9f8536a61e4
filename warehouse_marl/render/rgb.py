"""Pure-numpy frames of a warehouse: no display, no pygame, ``(H, W, 3) uint8``.

A :class:`MapCanvas` holds a map's static picture at a given scale (pixels per
1 ft cell) and draws the dynamic parts on a copy: routes, task markers, AMRs and
a status line written in a built-in 3x5 pixel font. :func:`render_simulation`
draws a :class:`~warehouse_marl.core.Simulation` as it stands; the
environments use the canvas for their own frames.

Colours (RGB), also in :data:`AMR_COLOURS` and ``docs/environments.md``:
obstacles dark grey, floor off-white, shelf locations pale green, dock
locations pale red; a waiting task's pickup is a dark green dot and its
drop-off a small dark orange square (in a lifelong replication: every task
revealed and not yet assigned, those a dispatcher sees and those waiting
behind them). AMRs are 3 x 3 ft squares, coloured by state: to pickup blue,
loading cyan, carrying orange, unloading purple, parked grey, broken down or
delayed (:attr:`AmrState.BROKEN <warehouse_marl.core.AmrState.BROKEN>`)
magenta. An AMR with a pallet on its forks (carrying or unloading) has a dark
brown square in the middle, so a loaded AMR is told from an empty one at a
glance; an AMR in a traffic hold is red whatever it is doing, with its pallet
still shown if it carries one, unless it is broken down (magenta, no pallet
shown). Each AMR's remaining route is a trail in its colour.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core import DOCK, FLOOR, OBSTACLE, SHELF, AmrState, WarehouseMap

CELL_COLOURS = {
    OBSTACLE: (48, 48, 52),
    FLOOR: (246, 246, 242),
    SHELF: (178, 222, 176),
    DOCK: (240, 182, 176),
}
AMR_COLOURS = {
    AmrState.IDLE: (120, 120, 120),
    AmrState.TO_PICKUP: (40, 100, 230),
    AmrState.LOADING: (0, 175, 200),
    AmrState.CARRYING: (235, 140, 20),
    AmrState.UNLOADING: (150, 70, 200),
    AmrState.PARKED: (120, 120, 120),
    AmrState.BROKEN: (225, 0, 170),
}
HOLD_COLOUR = (220, 30, 30)
PALLET_COLOUR = (90, 50, 10)
PICKUP_COLOUR = (0, 120, 40)
DROPOFF_COLOUR = (200, 90, 0)
TEXT_COLOUR = (20, 20, 20)
STATUS_BACKGROUND = (255, 255, 255)
_LOADED = (AmrState.CARRYING, AmrState.UNLOADING)  # a pallet is on the forks from the end of loading to the end of unloading

# A 3x5 pixel font: each glyph is 5 rows of 3 bits, "#" on.
_FONT_ROWS = {
    "0": ("###", "#.#", "#.#", "#.#", "###"), "1": (".#.", "##.", ".#.", ".#.", "###"),
    "2": ("###", "..#", "###", "#..", "###"), "3": ("###", "..#", "###", "..#", "###"),
    "4": ("#.#", "#.#", "###", "..#", "..#"), "5": ("###", "#..", "###", "..#", "###"),
    "6": ("###", "#..", "###", "#.#", "###"), "7": ("###", "..#", ".#.", ".#.", ".#."),
    "8": ("###", "#.#", "###", "#.#", "###"), "9": ("###", "#.#", "###", "..#", "###"),
    "A": (".#.", "#.#", "###", "#.#", "#.#"), "B": ("##.", "#.#", "##.", "#.#", "##."),
    "C": ("###", "#..", "#..", "#..", "###"), "D": ("##.", "#.#", "#.#", "#.#", "##."),
    "E": ("###", "#..", "##.", "#..", "###"), "F": ("###", "#..", "##.", "#..", "#.."),
    "G": ("###", "#..", "#.#", "#.#", "###"), "H": ("#.#", "#.#", "###", "#.#", "#.#"),
    "I": ("###", ".#.", ".#.", ".#.", "###"), "J": ("..#", "..#", "..#", "#.#", "###"),
    "K": ("#.#", "#.#", "##.", "#.#", "#.#"), "L": ("#..", "#..", "#..", "#..", "###"),
    "M": ("#.#", "###", "###", "#.#", "#.#"), "N": ("##.", "#.#", "#.#", "#.#", "#.#"),
    "O": ("###", "#.#", "#.#", "#.#", "###"), "P": ("###", "#.#", "###", "#..", "#.."),
    "Q": ("###", "#.#", "#.#", "###", "..#"), "R": ("##.", "#.#", "##.", "#.#", "#.#"),
    "S": ("###", "#..", "###", "..#", "###"), "T": ("###", ".#.", ".#.", ".#.", ".#."),
    "U": ("#.#", "#.#", "#.#", "#.#", "###"), "V": ("#.#", "#.#", "#.#", "#.#", ".#."),
    "W": ("#.#", "#.#", "###", "###", "#.#"), "X": ("#.#", "#.#", ".#.", "#.#", "#.#"),
    "Y": ("#.#", "#.#", ".#.", ".#.", ".#."), "Z": ("###", "..#", ".#.", "#..", "###"),
    " ": ("...", "...", "...", "...", "..."), "/": ("..#", "..#", ".#.", "#..", "#.."),
    ":": ("...", ".#.", "...", ".#.", "..."), "=": ("...", "###", "...", "###", "..."),
    "-": ("...", "...", "###", "...", "..."), ".": ("...", "...", "...", "...", ".#."),
    "(": (".#.", "#..", "#..", "#..", ".#."), ")": (".#.", "..#", "..#", "..#", ".#."),
    "%": ("#.#", "..#", ".#.", "#..", "#.#"), "_": ("...", "...", "...", "...", "###"),
}
FONT = {ch: np.array([[c == "#" for c in row] for row in rows]) for ch, rows in _FONT_ROWS.items()}
"""Glyph bitmaps, ``(5, 3) bool`` each; text is upper-cased and unknown characters drawn as blanks."""


class MapCanvas:
    """A map's static picture at ``scale`` pixels per cell, and drawing helpers.

    Args:
        wmap: The map.
        scale: Pixels per 1 ft cell (1 to 32).
        status_rows: Text lines of the status bar below the map (0 for none).
    """

    def __init__(self, wmap: WarehouseMap, scale: int = 4, status_rows: int = 1):
        if not isinstance(scale, (int, np.integer)) or not 1 <= scale <= 32:
            raise ValueError(f"scale must be an integer in [1, 32], got {scale!r}")
        self.map, self.scale = wmap, int(scale)
        self.text_scale = max(1, self.scale // 2)
        height, width = wmap.shape
        palette = np.zeros((4, 3), np.uint8)
        for kind, colour in CELL_COLOURS.items():
            palette[kind] = colour
        cells = palette[wmap.kinds]  # (height, width, 3)
        picture = cells.repeat(self.scale, axis=0).repeat(self.scale, axis=1)
        self.bar_height = status_rows * (7 * self.text_scale) + (2 * self.text_scale if status_rows else 0)
        self.background = np.empty((height * self.scale + self.bar_height, width * self.scale, 3), np.uint8)
        self.background[: height * self.scale] = picture
        self.background[height * self.scale :] = STATUS_BACKGROUND
        self.background.setflags(write=False)
        self.map_height = height * self.scale

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(H, W, 3)`` of a frame."""
        return self.background.shape

    def blank(self) -> np.ndarray:
        """A writable copy of the static picture."""
        return self.background.copy()

    def _blocks(self, cells, size: int, inset: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel row and column index grids of ``size`` x ``size`` cell blocks centred on ``cells``."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1)
        s = self.scale
        half = size // 2
        rows = (self.map.rows[cells] - half) * s
        cols = (self.map.cols[cells] - half) * s
        span = np.arange(inset, size * s - inset)
        r = (rows[:, None, None] + span[None, :, None]).clip(0, self.map_height - 1)
        c = (cols[:, None, None] + span[None, None, :]).clip(0, self.background.shape[1] - 1)
        return r, c

    def fill(self, image: np.ndarray, cells, colour, size: int = 1, inset: int = 0, alpha: float = 1.0) -> None:
        """Paint ``size`` x ``size``-cell squares centred on ``cells``; ``inset`` pixels in from each side."""
        if len(np.atleast_1d(cells)) == 0:
            return
        r, c = self._blocks(cells, size, inset)
        colour = np.asarray(colour, dtype=np.float32)
        if alpha >= 1.0:
            image[r, c] = colour.astype(np.uint8)
        else:
            image[r, c] = (image[r, c] * (1 - alpha) + colour * alpha).astype(np.uint8)

    def amr(self, image: np.ndarray, cell: int, colour, loaded: bool) -> None:
        """An AMR: a 3 x 3 ft square with a dark outline, and a pallet in the middle if ``loaded``."""
        self.fill(image, cell, (0, 0, 0), size=3)
        self.fill(image, cell, colour, size=3, inset=max(1, self.scale // 4))
        if loaded:
            self.fill(image, cell, PALLET_COLOUR, size=1, inset=0)

    def text(self, image: np.ndarray, line: int, message: str, colour=TEXT_COLOUR) -> None:
        """Write ``message`` on status line ``line`` (0-based), clipped to the frame's width."""
        k = self.text_scale
        top = self.map_height + k + line * 7 * k
        left = 2 * k
        for ch in message.upper():
            glyph = FONT.get(ch, FONT[" "])
            if left + 3 * k > image.shape[1]:
                break
            block = np.kron(glyph, np.ones((k, k), dtype=bool))
            region = image[top : top + 5 * k, left : left + 3 * k]
            region[block] = colour
            left += 4 * k


def render_simulation(sim, canvas: MapCanvas | None = None, scale: int = 4) -> np.ndarray:
    """A frame of a simulation as it stands now.

    Args:
        sim: A :class:`~warehouse_marl.core.Simulation`.
        canvas: A canvas of ``sim.map`` to reuse (faster across frames); made if ``None``.
        scale: Pixels per cell when ``canvas`` is made here.

    Returns:
        ``(H, W, 3) uint8``: the map, waiting tasks, routes, AMRs and a status
        line ``T <time>  DELIVERED <n>/<tasks>  TRAFFIC <events>  HOLDING <n>``; for a lifelong replication
        ``T <time>  DELIVERED <n>  WAITING <revealed unassigned tasks>  BROKEN <n>  HOLDING <n>`` (the tasks
        still to arrive are not counted: nothing in a frame tells the future).
    """
    canvas = canvas or MapCanvas(sim.map, scale)
    image = canvas.blank()
    held = sim.held()
    states = [AmrState(s) for s in sim.state]
    colours = [amr_colour(state, held[i]) for i, state in enumerate(states)]
    for i, colour in enumerate(colours):
        canvas.fill(image, sim.remaining_route(i), colour, alpha=0.45)
    waiting = sim.unassigned()
    canvas.fill(image, sim.tasks.dropoff_cells[waiting], DROPOFF_COLOUR, inset=max(0, canvas.scale // 4))
    canvas.fill(image, sim.tasks.pickup_cells[waiting], PICKUP_COLOUR, size=1, inset=0)
    for i, (state, colour) in enumerate(zip(states, colours)):
        canvas.amr(image, int(sim.cells[i]), colour, loaded=state in _LOADED)
    holding = int(sum(h and s != AmrState.BROKEN for h, s in zip(held, states)))
    if sim.config.lifelong:
        status = (f"T {sim.time}  DELIVERED {sim.num_delivered}  WAITING {len(waiting)}"
                  f"  BROKEN {states.count(AmrState.BROKEN)}  HOLDING {holding}")
    else:
        status = (f"T {sim.time}  DELIVERED {sim.num_delivered}/{len(sim.tasks)}  TRAFFIC {sim.traffic}"
                  f"  HOLDING {holding}")
    canvas.text(image, 0, status)
    return image


def amr_colour(state: AmrState, held: bool) -> tuple[int, int, int]:
    """The colour an AMR is drawn in: broken down first, then in a traffic hold, then its state's."""
    if state == AmrState.BROKEN:
        return AMR_COLOURS[AmrState.BROKEN]
    return HOLD_COLOUR if held else AMR_COLOURS[state]
