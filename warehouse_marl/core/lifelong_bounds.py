"""Per-seed bounds on the lifelong measures that no dispatcher can beat.

A lifelong replication (config, map, seed) fixes its tasks and their arrival times
(:func:`~warehouse_marl.core.streams.draw_arrivals`) and its AMRs' start cells before any dispatch. From those
alone, and the engine's timing rules (:mod:`warehouse_marl.core.sim`), this module computes

- for Poisson and trace streams (primary measure ``flow_mean``, lower is better): a lower bound on the mean
  flow time of the window's tasks, and one on their 95th percentile (:func:`flow_bound`);
- for pools (primary measure ``throughput``, higher is better): an upper bound on the deliveries per 1,000 steps
  in the window (:func:`throughput_bound`).

Both rest on one per-task quantity, the task's *service steps* (:func:`service_steps`): the fewest steps an AMR
is tied to a task, from its dispatch to its delivery. The engine's rules give it exactly:

- a dispatch happens at a boundary, no earlier than the boundary at which the task is revealed;
- motion starts at boundaries (a dispatch, the end of a load, of a hold, of an incident) and covers at most
  ``speed_cells`` cells a step, so a trip of ``d`` cells ends at the boundary ``ceil(d / speed_cells)`` steps
  after it starts, or later (traffic holds and incidents only add);
- loading starts at the boundary an AMR reaches the pickup (at once if it stands there when dispatched) and
  lasts ``load_steps``; the loaded trip follows the one shortest route to the drop-off; the unload starts at the
  boundary it arrives and the delivery time is the boundary at which the unload ends;
- an AMR is dispatched from where its last delivery left it (a drop-off), or its start cell; only a broken-down
  AMR whose task is released (``on_breakdown="release"``) can be dispatched from anywhere else.

So task ``j`` ties its AMR for at least ``s_j = ceil(e_j / v) + load + ceil(d_j / v) + unload`` steps, where
``d_j`` is its pickup-to-drop-off distance, ``v`` the speed in cells a step and ``e_j`` the distance to its
pickup from the nearest cell an AMR can be dispatched from (the start cells and every task's drop-off; 0 where
released breakdowns can leave an AMR anywhere). The same AMR serves one task at a time. The bounds ignore
traffic, incidents and most empty travel, which is where their slack is (the benchmark's numbers in
``docs/lifelong.md``).
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.routing import UNREACHABLE, RouteTable, route_table
from warehouse_marl.core.streams import draw_arrivals, draw_starts, replication_stream
from warehouse_marl.core.types import TaskSet


@dataclass(frozen=True)
class FlowBound:
    """Lower bounds on a replication's flow measures (:func:`flow_bound`).

    Attributes:
        mean: A lower bound on ``flow_mean`` (NaN if no task arrives in the window, as the measure is).
        p95: A lower bound on ``flow_p95`` (the 95th percentile of the per-task bounds).
        per_task: ``(K,) int64`` a lower bound on each window task's own flow time, in arrival order.
        queueing: Whether the fleet-capacity argument raised the mean above the mean of ``per_task``.
    """

    mean: float
    p95: float
    per_task: np.ndarray
    queueing: bool


def nearest_distance(wmap: WarehouseMap, sources: np.ndarray) -> np.ndarray:
    """``(num_cells,) int64`` grid steps from the nearest of ``sources`` to every cell (one breadth-first search;
    ``UNREACHABLE`` where none reaches)."""
    dist = np.full(wmap.num_cells, UNREACHABLE, np.int64)
    frontier = np.unique(np.asarray(sources, np.int64))
    dist[frontier] = 0
    neighbours = wmap.neighbours.astype(np.int64)
    level = 0
    while len(frontier):
        level += 1
        cand = neighbours[frontier].ravel()
        cand = np.unique(cand[cand >= 0])
        cand = cand[dist[cand] == UNREACHABLE]
        dist[cand] = level
        frontier = cand
    return dist


def service_steps(config: SimConfig, wmap: WarehouseMap, tasks: TaskSet, starts: np.ndarray,
                  table: RouteTable | None = None) -> np.ndarray:
    """``(M,) int64`` per task, the fewest steps an AMR is tied to it, from its dispatch to its delivery.

    ``ceil(e / v) + load_steps + ceil(d / v) + unload_steps`` (the module docstring derives it): ``d`` the
    shortest route from pickup to drop-off, ``v = speed_cells``, ``e`` the distance to the pickup from the nearest
    start cell or task drop-off (any task's: where an AMR can stand when it is dispatched), or 0 where a
    broken-down AMR's task is released (it can then be dispatched from anywhere on a route).

    Raises:
        ValueError: A task's drop-off cannot be reached from its pickup (no replication could deliver it).
    """
    table = route_table(wmap) if table is None else table
    pickups = np.asarray(tasks.pickup_cells, np.int64)
    dropoffs = np.asarray(tasks.dropoff_cells, np.int64)
    if len(pickups) == 0:
        return np.zeros(0, np.int64)
    # Routes are undirected: each task's goal is its dock end (few distinct cells: few distance fields).
    at_dock = np.isin(pickups, wmap.dock_cells)
    goals, sources = np.where(at_dock, pickups, dropoffs), np.where(at_dock, dropoffs, pickups)
    loaded = np.asarray(table.distances(goals, sources), np.int64)
    if (loaded < 0).any():
        j = int(np.flatnonzero(loaded < 0)[0])
        raise ValueError(f"task {j}: drop-off cell {int(dropoffs[j])} cannot be reached from pickup {int(pickups[j])}")
    speed = config.speed_cells
    released = (config.on_breakdown == "release" and config.breakdowns is not None and config.breakdowns.prob > 0)
    if released:
        empty = np.zeros(len(pickups), np.int64)
    else:
        empty = nearest_distance(wmap, np.concatenate([np.asarray(starts, np.int64), dropoffs]))[pickups]
        empty = np.maximum(empty, 0)  # an unreachable pickup: no bound from it (delivering it fails anyway)
    return -(-empty // speed) + config.load_steps + -(-loaded // speed) + config.unload_steps


def srpt_completions(release: np.ndarray, work: np.ndarray, num_machines: int) -> np.ndarray:
    """Sorted completion times of preemptive shortest-remaining-work-first on one machine ``num_machines`` times
    as fast, rounded up to boundaries: ``(K,) int64``.

    Jobs arrive at ``release`` with ``work`` steps each. Exact integer arithmetic: time is counted in
    ``1 / num_machines`` steps, in which the fast machine does one step of work.

    The k-th of these is at most the k-th smallest completion time of any schedule of the same jobs on
    ``num_machines`` unit-speed machines (one job at a time each, no job before its release, each taking at
    least its work): the fast machine can mimic such a schedule, sharing itself among the jobs the machines
    run, with the same completion times; and among one-machine preemptive schedules, SRPT completes at least as
    many jobs by every time as any other. Completions land on boundaries, hence the rounding up.
    """
    order = np.lexsort((work, release))
    rel = (np.asarray(release, np.int64)[order] * num_machines).tolist()
    wk = np.asarray(work, np.int64)[order].tolist()
    heap: list[list[int]] = []
    done: list[int] = []
    t = 0
    for r, w in zip(rel, wk):
        while heap and t + heap[0][0] <= r:
            t += heapq.heappop(heap)[0]
            done.append(t)
        if heap:
            heap[0][0] -= r - t  # the top keeps the smallest remaining work: still a heap
        t = r
        heapq.heappush(heap, [w, len(done) + len(heap)])
    while heap:
        t += heapq.heappop(heap)[0]
        done.append(t)
    return -(-np.array(done, np.int64) // num_machines)


def flow_bound_of(config: SimConfig, release: np.ndarray, service: np.ndarray) -> FlowBound:
    """:func:`flow_bound` from the tasks' arrival boundaries and :func:`service_steps` (every task revealed).

    The argument. Let ``r_j`` be a window task's arrival, ``C_j`` its delivery, ``H`` the horizon; its measured
    flow is ``min(C_j, H) - r_j``. (1) Per task: dispatched at ``r_j`` or later and tied to its AMR ``s_j``
    steps, ``C_j >= r_j + s_j``, so its flow is at least ``min(s_j, H - r_j)``. (2) The fleet: the window's
    tasks form a schedule on ``num_amrs`` machines (each task on one AMR for at least ``s_j`` steps from a
    boundary ``>= r_j``, one at a time per AMR; leaving out the other tasks only frees AMRs), so the k-th
    smallest ``C`` is at least the k-th completion of :func:`srpt_completions`. Sorted, the k-th smallest ``C``
    is at least the larger of the k-th smallest ``r_j + s_j`` and the k-th SRPT completion; and
    ``sum_j min(C_j, H)`` is the sum over the sorted ``C``. Subtracting the arrivals gives a bound on the flow
    sum at least as large as (1)'s. The p95 bound is the percentile of (1)'s per-task bounds (a percentile
    does not fall when any value rises).
    """
    lo, hi = config.warmup, config.horizon
    release = np.asarray(release, np.int64)
    service = np.asarray(service, np.int64)
    window = (release >= lo) & (release < hi)
    rel, svc = release[window], service[window]
    if not len(rel):
        return FlowBound(float("nan"), float("nan"), np.zeros(0, np.int64), False)
    per_task = np.minimum(svc, hi - rel)
    own = np.sort(rel + svc)
    fleet = srpt_completions(rel, svc, config.num_amrs)
    completions = np.minimum(np.maximum(own, fleet), hi)
    total = int(completions.sum() - rel.sum())
    return FlowBound(total / len(rel), float(np.percentile(per_task, 95)), per_task, total > int(per_task.sum()))


def replication_starts(wmap: WarehouseMap, config: SimConfig, seed: int) -> np.ndarray:
    """The start cells a replication of ``seed`` draws for its AMRs (as :class:`~warehouse_marl.core.sim.Simulation`)."""
    return draw_starts(wmap, config.num_amrs, np.random.default_rng(replication_stream(seed, "starts")))


def _lifelong(config: SimConfig) -> None:
    if not config.lifelong:
        raise ValueError("lifelong bounds need a lifelong config (SimConfig.horizon is None: a batch)")


def flow_bound(config: SimConfig, wmap: WarehouseMap, seed: int) -> FlowBound:
    """Lower bounds on ``flow_mean`` and ``flow_p95`` of the replication (Poisson or trace stream) of ``seed``.

    :func:`flow_bound_of` has the argument; :func:`service_steps` the per-task steps it rests on.

    Raises:
        ValueError: A batch or pool config (a pool's arrivals depend on the dispatcher).
    """
    _lifelong(config)
    if config.stream.kind not in ("poisson", "trace"):
        raise ValueError(f"flow bounds need a Poisson or trace stream, not {config.stream.kind!r}")
    arrivals = draw_arrivals(wmap, config, seed)
    service = service_steps(config, wmap, arrivals.tasks, replication_starts(wmap, config, seed))
    return flow_bound_of(config, arrivals.release, service)


def pool_deliveries_bound(config: SimConfig, service: np.ndarray) -> int:
    """:func:`throughput_bound`'s count: at most this many deliveries in the window ``W < t <= H`` of a pool.

    The argument. Pool tasks are revealed in id order, ``pool_size`` at t = 0 and one per delivery, so the D-th
    delivered task was dispatched while at most ``pool_size + D - 1`` were revealed: every task of a replication
    with ``D`` deliveries is among the first ``pool_size + D - 1`` ids. (1) Over ``[0, H]`` each AMR's tasks
    take at least their service steps one after another, so ``D`` deliveries need the ``D`` smallest service
    steps among those ids to sum to at most ``num_amrs * H``: the largest such ``D`` bounds the total, found
    by shrinking a crude bound until it holds still. (2) In the window, an AMR's deliveries after its first one
    there are served between that first delivery (``>= W + 1``) and ``H``, so all but at most ``num_amrs`` of the
    window's deliveries have service steps summing to at most ``num_amrs * (H - W - 1)``; they are distinct
    tasks among the first ``pool_size + D_total - 1`` ids, so their count is at most the most smallest service
    steps there that fit.
    """
    n, lo, hi = config.num_amrs, config.warmup, config.horizon
    pool = config.stream.pool_size
    service = np.asarray(service, np.int64)
    if not len(service):
        return 0
    low = max(int(service.min()), 1)
    total = min(n * (hi // low + 1), len(service))
    while True:  # (1): the smallest sums of the candidates fit the fleet's time
        cheapest = np.cumsum(np.sort(service[: min(len(service), pool + total - 1)]))
        fits = int(np.searchsorted(cheapest, n * hi, side="right"))
        if fits >= total:
            break
        total = fits
    cheapest = np.cumsum(np.sort(service[: min(len(service), pool + total - 1)]))
    after_first = int(np.searchsorted(cheapest, n * max(hi - lo - 1, 0), side="right"))
    return min(total, after_first + n)


def throughput_bound(config: SimConfig, wmap: WarehouseMap, seed: int) -> float:
    """An upper bound on the ``throughput`` (deliveries per 1,000 steps in the window) of a pool replication of
    ``seed``: ``1000 * pool_deliveries_bound / (H - W)`` (:func:`pool_deliveries_bound` has the argument).

    Raises:
        ValueError: Not a pool config.
    """
    _lifelong(config)
    if config.stream.kind != "pool":
        raise ValueError(f"the throughput bound needs a pool stream, not {config.stream.kind!r}")
    arrivals = draw_arrivals(wmap, config, seed)
    service = service_steps(config, wmap, arrivals.tasks, replication_starts(wmap, config, seed))
    return 1000.0 * pool_deliveries_bound(config, service) / (config.horizon - config.warmup)


def _config_and_map(scenario_or_config, wmap: WarehouseMap | None) -> tuple[SimConfig, WarehouseMap]:
    config = getattr(scenario_or_config, "config", scenario_or_config)
    if not isinstance(config, SimConfig):
        raise TypeError(f"expected a Scenario or SimConfig, got {type(scenario_or_config).__name__}")
    if wmap is None:
        if not hasattr(scenario_or_config, "load_map"):
            raise ValueError("a SimConfig needs its map: lifelong_bound(config, wmap, seed)")
        wmap = scenario_or_config.load_map()
    return config, wmap


def lifelong_bound(scenario_or_config, wmap: WarehouseMap | None, seed: int) -> float:
    """The bound on the primary measure of one lifelong replication that no dispatcher can beat.

    ``flow_mean`` (Poisson, trace): a lower bound (:func:`flow_bound`); ``throughput`` (pool): an upper bound
    (:func:`throughput_bound`).

    Args:
        scenario_or_config: A :class:`~warehouse_marl.core.scenarios.Scenario` or a lifelong :class:`SimConfig`.
        wmap: The map (``None``: the scenario's own).
        seed: The replication seed.

    Raises:
        ValueError: A batch config, or a config without its map.
    """
    config, wmap = _config_and_map(scenario_or_config, wmap)
    _lifelong(config)
    if config.stream.kind == "pool":
        return throughput_bound(config, wmap, seed)
    return flow_bound(config, wmap, seed).mean


def scenario_bounds(scenario_or_config, seeds: Iterable[int], wmap: WarehouseMap | None = None) -> np.ndarray:
    """``(len(seeds),) float64``: :func:`lifelong_bound` for each seed (the map loaded once)."""
    config, wmap = _config_and_map(scenario_or_config, wmap)
    seeds: Sequence[int] = list(seeds)
    return np.array([lifelong_bound(config, wmap, int(s)) for s in seeds], np.float64)


__all__ = [
    "FlowBound", "flow_bound", "flow_bound_of", "lifelong_bound", "nearest_distance", "pool_deliveries_bound",
    "replication_starts", "scenario_bounds", "service_steps", "srpt_completions", "throughput_bound",
]
