"""Order logs as task streams: a CSV of arrival step, pickup and drop-off, replayed as a replication's tasks.

The file has a header and one task a row::

    arrival,pickup_row,pickup_col,dropoff_row,dropoff_col
    0,12,40,105,3
    7,105,8,30,61

Arrival steps are integers >= 0, in non-decreasing order; pickup and drop-off are a shelf location and a dock,
or the other way round (a retrieval or a storage; :class:`~warehouse_marl.core.types.TaskKind`), and differ.
:func:`load_trace` checks every row before anything runs and stops at the first bad one, naming the file, the
row and the field.
"""

from __future__ import annotations

import csv
import functools
import hashlib
from pathlib import Path

import numpy as np

from warehouse_marl.core.grid import DOCK, SHELF, WarehouseMap
from warehouse_marl.core.types import TaskKind, TaskSet, frozen

TRACE_COLUMNS = ("arrival", "pickup_row", "pickup_col", "dropoff_row", "dropoff_col")
"""The header of a trace file, in this order."""


class TraceError(ValueError):
    """A trace file that cannot be replayed; the message names the file, row and field."""


def trace_sha256(path: str | Path) -> str:
    """The sha256 of a trace file's bytes (what ``TaskStream.trace_sha256`` pins)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_trace(path: str | Path, wmap: WarehouseMap, sha256: str | None = None) -> tuple[TaskSet, np.ndarray]:
    """The tasks of a trace file and their arrival steps: ``(tasks, arrivals)``, in the file's order.

    Raises:
        TraceError: The file is missing or empty, its sha256 is not ``sha256``, its header is not
            :data:`TRACE_COLUMNS`, or a row has a value that is not an integer, an arrival below the one before
            it, a cell outside the map or not a shelf location or dock, or a pickup equal to its drop-off.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise TraceError(f"{path}: cannot read the trace ({exc.strerror or exc})") from None
    return _parse(str(path), data, wmap, sha256)


@functools.lru_cache(maxsize=16)
def _parse_cached(name: str, data: bytes, wmap: WarehouseMap) -> tuple[TaskSet, np.ndarray]:
    return _parse_rows(name, data, wmap)


def _parse(name: str, data: bytes, wmap: WarehouseMap, sha256: str | None) -> tuple[TaskSet, np.ndarray]:
    if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
        raise TraceError(f"{name}: sha256 {hashlib.sha256(data).hexdigest()[:12]}... does not match the "
                         f"scenario's {sha256[:12]}...; a changed trace needs a new scenario version")
    return _parse_cached(name, data, wmap)


def _parse_rows(name: str, data: bytes, wmap: WarehouseMap) -> tuple[TaskSet, np.ndarray]:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TraceError(f"{name}: not UTF-8 text (byte {exc.start})") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise TraceError(f"{name}: empty file; expected the header {','.join(TRACE_COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    if tuple(header) != TRACE_COLUMNS:
        raise TraceError(f"{name}:1: header {','.join(header)!r}, expected {','.join(TRACE_COLUMNS)}")
    height, width = wmap.shape
    flat = wmap.kinds.reshape(-1)
    arrivals, pickups, dropoffs = [], [], []
    for number, row in enumerate(rows[1:], start=2):
        if not any(v.strip() for v in row):
            continue
        if len(row) != len(TRACE_COLUMNS):
            raise TraceError(f"{name}:{number}: {len(row)} fields, expected {len(TRACE_COLUMNS)}")
        values = {}
        for field, raw in zip(TRACE_COLUMNS, row):
            try:
                values[field] = int(raw.strip())
            except ValueError:
                raise TraceError(f"{name}:{number}: {field} {raw.strip()!r} is not an integer") from None
        if values["arrival"] < 0:
            raise TraceError(f"{name}:{number}: arrival {values['arrival']} is below 0")
        if arrivals and values["arrival"] < arrivals[-1]:
            raise TraceError(f"{name}:{number}: arrival {values['arrival']} is before the previous row's "
                             f"{arrivals[-1]} (rows must be sorted by arrival)")
        cells = []
        for end in ("pickup", "dropoff"):
            r, c = values[f"{end}_row"], values[f"{end}_col"]
            if not (0 <= r < height and 0 <= c < width):
                raise TraceError(f"{name}:{number}: {end} ({r}, {c}) is outside the {height} x {width} map")
            if flat[r * width + c] not in (SHELF, DOCK):
                raise TraceError(f"{name}:{number}: {end} ({r}, {c}) is not a shelf location or a dock")
            cells.append(r * width + c)
        if cells[0] == cells[1]:
            raise TraceError(f"{name}:{number}: pickup equals drop-off ({values['pickup_row']}, "
                             f"{values['pickup_col']})")
        if (flat[cells[0]] == SHELF) == (flat[cells[1]] == SHELF):
            raise TraceError(f"{name}:{number}: pickup and drop-off must be a shelf location and a dock "
                             f"(a retrieval or a storage)")
        arrivals.append(values["arrival"])
        pickups.append(cells[0])
        dropoffs.append(cells[1])
    if not arrivals:
        raise TraceError(f"{name}: no tasks after the header")
    pickup = np.array(pickups, np.int32)
    dropoff = np.array(dropoffs, np.int32)
    kinds = np.where(flat[pickup] == SHELF, TaskKind.RETRIEVAL, TaskKind.STORAGE).astype(np.int8)
    arrays = (np.arange(len(pickup), dtype=np.int32), kinds, pickup, dropoff, wmap.rc(pickup), wmap.rc(dropoff))
    return TaskSet(*(frozen(a) for a in arrays)), frozen(np.array(arrivals, np.int64))
