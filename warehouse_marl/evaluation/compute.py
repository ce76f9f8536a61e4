"""Compute per decision: what a policy's calls cost, as the harness measured them from the parent's side.

For every decision the harness reads the worker process's CPU clock (all its threads, user and system time) just
before it sends the request and just after the answer arrives, and its own wall clock around the same round trip
(:mod:`warehouse_marl.evaluation.harness`). The worker's own clocks are never read, so a policy cannot make itself
look cheaper. Both figures include the worker's share of the round trip (reading the request, sending the
answer: a few hundred microseconds, the same for every entry), so a policy that does nothing still shows a small
cost. CPU time that a policy spends in processes it starts itself is not in the worker's CPU clock; the wall time
of the round trip is, which is why both are recorded.

An entry keeps, per scenario, the summary :func:`compute_summary` makes of every decision's times
(:data:`COMPUTE_FIELDS`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

COMPUTE_FIELDS = ("decisions", "cpu_ms_median", "cpu_ms_p99", "wall_ms_median", "wall_ms_p99")
"""The keys of a compute summary (``scenarios[ID].compute`` in an entry): the decisions timed, then the median and
the 99th percentile of the worker's CPU milliseconds and of the round trip's wall milliseconds per decision."""

_DIGITS = 4  # milliseconds to a tenth of a microsecond: the clocks' resolution is far finer, their noise far coarser


def compute_summary(cpu_ms: Sequence[float], wall_ms: Sequence[float]) -> dict:
    """The :data:`COMPUTE_FIELDS` summary of per-decision times in milliseconds (one value per decision each).

    Percentiles are NumPy's default (linear interpolation). No decisions gives zeros.

    Raises:
        ValueError: The two sequences differ in length, or a time is negative or not finite.
    """
    cpu, wall = np.asarray(cpu_ms, dtype=np.float64), np.asarray(wall_ms, dtype=np.float64)
    if cpu.shape != wall.shape or cpu.ndim != 1:
        raise ValueError(f"need one CPU and one wall time per decision, got {cpu.shape} and {wall.shape}")
    if not (np.all(np.isfinite(cpu)) and np.all(np.isfinite(wall)) and np.all(cpu >= 0) and np.all(wall >= 0)):
        raise ValueError("per-decision times must be finite and >= 0")
    if cpu.size == 0:
        return {"decisions": 0, **{key: 0.0 for key in COMPUTE_FIELDS[1:]}}
    values = (np.percentile(cpu, 50), np.percentile(cpu, 99), np.percentile(wall, 50), np.percentile(wall, 99))
    return {"decisions": int(cpu.size), **{k: round(float(v), _DIGITS) for k, v in zip(COMPUTE_FIELDS[1:], values)}}


__all__ = ["COMPUTE_FIELDS", "compute_summary"]
