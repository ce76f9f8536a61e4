"""Plain breadth-first distances on a map (4-neighbours), for checking ``RouteTable`` and the dispatch expert."""

from __future__ import annotations

import collections

import numpy as np

from warehouse_marl.core import OBSTACLE

MOVES = ((-1, 0), (1, 0), (0, -1), (0, 1))  # N, S, W, E


def distance_field(wmap, goal: int) -> np.ndarray:
    """Grid steps from every cell to the flat cell ``goal``: an array over all cells, -1 where unreachable."""
    height, width = wmap.shape
    dist = np.full(wmap.num_cells, -1)
    dist[goal] = 0
    queue = [goal]
    for cell in queue:
        r, c = divmod(cell, width)
        for dr, dc in MOVES:
            rr, cc = r + dr, c + dc
            if 0 <= rr < height and 0 <= cc < width:
                nb = rr * width + cc
                if wmap.passable[nb] and dist[nb] < 0:
                    dist[nb] = dist[cell] + 1
                    queue.append(nb)
    return dist


def distances_from(wmap, sources) -> dict[tuple[int, int], int]:
    """Grid steps from the nearest of ``sources`` (``(row, col)`` cells) to every cell they reach, as a dict."""
    height, width = wmap.shape
    dist = {s: 0 for s in sources}
    queue = collections.deque(sources)
    while queue:
        r, c = queue.popleft()
        for dr, dc in MOVES:
            nr, nc = r + dr, c + dc
            if 0 <= nr < height and 0 <= nc < width and wmap.kinds[nr, nc] != OBSTACLE and (nr, nc) not in dist:
                dist[(nr, nc)] = dist[(r, c)] + 1
                queue.append((nr, nc))
    return dist
