"""The Pareto front of score against compute: the entries no other entry beats on both at once.

Both axes are lower-is-better (the score: the ratio to STD; the compute: milliseconds per decision). An entry is
on the front when no other entry is at least as good on both and strictly better on one.
"""

from __future__ import annotations

import math
from typing import Sequence


def pareto_front(xs: Sequence[float], ys: Sequence[float]) -> list[bool]:
    """``True`` for each point ``(xs[i], ys[i])`` on the front (lower x and lower y are better).

    A point with a NaN coordinate is never on the front and dominates nothing; equal points are all on it.

    Raises:
        ValueError: ``xs`` and ``ys`` differ in length.
    """
    if len(xs) != len(ys):
        raise ValueError(f"need one y per x, got {len(xs)} and {len(ys)}")
    points = [(float(x), float(y)) for x, y in zip(xs, ys)]
    valid = [not (math.isnan(x) or math.isnan(y)) for x, y in points]
    front = []
    for i, (x, y) in enumerate(points):
        if not valid[i]:
            front.append(False)
            continue
        dominated = any(
            valid[j] and ox <= x and oy <= y and (ox < x or oy < y)
            for j, (ox, oy) in enumerate(points) if j != i
        )
        front.append(not dominated)
    return front


__all__ = ["pareto_front"]
