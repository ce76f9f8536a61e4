"""The AEC env's two observations of a live simulation, from one AMR's view (numpy only).

* :class:`FeatureEncoder` (``obs_type="features"``): a ``float32`` vector of named blocks (global, one per AMR,
  one per task slot); :meth:`FeatureEncoder.slices` says where each block and feature sits.
* :class:`ImageEncoder` (``obs_type="image"``): ``(C, H, W) uint8`` planes, one per :data:`IMAGE_CHANNELS`.

The values are documented in :class:`~warehouse_marl.envs.aec.WarehouseAecEnv`.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core import DOCK, OBSTACLE, SHELF, AmrState, Simulation, TaskKind, WarehouseMap
from warehouse_marl.core.compiled import CompiledRun
from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.routing import RouteTable

TIME_SCALE = 1000.0
"""Time features are sim time steps divided by this (a replication takes a few hundred steps)."""

GLOBAL_FEATURES = ("time", "unassigned_fraction", "delivered_fraction")
"""Features of the whole system, first in the ``"features"`` vector."""

AMR_FEATURES = (
    "row", "col",
    *(f"state_{s.name.lower()}" for s in AmrState),
    "held", "route_left", "handling_left", "hold_left", "target_row", "target_col",
)
"""Features of one AMR; one block per AMR follows the global features, the observing AMR first."""

TASK_FEATURES = (
    "valid", "retrieval", "pickup_row", "pickup_col", "dropoff_row", "dropoff_col",
    "distance_to_pickup", "pickup_to_dropoff", "age",
)
"""Features of one task slot; one block per slot comes last. All zero unless the slot's task is unassigned."""

IMAGE_CHANNELS = (
    "obstacle", "shelf", "dock", "waiting_pickup", "waiting_dropoff", "other_amr", "other_route", "self",
)
"""Channels of the ``"image"`` observation, in order; each cell is 255 where the channel holds, else 0."""

# Where each feature sits in its block (named, so the encoder reads like the tables above).
_A = {name: k for k, name in enumerate(AMR_FEATURES)}
_T = {name: k for k, name in enumerate(TASK_FEATURES)}
_STATE0 = _A[f"state_{AmrState(0).name.lower()}"]
_ROW = _A["row"]
_COL = _A["col"]
_HELD = _A["held"]
_ROUTE_LEFT = _A["route_left"]
_HANDLING_LEFT = _A["handling_left"]
_HOLD_LEFT = _A["hold_left"]
_TARGET_ROW = _A["target_row"]
_TARGET_COL = _A["target_col"]
_HANDLING = (AmrState.LOADING, AmrState.UNLOADING)
_CARRYING_TASK = (AmrState.LOADING, AmrState.CARRYING, AmrState.UNLOADING)


class FeatureEncoder:
    """The ``"features"`` vector of a simulation, as AMR ``i`` sees it.

    Args:
        wmap: The map.
        config: The scenario's rules and fleet.
        routes: The map's route table (distances).
        max_tasks: Task slots (at least ``config.num_tasks``).
    """

    def __init__(self, wmap: WarehouseMap, config: SimConfig, routes: RouteTable, max_tasks: int):
        height, width = wmap.shape
        self.map, self.routes = wmap, routes
        self.num_amrs, self.num_tasks, self.max_tasks = config.num_amrs, config.num_tasks, max_tasks
        self._row_scale = 1.0 / max(height - 1, 1)
        self._col_scale = 1.0 / max(width - 1, 1)
        self._dist_scale = 1.0 / max(routes.max_distance(), 1)
        self._handling_scale = 1.0 / max(config.load_steps, config.unload_steps, 1)
        self._hold_scale = 1.0 / max(config.traffic.hold_steps, 1)
        self.max_time = config.max_steps / TIME_SCALE
        self._amr_start = len(GLOBAL_FEATURES)
        self._task_start = self._amr_start + self.num_amrs * len(AMR_FEATURES)
        self.size = self._task_start + max_tasks * len(TASK_FEATURES)
        self._static_tasks = np.zeros((0, len(TASK_FEATURES)), np.float32)
        self._kernel_args = None  # (run, compiled encoder, its arguments) for the last compiled run encoded
        # The compiled encoder's scales and block layout (envs/features_kernel.py's ``scales`` and ``layout``).
        self._kernel_constants = (
            np.array([self._row_scale, self._col_scale, self._dist_scale, self._handling_scale, self._hold_scale,
                      TIME_SCALE], np.float64),
            np.array([self._amr_start, self._task_start, len(AMR_FEATURES), len(TASK_FEATURES), width, _ROW, _COL,
                      _STATE0, _HELD, _ROUTE_LEFT, _HANDLING_LEFT, _HOLD_LEFT, _TARGET_ROW, _TARGET_COL,
                      _T["distance_to_pickup"], _T["age"]], np.int64),
        )

    def __getstate__(self) -> dict:
        """Pickle without the compiled encoder and its run (looked up again on first use)."""
        return {**self.__dict__, "_kernel_args": None}

    def slices(self) -> dict[str, slice]:
        """Where each block sits: ``"global"``, ``"amr<k>"`` (``amr0`` the observing AMR), ``"task<k>"``."""
        out = {"global": slice(0, self._amr_start)}
        a, t = len(AMR_FEATURES), len(TASK_FEATURES)
        out.update({f"amr{k}": slice(self._amr_start + k * a, self._amr_start + (k + 1) * a)
                    for k in range(self.num_amrs)})
        out.update({f"task{k}": slice(self._task_start + k * t, self._task_start + (k + 1) * t)
                    for k in range(self.max_tasks)})
        return out

    def names(self) -> list[str]:
        """Name of every entry, e.g. ``"amr1_held"``, ``"task7_age"``."""
        names = list(GLOBAL_FEATURES)
        names += [f"amr{k}_{f}" for k in range(self.num_amrs) for f in AMR_FEATURES]
        names += [f"task{k}_{f}" for k in range(self.max_tasks) for f in TASK_FEATURES]
        return names

    def highs(self) -> np.ndarray:
        """``(size,) float32`` upper bounds: 1, except the time features (``max_steps / 1000``)."""
        highs = np.ones(self.size, np.float32)
        highs[GLOBAL_FEATURES.index("time")] = self.max_time
        highs[self._task_start :].reshape(self.max_tasks, -1)[:, _T["age"]] = self.max_time
        return highs

    def begin(self, sim: Simulation) -> None:
        """A new replication: the task features that never change, computed once."""
        tasks = sim.tasks
        static = np.zeros((self.num_tasks, len(TASK_FEATURES)), np.float32)
        static[:, _T["valid"]] = 1.0
        static[:, _T["retrieval"]] = tasks.kinds == TaskKind.RETRIEVAL
        static[:, _T["pickup_row"]] = tasks.pickups[:, 0] * self._row_scale
        static[:, _T["pickup_col"]] = tasks.pickups[:, 1] * self._col_scale
        static[:, _T["dropoff_row"]] = tasks.dropoffs[:, 0] * self._row_scale
        static[:, _T["dropoff_col"]] = tasks.dropoffs[:, 1] * self._col_scale
        carry = self.routes.distances(tasks.dropoff_cells, tasks.pickup_cells)
        static[:, _T["pickup_to_dropoff"]] = np.minimum(carry * self._dist_scale, 1.0)
        self._static_tasks = static

    def encode(self, sim: Simulation | CompiledRun, i: int) -> np.ndarray:
        """``(size,) float32``: the vector as AMR ``i`` sees it now (the others in cyclic order after it).

        ``sim`` is a :class:`Simulation` or a :class:`~warehouse_marl.core.compiled.CompiledRun` (then the compiled
        encoder of :mod:`warehouse_marl.envs.features_kernel` writes the same values).
        """
        if isinstance(sim, CompiledRun):
            return self._encode_compiled(sim, i)
        t = sim.time
        tasks = sim.tasks
        m = self.num_tasks
        out = np.zeros(self.size, np.float32)
        unassigned = sim.assigned < 0 if not sim.done else np.zeros(m, bool)  # (num_tasks,) bool
        out[0] = t / TIME_SCALE
        out[1] = unassigned.sum() / m
        out[2] = sim.num_delivered / m
        rows, cols = self.map.rows, self.map.cols
        n = self.num_amrs
        amrs = out[self._amr_start : self._task_start].reshape(n, len(AMR_FEATURES))
        cells = sim.cells
        for k in range(n):
            j = (i + k) % n
            cell = int(cells[j])
            state = sim.state[j]
            block = amrs[k]
            block[_ROW] = rows[cell] * self._row_scale
            block[_COL] = cols[cell] * self._col_scale
            block[_STATE0 + int(state)] = 1.0
            hold_left = sim.hold_until[j] - t
            block[_HELD] = hold_left > 0
            block[_ROUTE_LEFT] = min((len(sim.route[j]) - sim.route_idx[j]) * self._dist_scale, 1.0)
            if state in _HANDLING:
                block[_HANDLING_LEFT] = min((sim.handling_until[j] - t) * self._handling_scale, 1.0)
            block[_HOLD_LEFT] = min(max(hold_left, 0) * self._hold_scale, 1.0)
            task = sim.task_of[j]
            if state == AmrState.TO_PICKUP:
                target = int(tasks.pickup_cells[task])
            elif state in _CARRYING_TASK:
                target = int(tasks.dropoff_cells[task])
            else:
                target = cell
            block[_TARGET_ROW] = rows[target] * self._row_scale
            block[_TARGET_COL] = cols[target] * self._col_scale
        ids = np.flatnonzero(unassigned)
        if len(ids):  # task blocks: the static part, then the distance and age now
            slots = out[self._task_start :].reshape(self.max_tasks, len(TASK_FEATURES))
            slots[ids] = self._static_tasks[ids]
            dist = self.routes.distances(tasks.pickup_cells[ids], int(cells[i]))
            slots[ids, _T["distance_to_pickup"]] = np.minimum(dist * self._dist_scale, 1.0)
            slots[ids, _T["age"]] = t / TIME_SCALE
        return out

    def _encode_compiled(self, run: CompiledRun, i: int) -> np.ndarray:
        if self._kernel_args is None or self._kernel_args[0] is not run:
            from warehouse_marl.envs import features_kernel  # numba: present wherever a CompiledRun is

            table = run.route_table
            # The run's live arrays (the same objects for its whole replication), then the constants.
            args = (*run.kernel_arrays(), run.tasks.pickup_cells, run.tasks.dropoff_cells, table.target_index,
                    table.target_dist, self._static_tasks, *self._kernel_constants)
            self._kernel_args = (run, features_kernel.encode, args)
        _, encode, args = self._kernel_args
        return encode(np.empty(self.size, np.float32), i, *args)


class ImageEncoder:
    """The ``"image"`` planes of a simulation, as AMR ``i`` sees it (:data:`IMAGE_CHANNELS`).

    Args:
        wmap: The map.
        num_amrs: Fleet size.
    """

    def __init__(self, wmap: WarehouseMap, num_amrs: int):
        height, width = wmap.shape
        kinds = wmap.kinds
        static = np.zeros((len(IMAGE_CHANNELS), height, width), np.uint8)  # (C, H, W) uint8
        static[IMAGE_CHANNELS.index("obstacle")] = np.where(kinds == OBSTACLE, 255, 0)
        static[IMAGE_CHANNELS.index("shelf")] = np.where(kinds == SHELF, 255, 0)
        static[IMAGE_CHANNELS.index("dock")] = np.where(kinds == DOCK, 255, 0)
        self.static = static
        self.num_amrs = num_amrs
        self.shape = static.shape

    def encode(self, sim: Simulation | CompiledRun, i: int) -> np.ndarray:
        """``(C, H, W) uint8``: the map's planes, the waiting tasks, the other AMRs and their routes, and ``i``."""
        image = self.static.copy()
        flat = image.reshape(len(IMAGE_CHANNELS), -1)  # (C, H*W) view
        if not sim.done:
            ids = np.flatnonzero(sim.assigned < 0)
            flat[IMAGE_CHANNELS.index("waiting_pickup"), sim.tasks.pickup_cells[ids]] = 255
            flat[IMAGE_CHANNELS.index("waiting_dropoff"), sim.tasks.dropoff_cells[ids]] = 255
        cells = sim.cells
        others = [j for j in range(self.num_amrs) if j != i]
        if others:
            flat[IMAGE_CHANNELS.index("other_amr"), cells[others]] = 255
            routes = [sim.remaining_route(j) for j in others]
            flat[IMAGE_CHANNELS.index("other_route"), np.concatenate(routes)] = 255
        flat[IMAGE_CHANNELS.index("self"), cells[i]] = 255
        return image


__all__ = ["AMR_FEATURES", "GLOBAL_FEATURES", "IMAGE_CHANNELS", "TASK_FEATURES", "TIME_SCALE", "FeatureEncoder",
           "ImageEncoder"]
