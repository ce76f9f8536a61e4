"""Shortest routes on a map: BFS distance fields, precomputed once per map.

Every shelf and dock location gets a distance field (grid steps from every cell
to it) and a next-hop table, computed together by one batched BFS and cached for
the life of the process. Routes to other cells (policy waypoints) get the same
tables on first use. A route always takes, among the neighbours one step closer
to the goal, the first in the order N, S, W, E, so routes are deterministic.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core.grid import WarehouseMap

UNREACHABLE = -1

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
    level = 0
    while len(frontier):
        level += 1
        goal_base, cells = np.divmod(frontier, num_cells)
        cand = nbrs[cells]  # (F, 4)
        codes = (goal_base * num_cells)[:, None] + cand
        codes = codes[cand >= 0]
        codes = codes[flat[codes] == UNREACHABLE]
        frontier = np.unique(codes)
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


class RouteTable:
    """Distances and shortest routes on one map, cached per goal cell.

    Every array it holds or hands out is read-only: one table serves every
    simulation on the map in the process.

    ``table.distance(src, goal)`` is one array lookup; ``table.route(src, goal)``
    follows the next-hop table. Shelf and dock locations are precomputed in one
    batch at construction; any other goal is computed on first use.
    """

    def __init__(self, wmap: WarehouseMap):
        self.map = wmap
        targets = np.concatenate([wmap.shelf_cells, wmap.dock_cells])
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
        # Recently used routes, (src, goal) -> path, oldest first; re-inserted on use (LRU).
        self._paths: dict[tuple[int, int], tuple[np.ndarray, list[int], list[int]]] = {}
        self._path_cells = 0

    def field(self, goal: int) -> np.ndarray:
        """``(num_cells,) int32`` grid steps from every cell to ``goal``."""
        goal = int(goal)
        if goal not in self._dist:
            dist, hop = bfs_fields(self.map, np.array([goal]))
            dist.setflags(write=False)
            hop.setflags(write=False)
            self._dist[goal], self._hop[goal] = dist[0], hop[0]
        return self._dist[goal]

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
