"""A replication's random streams and what is drawn from them: the tasks and the AMRs' start cells.

A replication's seed spawns child streams (:func:`replication_streams`), one per random feature, so adding a
feature later appends a child and does not reshuffle the tasks or starts of existing seeds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.types import TaskKind, TaskSet, frozen


def generate_tasks(wmap: WarehouseMap, config: SimConfig, rng: np.random.Generator, count: int | None = None) -> TaskSet:
    """Draw the tasks of a replication: kind, then shelf and dock location, uniformly (``count`` of them, else
    ``config.num_tasks``)."""
    n = config.num_tasks if count is None else count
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


STREAMS = ("tasks", "starts", "policy", "arrivals", "disruptions")
"""A replication's child streams, in spawn order: a new random feature appends its name."""


def replication_stream(seed: int, name: str) -> np.random.SeedSequence:
    """One child stream of a replication: ``SeedSequence(seed).spawn(...)``'s child for ``name`` in
    :data:`STREAMS`, made directly (the same entropy and spawn key, without making the parent and its siblings).
    """
    return np.random.SeedSequence(seed, spawn_key=(STREAMS.index(name),))


def replication_streams(seed: int) -> tuple[np.random.SeedSequence, ...]:
    """The child seed streams of a replication, one per name in :data:`STREAMS`, as ``SeedSequence(seed).spawn``.

    New random features get new children appended, so existing seeds keep their
    tasks and starts.
    """
    return tuple(replication_stream(seed, name) for name in STREAMS)



TASK_BLOCK = 64
"""Lifelong tasks are drawn in blocks of this many (:func:`generate_task_stream`)."""


def generate_task_stream(wmap: WarehouseMap, config: SimConfig, rng: np.random.Generator, count: int) -> TaskSet:
    """The first ``count`` tasks of a lifelong replication's endless sequence of tasks.

    Drawn as :func:`generate_tasks` draws a batch, in blocks of :data:`TASK_BLOCK`, so the ``k``-th task does not
    depend on how many are drawn: two arrival rates on a seed give the same tasks in the same order.
    """
    blocks = [generate_tasks(wmap, config, rng, TASK_BLOCK) for _ in range(-(-count // TASK_BLOCK))]
    if not blocks:
        blocks = [generate_tasks(wmap, config, rng, 0)]
    fields = [np.concatenate([getattr(b, name) for b in blocks])[:count] for name in
              ("ids", "kinds", "pickup_cells", "dropoff_cells", "pickups", "dropoffs")]
    fields[0] = np.arange(count, dtype=np.int32)
    return TaskSet(*(frozen(a) for a in fields))


def pool_capacity(config: SimConfig) -> int:
    """How many tasks a pool replication can reveal at most: the pool, and one more per delivery, of which an AMR
    makes at most one per ``load_steps + unload_steps`` steps (at least one step) up to the horizon."""
    per_amr = config.horizon // max(config.load_steps + config.unload_steps, 1) + 1
    return config.stream.pool_size + config.num_amrs * per_amr


@dataclass(frozen=True)
class Arrivals:
    """A replication's tasks and when each is revealed.

    Attributes:
        tasks: Every task of the replication, by id, in the order they are revealed.
        release: ``(M,) int64`` the boundary at which each task is revealed; -1: revealed by a delivery (the
            pool's replacements; the simulation records when).
        initial: Tasks revealed at t = 0 without a release time in ``release`` (the pool), else 0.
    """

    tasks: TaskSet
    release: np.ndarray
    initial: int = 0


def draw_arrivals(wmap: WarehouseMap, config: SimConfig, seed: int) -> Arrivals:
    """A replication's tasks and their release times (:class:`Arrivals`) under its config's task stream.

    Locations come from the ``tasks`` stream (a batch's exactly as before; a lifelong stream's in blocks,
    :func:`generate_task_stream`), arrival counts from the ``arrivals`` stream: a Poisson count at each boundary ``1 .. horizon -
    1``. A trace is read from its file (:func:`~warehouse_marl.core.trace.load_trace`); every seed replays it.
    """
    stream = config.stream
    task_rng = np.random.default_rng(replication_stream(seed, "tasks"))
    if stream.kind == "batch":
        tasks = generate_tasks(wmap, config, task_rng)
        return Arrivals(tasks, frozen(np.zeros(len(tasks), np.int64)))
    if stream.kind == "trace":
        from warehouse_marl.core.trace import load_trace

        tasks, arrivals = load_trace(stream.trace, wmap, stream.trace_sha256)
        return Arrivals(tasks, arrivals)
    if stream.kind == "pool":
        tasks = generate_task_stream(wmap, config, task_rng, pool_capacity(config))
        release = np.full(len(tasks), -1, np.int64)
        release[: stream.pool_size] = 0
        return Arrivals(tasks, frozen(release), stream.pool_size)
    steps = np.arange(1, config.horizon)
    counts = np.random.default_rng(replication_stream(seed, "arrivals")).poisson(stream.rate_at(steps))
    release = frozen(np.repeat(steps, counts).astype(np.int64))
    return Arrivals(generate_task_stream(wmap, config, task_rng, len(release)), release)


@dataclass(frozen=True)
class Disruptions:
    """A replication's incidents, drawn up front: every policy on a seed meets the same ones.

    Sorted by start, then AMR. An incident stops its AMR from boundary ``start`` to boundary ``end``.

    Attributes:
        start: ``(K,) int64`` boundaries at which the incidents start.
        amr: ``(K,) int64`` the AMR of each.
        end: ``(K,) int64`` boundaries at which they end.
        breakdown: ``(K,) bool`` a breakdown (``SimConfig.on_breakdown`` applies), not a delay.
    """

    start: np.ndarray
    amr: np.ndarray
    end: np.ndarray
    breakdown: np.ndarray

    def __len__(self) -> int:
        return len(self.start)

    def lost_steps(self, lo: int, hi: int) -> int:
        """AMR-steps stopped by incidents within steps ``[lo, hi)``."""
        return int(np.clip(np.minimum(self.end, hi) - np.maximum(self.start, lo), 0, None).sum())


NO_DISRUPTIONS = Disruptions(*(frozen(np.empty(0, t)) for t in (np.int64, np.int64, np.int64, bool)))
"""The schedule of a replication without breakdowns or delays."""


def draw_disruptions(config: SimConfig, seed: int) -> Disruptions:
    """A replication's breakdowns and delays (:class:`Disruptions`), from its ``disruptions`` stream.

    Per AMR, in AMR order: while up, each boundary ``t >= 1`` starts an incident with probability ``p_b + p_d``
    (a geometric wait after the last one ended); it is a breakdown with probability ``p_b / (p_b + p_d)``, and
    lasts a uniform whole number of steps in its kind's range. Drawn until the horizon.
    """
    kinds = [(config.breakdowns, True), (config.delays, False)]
    kinds = [(d, b) for d, b in kinds if d is not None and d.prob > 0]
    if not kinds:
        return NO_DISRUPTIONS
    rng = np.random.default_rng(replication_stream(seed, "disruptions"))
    total = sum(d.prob for d, _ in kinds)
    rows = []
    for amr in range(config.num_amrs):
        t = 0
        while True:
            t += int(rng.geometric(min(total, 1.0)))
            if t >= config.horizon:
                break
            which = 0 if len(kinds) == 1 or rng.random() * total < kinds[0][0].prob else 1
            spec, is_breakdown = kinds[which]
            end = t + int(rng.integers(spec.min_steps, spec.max_steps + 1))
            rows.append((t, amr, end, is_breakdown))
            t = end
    if not rows:
        return NO_DISRUPTIONS
    rows.sort(key=lambda r: (r[0], r[1]))
    start, amr, end, breakdown = (np.array(c) for c in zip(*rows))
    return Disruptions(frozen(start.astype(np.int64)), frozen(amr.astype(np.int64)), frozen(end.astype(np.int64)),
                       frozen(breakdown.astype(bool)))
