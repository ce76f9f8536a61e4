"""A replication's random streams and what is drawn from them: the tasks and the AMRs' start cells.

A replication's seed spawns child streams (:func:`replication_streams`), one per random feature, so adding a
feature later appends a child and does not reshuffle the tasks or starts of existing seeds.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.types import TaskKind, TaskSet, frozen


def generate_tasks(wmap: WarehouseMap, config: SimConfig, rng: np.random.Generator) -> TaskSet:
    """Draw the tasks of a replication: kind, then shelf and dock location, uniformly."""
    n = config.num_tasks
    kinds = (rng.random(n) >= config.retrieval_prob).astype(np.int8)  # 0 retrieval, 1 storage
    shelves = wmap.shelf_cells[rng.integers(len(wmap.shelf_cells), size=n)]
    docks = wmap.dock_cells[rng.integers(len(wmap.dock_cells), size=n)]
    pickups = np.where(kinds == TaskKind.RETRIEVAL, shelves, docks).astype(np.int32)
    dropoffs = np.where(kinds == TaskKind.RETRIEVAL, docks, shelves).astype(np.int32)
    arrays = (np.arange(n, dtype=np.int32), kinds, pickups, dropoffs, wmap.rc(pickups), wmap.rc(dropoffs))
    return TaskSet(*(frozen(a) for a in arrays))


def draw_starts(wmap: WarehouseMap, num_amrs: int, rng: np.random.Generator) -> np.ndarray:
    """Distinct random start cells among the map's floor cells."""
    if num_amrs > len(wmap.start_cells):
        raise ValueError(f"map {wmap.name!r} has {len(wmap.start_cells)} start cells, fewer than {num_amrs} AMRs")
    return rng.choice(wmap.start_cells, size=num_amrs, replace=False).astype(np.int64)


STREAMS = ("tasks", "starts", "policy")
"""A replication's child streams, in spawn order: a new random feature appends its name."""


def replication_stream(seed: int, name: str) -> np.random.SeedSequence:
    """One child stream of a replication: ``SeedSequence(seed).spawn(...)``'s child for ``name`` in
    :data:`STREAMS`, made directly (the same entropy and spawn key, without making the parent and its siblings).
    """
    return np.random.SeedSequence(seed, spawn_key=(STREAMS.index(name),))


def replication_streams(seed: int) -> tuple[np.random.SeedSequence, ...]:
    """The child seed streams of a replication: ``(tasks, starts, policy)``, as ``SeedSequence(seed).spawn(3)``.

    New random features get new children appended, so existing seeds keep their
    tasks and starts.
    """
    return tuple(replication_stream(seed, name) for name in STREAMS)

