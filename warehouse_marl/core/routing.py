"""Shortest routes on a map: BFS distance fields, within a memory budget.

A goal's distance field (grid steps from every cell to it) and next-hop table
cost 8 bytes a cell. On a map where the fields of every shelf and dock location
fit a quarter of the budget (the paper's maps: about 25 MB), they are computed
together by one batched BFS at construction and kept as one dense table
(``target_dist``); any other goal (policy waypoints) is computed on first use.
On a larger map each goal's field is computed on first use and kept in a
least-recently-used cache that holds at most the budget. A route always takes,
among the neighbours one step closer to the goal, the first in the order N, S,
W, E, so routes are deterministic and the same either way.

The budget is :data:`ROUTE_MEMORY_BYTES`, or the environment variable
``WAREHOUSE_MARL_ROUTE_MEMORY`` (bytes, or with a K, M or G suffix), or the
``memory_budget`` argument of :class:`RouteTable`.
"""

from __future__ import annotations

import os

import numpy as np

from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.types import frozen

UNREACHABLE = -1


ROUTE_MEMORY_BYTES = 512 << 20
"""Default memory budget of one map's distance fields: 512 MiB."""

MIN_CACHED_FIELDS = 8
"""Fields the cache must be able to hold at once; a map whose fields are too large for that is refused."""

FIELD_BYTES_PER_CELL = 8  # int32 distance + int32 next hop
_DENSE_BUILD_FACTOR = 2.5  # peak of the batched BFS over its output (its temporaries)

ROUTE_CACHE_CELLS = 1_000_000
"""Cells of recently used routes a :class:`RouteTable` keeps (least recently used first out), about 40 MB."""


def bfs_fields(wmap: WarehouseMap, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance fields and next hops towards each goal cell, batched.

    Args:
        wmap: The map.
        goals: ``(num_goals,)`` flat goal cells (passable).

    Returns:
        ``dist``: ``(num_goals, num_cells) int32`` grid steps to the goal,
        ``UNREACHABLE`` where there is no route; ``next_hop``: ``(num_goals,
        num_cells) int32`` the first cell of the route from each cell
        (the goal itself at the goal, ``UNREACHABLE`` where unreachable).
    """
    goals = np.asarray(goals, dtype=np.int64)
    num_goals, num_cells = len(goals), wmap.num_cells
    dist = np.full((num_goals, num_cells), UNREACHABLE, dtype=np.int32)
    flat = dist.ravel()
    frontier = np.arange(num_goals, dtype=np.int64) * num_cells + goals
    flat[frontier] = 0
    nbrs = wmap.neighbours.astype(np.int64)
    # A cell reached twice in one level is kept once: each copy writes its position into ``slot`` and the copy
    # whose position stuck survives (a linear-time dedup; np.unique's sort dominated large maps).
    slot = np.empty(flat.size, dtype=np.int64)
    level = 0
    while len(frontier):
        level += 1
        if num_goals == 1:
            cand = nbrs[frontier]  # (F, 4)
            codes = cand[cand >= 0]
        else:
            goal_base, cells = np.divmod(frontier, num_cells)
            cand = nbrs[cells]  # (F, 4)
            codes = ((goal_base * num_cells)[:, None] + cand)[cand >= 0]
        codes = codes[flat[codes] == UNREACHABLE]
        positions = np.arange(len(codes))
        slot[codes] = positions
        frontier = codes[slot[codes] == positions]
        flat[frontier] = level
    # Next hop: the first neighbour (N, S, W, E) whose distance is one less.
    next_hop = np.full((num_goals, num_cells), UNREACHABLE, dtype=np.int32)
    found = np.zeros((num_goals, num_cells), dtype=bool)
    for k in range(4):
        nb = wmap.neighbours[:, k]
        valid = nb >= 0
        nb_dist = np.where(valid[None, :], np.take(dist, np.where(valid, nb, 0), axis=1), UNREACHABLE)
        ok = valid[None, :] & ~found & (dist > 0) & (nb_dist == dist - 1)
        next_hop[ok] = np.broadcast_to(nb, dist.shape)[ok]
        found |= ok
    next_hop[dist == 0] = np.broadcast_to(np.arange(num_cells, dtype=np.int32), dist.shape)[dist == 0]
    return dist, next_hop


class RouteBudgetError(MemoryError):
    """A map's route fields cannot fit the memory budget; the message says how to raise it."""


def _parse_bytes(text: str) -> int:
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30}.get(text.strip()[-1:].upper(), 1)
    return int(float(text.strip().rstrip("kKmMgGbB") or "nan") * scale)


def memory_budget() -> int:
    """The route memory budget in bytes: ``WAREHOUSE_MARL_ROUTE_MEMORY`` if set, else :data:`ROUTE_MEMORY_BYTES`."""
    text = os.environ.get("WAREHOUSE_MARL_ROUTE_MEMORY")
    if not text:
        return ROUTE_MEMORY_BYTES
    try:
        return _parse_bytes(text)
    except ValueError:
        raise ValueError(f"WAREHOUSE_MARL_ROUTE_MEMORY must be bytes, e.g. 2G or 536870912, got {text!r}") from None


def _mb(num_bytes: float) -> str:
    return f"{num_bytes / 2**20:,.1f} MB"


class RouteTable:
    """Distances and shortest routes on one map, cached per goal cell.

    Every array it holds or hands out is read-only: one table serves every
    simulation on the map in the process.

    ``table.distance(src, goal)`` is one array lookup; ``table.route(src, goal)``
    follows the next-hop table; ``table.distances(goals, sources)`` works on any
    map. On a small map (``dense``) shelf and dock locations are precomputed in
    one batch at construction and stacked in ``target_dist`` (their next hops in
    ``target_hop``, the longest of those routes in ``max_target_distance``: the
    compiled ``run_std`` walks them; ``connected`` says whether every passable
    cell reaches every other); on a large map ``target_dist`` and
    ``target_hop`` are ``None`` (``connected`` False) and fields are computed on
    first use and cached within the budget.

    Args:
        wmap: The map.
        memory_budget: Bytes the fields may use (default: :func:`memory_budget`).

    Raises:
        RouteBudgetError: Before any work, if not even :data:`MIN_CACHED_FIELDS`
            fields fit the budget.
    """

    def __init__(self, wmap: WarehouseMap, memory_budget: int | None = None):
        self.map = wmap
        budget = globals()["memory_budget"]() if memory_budget is None else int(memory_budget)
        self.memory_budget = budget
        field_bytes = wmap.num_cells * FIELD_BYTES_PER_CELL
        targets = np.concatenate([wmap.shelf_cells, wmap.dock_cells])
        height, width = wmap.shape
        if MIN_CACHED_FIELDS * field_bytes > budget:
            raise RouteBudgetError(
                f"map {wmap.name!r} ({height}x{width}, {wmap.num_cells:,} cells): its route fields need at least "
                f"{_mb(MIN_CACHED_FIELDS * field_bytes)} ({MIN_CACHED_FIELDS} goals x {_mb(field_bytes)}; all "
                f"{len(targets):,} shelf and dock locations: {_mb(len(targets) * field_bytes)}), over the route "
                f"memory budget of {_mb(budget)}; raise it with WAREHOUSE_MARL_ROUTE_MEMORY=4G (or "
                f"RouteTable(wmap, memory_budget=...))"
            )
        self._lru: dict[int, None] = {}  # goals whose fields were computed on demand, least recently used first
        self._lru_bytes = 0
        self._field_bytes = field_bytes
        # Recently used routes, (src, goal) -> path, oldest first; re-inserted on use (LRU).
        self._paths: dict[tuple[int, int], tuple[np.ndarray, list[int], list[int]]] = {}
        self._path_cells = 0
        self._packed_dirs: np.ndarray | None = None  # packed_directions(), made on first use
        self.dense = len(targets) * field_bytes * _DENSE_BUILD_FACTOR <= budget / 4
        if not self.dense:
            self._dist: dict[int, np.ndarray] = {}
            self._hop: dict[int, np.ndarray] = {}
            self.target_index = frozen(np.full(wmap.num_cells, -1, dtype=np.int32))
            self.target_dist = self.target_hop = None
            self.max_target_distance = -1
            self.connected = False
            return
        dist, hop = bfs_fields(wmap, targets)
        # Read-only before any view is taken, so the per-goal views handed out are read-only too:
        # the table is shared by every simulation (and fork) in the process.
        dist.setflags(write=False)
        hop.setflags(write=False)
        self._dist = {int(g): dist[i] for i, g in enumerate(targets)}
        self._hop = {int(g): hop[i] for i, g in enumerate(targets)}
        # Stacked fields of the task locations, indexed by goal cell, for STD-style lookups.
        target_index = np.full(wmap.num_cells, -1, dtype=np.int32)
        target_index[targets] = np.arange(len(targets), dtype=np.int32)
        target_index.setflags(write=False)
        self.target_index = target_index
        self.target_dist = dist  # (num_targets, num_cells) int32
        self.target_hop = hop  # (num_targets, num_cells) int32 next hops, rows as in target_dist
        self.max_target_distance = int(dist.max())  # the longest route to a shelf or dock (-1: none)
        # Every passable cell reaches every other (one field reaching them all: the floor is one component).
        self.connected = bool(len(targets) and (dist[0][wmap.passable] >= 0).all())
        self._pinned = len(self._dist)  # the dense table's fields are never evicted

    def packed_directions(self) -> np.ndarray:
        """``(num_targets, ceil(num_cells / 4)) uint8``: ``target_hop`` as 2-bit moves, four cells a byte (the lowest
        bits first): 0, 1, 2, 3 for N, S, W, E, i.e. cell offsets ``-width, +width, -1, +1``; 0 where there is no
        move (a goal, an unreachable cell). A sixteenth of ``target_hop``'s size, so the compiled kernel's walk
        along a route stays in the CPU cache (about 7x faster per cell on the paper's S2). Built on first use,
        for a dense table only.
        """
        if self._packed_dirs is None:
            if not self.dense:
                raise ValueError("packed_directions() needs a dense route table")
            width = self.map.shape[1]
            cells = np.arange(self.map.num_cells, dtype=np.int64)
            rows = []
            for hop in self.target_hop:  # one target at a time: small temporaries
                delta = hop - cells
                moves = np.zeros(len(cells), np.uint8)
                moves[delta == 1] = 3
                moves[delta == -1] = 2
                moves[delta == width] = 1  # after W and E: on a map one cell wide, +-1 is S and N
                moves[delta == -width] = 0
                rows.append(moves)
            moves = np.stack(rows) if rows else np.zeros((0, len(cells)), np.uint8)
            moves = np.pad(moves, ((0, 0), (0, -len(cells) % 4))).reshape(len(moves), -1, 4)
            packed = moves[:, :, 0] | (moves[:, :, 1] << 2) | (moves[:, :, 2] << 4) | (moves[:, :, 3] << 6)
            self._packed_dirs = frozen(np.ascontiguousarray(packed, dtype=np.uint8))
        return self._packed_dirs

    def field(self, goal: int) -> np.ndarray:
        """``(num_cells,) int32`` grid steps from every cell to ``goal``."""
        goal = int(goal)
        field = self._dist.get(goal)
        if field is None:
            dist, hop = bfs_fields(self.map, np.array([goal]))
            dist.setflags(write=False)
            hop.setflags(write=False)
            budget = self.memory_budget - (self._pinned * self._field_bytes if self.dense else 0)
            while self._lru and self._lru_bytes + self._field_bytes > budget:
                old = next(iter(self._lru))
                del self._lru[old], self._dist[old], self._hop[old]
                self._lru_bytes -= self._field_bytes
            field = self._dist[goal] = dist[0]
            self._hop[goal] = hop[0]
            self._lru_bytes += self._field_bytes
            self._lru[goal] = None
        elif goal in self._lru:  # most recently used now
            del self._lru[goal]
            self._lru[goal] = None
        return field

    def distances(self, goals, sources) -> np.ndarray:
        """Grid steps from each source cell to each goal cell (broadcast), ``UNREACHABLE`` where none.

        On a dense table with shelf and dock goals this is one gather of
        ``target_dist``; otherwise one field per distinct goal, or, for a
        single source, the source's own field (routes are undirected).
        """
        goals = np.asarray(goals, dtype=np.int64)
        sources = np.asarray(sources, dtype=np.int64)
        if self.dense:
            index = self.target_index[goals]
            if (index >= 0).all():
                return self.target_dist[index, sources]
        if sources.ndim == 0:
            return self.field(int(sources))[goals]
        goals, sources = np.broadcast_arrays(goals, sources)
        out = np.empty(goals.shape, dtype=np.int32)
        for goal in np.unique(goals).tolist():
            at = goals == goal
            out[at] = self.field(goal)[sources[at]]
        return out

    def max_distance(self) -> int:
        """The largest finite distance to a shelf or dock (dense), else a bound on it (the passable cells)."""
        if self.dense:
            return int(self.target_dist.max())
        return int(self.map.passable.sum())

    def distance(self, src: int, goal: int) -> int:
        """Grid steps of the shortest route from ``src`` to ``goal`` (-1 if none)."""
        return int(self.field(goal)[src])

    def route(self, src: int, goal: int) -> list[int]:
        """Cells of the shortest route from ``src`` to ``goal``, excluding ``src``.

        Raises:
            ValueError: If ``goal`` is unreachable from ``src``.
        """
        dist = self.field(goal)
        if dist[src] < 0:
            raise ValueError(f"cell {self.map.rc(src).tolist()} has no route to {self.map.rc(goal).tolist()}")
        hop = memoryview(self._hop[int(goal)])  # items are Python ints: 2-3x faster to walk than the array
        cells = []
        append = cells.append
        cell = int(src)
        for _ in range(int(dist[src])):
            cell = hop[cell]
            append(cell)
        return cells

    def path(self, src: int, goal: int) -> tuple[np.ndarray, list[int], list[int]]:
        """The shortest route from ``src`` to ``goal`` as the simulator walks it, from an LRU cache.

        Returns ``(cells, rows, cols)``: the :meth:`route` cells as a read-only ``(L,) int64`` array, and
        their rows and columns as lists. Shared by every caller: never modify them. Look-ahead forks
        travel the same routes again and again, so most calls are one dictionary lookup.

        Raises:
            ValueError: If ``goal`` is unreachable from ``src``.
        """
        key = (src, goal)
        path = self._paths.pop(key, None)
        if path is None:
            path = self.path_of(self.route(src, goal))
            self._path_cells += len(path[0])
            while self._path_cells > ROUTE_CACHE_CELLS and self._paths:
                self._path_cells -= len(self._paths.pop(next(iter(self._paths)))[0])
        self._paths[key] = path
        return path

    def path_of(self, cells: list[int]) -> tuple[np.ndarray, list[int], list[int]]:
        """``(cells, rows, cols)`` of a route given as flat cells (see :meth:`path`), not cached."""
        array = np.array(cells, dtype=np.int64)
        array.setflags(write=False)
        rows, cols = divmod(array, self.map.shape[1])
        return array, rows.tolist(), cols.tolist()

    def route_via(self, src: int, waypoints, goal: int) -> list[int]:
        """Shortest legs from ``src`` through each waypoint cell in order, then to ``goal``.

        A waypoint that is a 4-neighbour of the previous cell is stepped onto
        directly; others are reached by their shortest route.
        """
        cells: list[int] = []
        here = int(src)
        for cell in [*waypoints, goal]:
            cell = int(cell)
            if cell == here:
                continue
            if cell in self.map.neighbours[here]:
                cells.append(cell)
            else:
                cells.extend(self.route(here, cell))
            here = cell
        return cells


_ROUTE_TABLES: dict[str, RouteTable] = {}


def route_table(wmap: WarehouseMap) -> RouteTable:
    """The process-wide cached :class:`RouteTable` of a map (keyed by its sha256)."""
    table = _ROUTE_TABLES.get(wmap.sha256)
    if table is None:
        table = _ROUTE_TABLES[wmap.sha256] = RouteTable(wmap)
    return table
