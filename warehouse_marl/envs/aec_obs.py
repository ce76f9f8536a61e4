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
"""Features of the whole system, first in the ``"features"`` vector (batch scenarios)."""

LIFELONG_GLOBAL_FEATURES = ("time", "visible_fraction", "backlog_fraction")
"""The global features of a lifelong scenario: time; visible unassigned tasks / ``max_visible``; the unassigned
tasks waiting behind them / ``max_visible``, at most 1."""

_AFTER_STATES = ("held", "route_left", "handling_left", "hold_left", "target_row", "target_col")

AMR_FEATURES = (
    "row", "col",
    *(f"state_{s.name.lower()}" for s in AmrState if s != AmrState.BROKEN),
    *_AFTER_STATES,
)
"""Features of one AMR; one block per AMR follows the global features, the observing AMR first (batch scenarios,
where no AMR is ever ``BROKEN``)."""

LIFELONG_AMR_FEATURES = ("row", "col", *(f"state_{s.name.lower()}" for s in AmrState), *_AFTER_STATES, "stopped_left")
"""The AMR features of a lifelong scenario: the batch ones with ``state_broken`` after the other states, then
``stopped_left``, the steps until a stopped (``BROKEN``) AMR's breakdown or delay ends, divided by the longest
incident the scenario draws (0 for an AMR that is not stopped)."""

TASK_FEATURES = (
    "valid", "retrieval", "pickup_row", "pickup_col", "dropoff_row", "dropoff_col",
    "distance_to_pickup", "pickup_to_dropoff", "age",
)
"""Features of one task slot; one block per slot comes last. All zero unless the slot holds an unassigned task
(lifelong: a visible one)."""

IMAGE_CHANNELS = (
    "obstacle", "shelf", "dock", "waiting_pickup", "waiting_dropoff", "other_amr", "other_route", "self",
)
"""Channels of the ``"image"`` observation, in order; each cell is 255 where the channel holds, else 0."""

_T = {name: k for k, name in enumerate(TASK_FEATURES)}
_HANDLING = (AmrState.LOADING, AmrState.UNLOADING)
_CARRYING_TASK = (AmrState.LOADING, AmrState.CARRYING, AmrState.UNLOADING)


class FeatureEncoder:
    """The ``"features"`` vector of a simulation, as AMR ``i`` sees it.

    A batch scenario's task slot ``k`` is task ``k``; a lifelong scenario's is the ``k``-th oldest visible
    unassigned task (the ``tasks`` :meth:`encode` is given), and its blocks are the lifelong ones
    (:data:`LIFELONG_GLOBAL_FEATURES`, :data:`LIFELONG_AMR_FEATURES`).

    Args:
        wmap: The map.
        config: The scenario's rules and fleet.
        routes: The map's route table (distances).
        max_tasks: Task slots (at least ``config.num_tasks``; lifelong: ``config.max_visible``).
    """

    def __init__(self, wmap: WarehouseMap, config: SimConfig, routes: RouteTable, max_tasks: int):
        height, width = wmap.shape
        self.map, self.routes = wmap, routes
        self.lifelong = config.lifelong
        self.num_amrs, self.num_tasks, self.max_tasks = config.num_amrs, config.num_tasks, max_tasks
        self.max_visible = config.max_visible
        self.global_features = LIFELONG_GLOBAL_FEATURES if self.lifelong else GLOBAL_FEATURES
        self.amr_features = LIFELONG_AMR_FEATURES if self.lifelong else AMR_FEATURES
        self._a = {name: k for k, name in enumerate(self.amr_features)}
        self._row_scale = 1.0 / max(height - 1, 1)
        self._col_scale = 1.0 / max(width - 1, 1)
        self._dist_scale = 1.0 / max(routes.max_distance(), 1)
        self._handling_scale = 1.0 / max(config.load_steps, config.unload_steps, 1)
        self._hold_scale = 1.0 / max(config.traffic.hold_steps, 1)
        incidents = [d.max_steps for d in (config.breakdowns, config.delays) if d is not None]
        self._stopped_scale = 1.0 / max(incidents, default=1)
        self.max_time = (config.horizon if self.lifelong else config.max_steps) / TIME_SCALE
        self._amr_start = len(self.global_features)
        self._task_start = self._amr_start + self.num_amrs * len(self.amr_features)
        self.size = self._task_start + max_tasks * len(TASK_FEATURES)
        self._static_tasks = np.zeros((0, len(TASK_FEATURES)), np.float32)
        self._kernel_args = None  # (run, compiled encoder, its arguments) for the last compiled run encoded
        # The compiled encoder's scales and block layout (envs/features_kernel.py's ``scales`` and ``layout``).
        A = self._a
        self._kernel_constants = (
            np.array([self._row_scale, self._col_scale, self._dist_scale, self._handling_scale, self._hold_scale,
                      TIME_SCALE], np.float64),
            np.array([self._amr_start, self._task_start, len(self.amr_features), len(TASK_FEATURES), width,
                      A["row"], A["col"], A["state_idle"], A["held"], A["route_left"], A["handling_left"],
                      A["hold_left"], A["target_row"], A["target_col"], _T["distance_to_pickup"], _T["age"]],
                     np.int64),
        )

    def __getstate__(self) -> dict:
        """Pickle without the compiled encoder and its run (looked up again on first use)."""
        return {**self.__dict__, "_kernel_args": None}

    def slices(self) -> dict[str, slice]:
        """Where each block sits: ``"global"``, ``"amr<k>"`` (``amr0`` the observing AMR), ``"task<k>"``."""
        out = {"global": slice(0, self._amr_start)}
        a, t = len(self.amr_features), len(TASK_FEATURES)
        out.update({f"amr{k}": slice(self._amr_start + k * a, self._amr_start + (k + 1) * a)
                    for k in range(self.num_amrs)})
        out.update({f"task{k}": slice(self._task_start + k * t, self._task_start + (k + 1) * t)
                    for k in range(self.max_tasks)})
        return out

    def names(self) -> list[str]:
        """Name of every entry, e.g. ``"amr1_held"``, ``"task7_age"``."""
        names = list(self.global_features)
        names += [f"amr{k}_{f}" for k in range(self.num_amrs) for f in self.amr_features]
        names += [f"task{k}_{f}" for k in range(self.max_tasks) for f in TASK_FEATURES]
        return names

    def highs(self) -> np.ndarray:
        """``(size,) float32`` upper bounds: 1, except the time features (``max_steps / 1000``; lifelong:
        ``horizon / 1000``)."""
        highs = np.ones(self.size, np.float32)
        highs[self.global_features.index("time")] = self.max_time
        highs[self._task_start :].reshape(self.max_tasks, -1)[:, _T["age"]] = self.max_time
        return highs

    def begin(self, sim: Simulation) -> None:
        """A new replication: the task features that never change, computed once (lifelong: for every task
        the replication holds, read slot by slot as they become visible)."""
        tasks = sim.tasks
        static = np.zeros((len(tasks), len(TASK_FEATURES)), np.float32)
        static[:, _T["valid"]] = 1.0
        static[:, _T["retrieval"]] = tasks.kinds == TaskKind.RETRIEVAL
        static[:, _T["pickup_row"]] = tasks.pickups[:, 0] * self._row_scale
        static[:, _T["pickup_col"]] = tasks.pickups[:, 1] * self._col_scale
        static[:, _T["dropoff_row"]] = tasks.dropoffs[:, 0] * self._row_scale
        static[:, _T["dropoff_col"]] = tasks.dropoffs[:, 1] * self._col_scale
        carry = self.routes.distances(tasks.dropoff_cells, tasks.pickup_cells)
        static[:, _T["pickup_to_dropoff"]] = np.minimum(carry * self._dist_scale, 1.0)
        self._static_tasks = static

    def encode(self, sim: Simulation | CompiledRun, i: int, tasks: np.ndarray | None = None) -> np.ndarray:
        """``(size,) float32``: the vector as AMR ``i`` sees it now (the others in cyclic order after it).

        ``sim`` is a :class:`Simulation` or a :class:`~warehouse_marl.core.compiled.CompiledRun` (then the compiled
        encoder of :mod:`warehouse_marl.envs.features_kernel` writes the same values for a batch replication; a
        lifelong one is encoded from the run's :meth:`~warehouse_marl.core.compiled.CompiledRun.simulation`).
        ``tasks``: a lifelong scenario's task in each slot, oldest first (the visible unassigned tasks).
        """
        if self.lifelong:
            if tasks is None:
                raise ValueError("a lifelong scenario's features need the slots' tasks (encode(..., tasks=ids))")
            return self._encode(sim.simulation(), i, np.asarray(tasks, np.int64))
        if isinstance(sim, CompiledRun):
            return self._encode_compiled(sim, i)
        ids = np.flatnonzero(sim.assigned < 0) if not sim.done else np.zeros(0, np.int64)
        return self._encode(sim, i, ids)

    def _encode(self, sim: Simulation, i: int, ids: np.ndarray) -> np.ndarray:
        """The vector with task ``ids[k]`` in slot ``k`` (batch: ``ids`` are the unassigned tasks, each in the
        slot of its own id)."""
        t = sim.time
        tasks = sim.tasks
        A = self._a
        out = np.zeros(self.size, np.float32)
        out[0] = t / TIME_SCALE
        if self.lifelong:
            slots = np.arange(len(ids))
            waiting = 0 if sim.done else len(sim.unassigned())
            out[1] = len(ids) / self.max_visible
            out[2] = min((waiting - len(ids)) / self.max_visible, 1.0)
            resume = sim.resume_states
        else:
            slots = ids
            out[1] = len(ids) / self.num_tasks
            out[2] = sim.num_delivered / self.num_tasks
        rows, cols = self.map.rows, self.map.cols
        n = self.num_amrs
        amrs = out[self._amr_start : self._task_start].reshape(n, len(self.amr_features))
        cells = sim.cells
        row, col, state0, held = A["row"], A["col"], A["state_idle"], A["held"]
        route_left, handling_left, hold_at = A["route_left"], A["handling_left"], A["hold_left"]
        target_row, target_col = A["target_row"], A["target_col"]
        for k in range(n):
            j = (i + k) % n
            cell = int(cells[j])
            state = sim.state[j]
            block = amrs[k]
            block[row] = rows[cell] * self._row_scale
            block[col] = cols[cell] * self._col_scale
            block[state0 + int(state)] = 1.0
            hold_left = sim.hold_until[j] - t
            block[held] = hold_left > 0
            block[route_left] = min((len(sim.route[j]) - sim.route_idx[j]) * self._dist_scale, 1.0)
            goal = state
            if state == AmrState.BROKEN:
                block[A["stopped_left"]] = min(max(sim.broken_until[j] - t, 0) * self._stopped_scale, 1.0)
                goal = AmrState(resume[j])  # where it goes once it is back
            if state in _HANDLING:
                block[handling_left] = min((sim.handling_until[j] - t) * self._handling_scale, 1.0)
            block[hold_at] = min(max(hold_left, 0) * self._hold_scale, 1.0)
            task = sim.task_of[j]
            if goal == AmrState.TO_PICKUP:
                target = int(tasks.pickup_cells[task])
            elif goal in _CARRYING_TASK:
                target = int(tasks.dropoff_cells[task])
            else:
                target = cell
            block[target_row] = rows[target] * self._row_scale
            block[target_col] = cols[target] * self._col_scale
        if len(ids):  # task blocks: the static part, then the distance and age now
            blocks = out[self._task_start :].reshape(self.max_tasks, len(TASK_FEATURES))
            blocks[slots] = self._static_tasks[ids]
            dist = self.routes.distances(tasks.pickup_cells[ids], int(cells[i]))
            blocks[slots, _T["distance_to_pickup"]] = np.minimum(dist * self._dist_scale, 1.0)
            release = sim.release[ids] if self.lifelong else 0
            blocks[slots, _T["age"]] = (t - release) / TIME_SCALE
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

    def encode(self, sim: Simulation | CompiledRun, i: int, tasks: np.ndarray | None = None) -> np.ndarray:
        """``(C, H, W) uint8``: the map's planes, the waiting tasks, the other AMRs and their routes, and ``i``.

        ``tasks``: the waiting tasks to draw (a lifelong scenario's visible ones); ``None``: every unassigned task.
        """
        image = self.static.copy()
        flat = image.reshape(len(IMAGE_CHANNELS), -1)  # (C, H*W) view
        if not sim.done:
            ids = np.flatnonzero(sim.assigned < 0) if tasks is None else np.asarray(tasks, np.int64)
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


__all__ = ["AMR_FEATURES", "GLOBAL_FEATURES", "IMAGE_CHANNELS", "LIFELONG_AMR_FEATURES", "LIFELONG_GLOBAL_FEATURES",
           "TASK_FEATURES", "TIME_SCALE", "FeatureEncoder", "ImageEncoder"]
