"""The bridge between a :class:`~warehouse_marl.core.sim.Simulation` and the compiled kernel (numba).

:func:`compiled_kernel` imports :mod:`warehouse_marl.core.std_kernel` on first use (so ``import
warehouse_marl.core`` never imports numba); :func:`kernel_state` writes a simulation's state into the kernel's
arrays (a :class:`KernelState`), and :func:`load_kernel_state` writes a kernel state back into a simulation.
The engines (:mod:`warehouse_marl.core.compiled`) and :meth:`Simulation.run_std` go through these functions only.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from warehouse_marl.core.config import CONTACT_MODES, SimConfig
from warehouse_marl.core.measures import lifelong_measures
from warehouse_marl.core.request import PENDING
from warehouse_marl.core.routing import RouteTable
from warehouse_marl.core.types import AmrState, Metrics, frozen, replication_metrics

JIT_VARIABLE = "WAREHOUSE_MARL_JIT"
"""The environment variable that switches the compiled engine: ``1`` (the default) or ``0`` (the Python one)."""

_MODE_CODES = {mode: code for code, mode in enumerate(CONTACT_MODES)}  # contact modes as the kernel codes them
_STATES = tuple(AmrState)  # by value
_kernel: object = None  # the compiled kernel module once imported; False where numba is missing


def jit_enabled() -> bool:
    """Whether the compiled engine may run: ``WAREHOUSE_MARL_JIT`` unset, empty or ``1``; ``0`` turns it off.

    Read at every call (so a test or a user can switch it at run time). The compiled engine also needs numba
    (:func:`compiled_kernel`); without it the Python engine runs, with the same results.

    Raises:
        ValueError: The variable holds anything else (the message names it and its value).
    """
    value = os.environ.get(JIT_VARIABLE, "").strip()
    if value not in ("", "0", "1"):
        raise ValueError(f"{JIT_VARIABLE} must be 0 (the Python engine) or 1 (the compiled one), got {value!r}")
    return value != "0"


def compiled_kernel():
    """The compiled kernel module (:mod:`warehouse_marl.core.std_kernel`), or ``None``.

    ``None`` if :func:`jit_enabled` is false or numba cannot be imported. The module (and numba) is imported
    on the first call only; its first run compiles the kernel, or loads it from numba's on-disk cache. Where
    the cache is cold (a new install), a one-line notice on stderr says so before the wait
    (``std_kernel.COMPILE_NOTICE``; ``benchmarks/sim_speed.py --quickstart`` measures the wait).
    """
    global _kernel
    if not jit_enabled():
        return None
    if _kernel is None:
        try:
            from warehouse_marl.core import std_kernel as module
        except ImportError:
            module = False
        if module and module.cache_is_warm() is False:
            print(module.COMPILE_NOTICE, file=sys.stderr, flush=True)
        _kernel = module
    return _kernel or None


_plan_kernel: object = None


def plan_kernel():
    """The compiled plan search (:mod:`warehouse_marl.core.plan_kernel`), or ``None`` where
    :func:`compiled_kernel` is ``None``; imported (and compiled, or loaded from numba's cache) on first use, with
    the same one-line notice where its cache is cold."""
    global _plan_kernel
    if compiled_kernel() is None:
        return None
    if _plan_kernel is None:
        from warehouse_marl.core import plan_kernel as module

        if _kernel.cache_is_warm(module.anneal) is False:
            print(_kernel.COMPILE_NOTICE, file=sys.stderr, flush=True)
        _plan_kernel = module
    return _plan_kernel


class KernelState:
    """A simulation's state as the compiled kernel's arrays (:mod:`warehouse_marl.core.std_kernel`), and its runs.

    Made by :func:`kernel_state`; :meth:`run` advances it in place, and :func:`load_kernel_state` writes it back
    into a simulation. ``events`` collects the counted contacts of every run, as
    :attr:`Simulation.events` holds them.
    """

    __slots__ = ("_args", "_constants", "a", "assigned", "close", "config", "events", "incidents", "kernel",
                 "lost_steps", "p", "per_task", "queue", "routes")

    _MUTABLE = ("p", "a", "routes", "queue", "close", "assigned", "per_task")

    def __init__(self, kernel, p, radius2, a, routes, queue, close, assigned, per_task, incidents, table: RouteTable,
                 config: SimConfig, lost_steps: int):
        self.kernel, self.p, self.a, self.routes = kernel, p, a, routes
        self.queue, self.close, self.assigned, self.per_task = queue, close, assigned, per_task
        self.incidents, self.config, self.lost_steps = incidents, config, lost_steps
        self.events: list[tuple[int, int, int, str]] = []
        self._constants = _route_arrays(table)
        self._bind(radius2)

    def _bind(self, radius2: float) -> None:
        """The kernel's arguments, kept as one tuple (built once: a run is called per decision)."""
        self._args = (self.p, radius2, self.a, self.routes, self.queue, self.close, self.assigned, self.per_task,
                      self.incidents, *self._constants)

    @property
    def delivery(self) -> np.ndarray:
        """Per task, its delivery time (-1: not yet): a row of ``per_task``."""
        return self.per_task[self.kernel.T_DELIVERY]

    @property
    def dispatch(self) -> np.ndarray:
        """Per task, its dispatch time (-1: not yet): a row of ``per_task``."""
        return self.per_task[self.kernel.T_DISPATCH]

    @property
    def release(self) -> np.ndarray:
        """Per task, the boundary at which it is revealed (-1: not yet known, a pool's): a row of ``per_task``."""
        return self.per_task[self.kernel.T_RELEASE]

    def __getstate__(self) -> dict:
        """Pickle without the kernel module (a module does not pickle); :meth:`__setstate__` imports it again."""
        return {name: getattr(self, name) for name in self.__slots__ if name != "kernel"}

    def __setstate__(self, state: dict) -> None:
        for name, value in state.items():
            setattr(self, name, value)
        self.kernel = compiled_kernel()
        if self.kernel is None:
            raise RuntimeError("this KernelState was pickled with the compiled engine; here numba is missing or "
                               "WAREHOUSE_MARL_JIT=0")

    @property
    def status(self) -> int:
        """How the last run ended: the kernel's ``STATUS_*``."""
        return int(self.p[self.kernel.P_STATUS])

    @property
    def revealed(self) -> int:
        """How many tasks are revealed (ids ``0 .. revealed - 1``)."""
        return int(self.p[self.kernel.P_REVEALED])

    def copy(self) -> KernelState:
        """An independent copy: the mutable arrays copied, the read-only ones (tasks, route table, incidents)
        shared, no events."""
        twin = object.__new__(KernelState)
        twin.kernel, twin.events, twin._constants = self.kernel, [], self._constants
        twin.incidents, twin.config, twin.lost_steps = self.incidents, self.config, self.lost_steps
        for name in self._MUTABLE:
            setattr(twin, name, getattr(self, name).copy())
        twin._bind(self._args[1])
        return twin

    def metrics(self) -> Metrics:
        """The replication's metrics from the arrays (final once the kernel's run ended)."""
        k, p, a, config = self.kernel, self.p, self.a, self.config
        lifelong = None
        if config.lifelong:
            lifelong = lifelong_measures(config, self.release, self.dispatch, self.delivery,
                                         int(p[k.P_REVEALED]), self.lost_steps)
        return replication_metrics(self.delivery, int(p[k.P_DELIVERED]), int(p[k.P_SUBSTEP] // p[k.P_SPEED]),
                                   a[k.MOVED].tolist(), a[k.HELD].tolist(), a[k.PARKED].tolist(), p[k.P_TRAFFIC],
                                   p[k.P_CONTACTS], p[k.P_TRUNCATED],
                                   idle_before=a[k.IDLE_BEFORE] if a[k.IDLE_BEFORE].any() else None,
                                   release=self.release if config.lifelong else None, lifelong=lifelong)

    def run(self, task: int, stop: bool = False) -> None:
        """Dispatch ``task`` to the pending request (-1: none), then run to the end, or to the next request
        (``stop``)."""
        k = self.kernel
        self.p[k.P_STOP] = stop
        events, num = k.run(*self._args, task)
        if num:
            modes = k.MODES
            self.events.extend([(u, i, j, modes[c]) for u, i, j, c in events[:num].tolist()])

    def forget_future(self) -> None:
        """Know no task not yet revealed and no incident not yet started (what a fork knows)."""
        k = self.kernel
        self.p[k.P_TOTAL] = self.p[k.P_REVEALED]
        self.p[k.P_NUM_INCIDENTS] = self.p[k.P_NEXT_INCIDENT] = 0
        self.incidents = _NO_INCIDENTS
        self._bind(self._args[1])
        self.lost_steps = 0

    def set_route(self, amr: int, cells: np.ndarray) -> None:
        """Start ``amr`` on a route of flat ``cells`` (a policy's waypoints), growing the route array if needed."""
        k, length = self.kernel, len(cells)
        if length > self.routes.shape[1]:
            wider = np.zeros((self.routes.shape[0], length), np.int64)
            wider[:, : self.routes.shape[1]] = self.routes
            self.routes = wider
            self._bind(self._args[1])
        self.routes[amr, :length] = cells
        self.a[k.LENGTH, amr] = length
        self.a[k.IDX, amr] = 0
        self.a[k.NEW_ROUTE, amr] = 1


_NO_DIRS = np.zeros((0, 1), np.uint8)
_NO_DIST = np.zeros((0, 1), np.int32)
_NO_SCRATCH = np.zeros((3, 1), np.int32)
_SPANS: dict[str, int] = {}  # map sha256: a bound on its route lengths (maps without a dense table)


def _route_arrays(table: RouteTable) -> tuple:
    """The kernel's route arguments: ``(target_index, target_dirs, target_dist, neighbours, scratch)``; a dense
    table's own arrays, or, without one, empty ones and a scratch array for the kernel's searches."""
    wmap = table.map
    if table.dense:
        return table.target_index, table.packed_directions(), table.target_dist, wmap.neighbours, _NO_SCRATCH
    return table.target_index, _NO_DIRS, _NO_DIST, wmap.neighbours, np.zeros((3, wmap.num_cells + 1), np.int32)


def _route_capacity(table: RouteTable, kernel) -> int:
    """Cells a route may need: the dense table's longest route, or, without one, twice the farthest any floor cell
    is from one shelf or dock location (a bound on routes within its area; a longer one makes the kernel fall back)."""
    if table.dense:
        return table.max_target_distance
    wmap = table.map
    span = _SPANS.get(wmap.sha256)
    if span is None:
        goals = np.concatenate([wmap.shelf_cells, wmap.dock_cells])
        if not len(goals):
            span = 0
        else:
            scratch = np.zeros((3, wmap.num_cells + 1), np.int32)
            reached = kernel.bfs(int(goals[0]), -1, wmap.neighbours, scratch)
            span = 2 * int(scratch[kernel.S_DIST, scratch[kernel.S_ORDER, reached - 1]])
        _SPANS[wmap.sha256] = span
    return span


_NO_INCIDENTS = np.zeros((4, 0), np.int64)


def _incident_rows(disruptions) -> np.ndarray:
    """A :class:`~warehouse_marl.core.streams.Disruptions` schedule as the kernel's ``(INCIDENT_ROWS, K)`` rows."""
    if not len(disruptions):
        return _NO_INCIDENTS
    return np.array([disruptions.start, disruptions.amr, disruptions.end, disruptions.breakdown],
                    dtype=np.int64).reshape(4, len(disruptions))


def kernel_state(sim, kernel) -> KernelState:
    """The state of ``sim`` (a :class:`~warehouse_marl.core.sim.Simulation`) as the compiled kernel's arrays.

    Copies: running them changes nothing in ``sim``. It knows what ``sim`` knows (a fork: no future arrival or
    incident).
    """
    n, table, rules, config = sim._n, sim.route_table, sim.config.traffic, sim.config
    lengths = [len(r) for r in sim._rows]
    capacity = max(_route_capacity(table, kernel), *lengths, 1)
    routes = np.empty((n, capacity), np.int64)
    for i in range(n):
        if lengths[i]:
            routes[i, : lengths[i]] = sim.route[i]
    a = np.array([sim._cells, sim.state, sim.task_of, sim.route_idx, sim.handling_until, sim.hold_until,
                  sim.parked_at, sim._moved, sim._held_steps, lengths, [0] * n, sim._idle_before, sim.broken_until,
                  sim._resume], dtype=np.int64)
    queue = np.zeros(n, np.int64)
    queue[: len(sim._queue)] = sim._queue
    close = np.zeros((n, n), dtype=np.bool_)
    for i, j in sim._contact:
        close[i, j] = True
    codes = _MODE_CODES
    disruptions = sim._disruptions
    revealed = sim._revealed
    p = np.array([sim.substep, sim._boundary_done, sim._speed, config.load_steps, config.unload_steps,
                  config.max_steps, rules.hold_steps, rules.holders == "all", codes[rules.handling_contacts],
                  codes[rules.parked_contacts], rules.event_unit == "amr", sim._width, sim.traffic,
                  sim.contacts, sim.num_delivered, sim._num_unassigned, len(sim._queue), 0, 0, 0, 0,
                  revealed, sim._total, sim._pool, -1 if config.horizon is None else config.horizon,
                  -1 if config.max_visible is None else config.max_visible, 0, sim._next_incident,
                  len(disruptions), config.on_breakdown == "release", table.dense,
                  sim.state.count(AmrState.BROKEN)], dtype=np.int64)
    lost = disruptions.lost_steps(config.warmup, config.horizon) if config.lifelong and len(disruptions) else 0
    # The T_* rows, in their order.
    per_task = np.array([sim.tasks.pickup_cells, sim.tasks.dropoff_cells, sim.delivery_time, sim.dispatch_time,
                         sim.release], dtype=np.int64).reshape(kernel.TASK_ROWS, len(sim.tasks))
    return KernelState(kernel, p, float(sim._radius2), a, routes, queue, close, sim.assigned.copy(), per_task,
                       _incident_rows(disruptions), table, config, lost)


def load_kernel_state(sim, state: KernelState) -> None:
    """Write a kernel state into ``sim`` (made by :func:`kernel_state` of ``sim``, or of a copy of it).

    The arrays are copied, so the kernel state may run on afterwards.
    """
    k, a, p, routes, n = state.kernel, state.a, state.p, state.routes, sim._n
    (sim._cells, states, sim.task_of, sim.route_idx, sim.handling_until, sim.hold_until, sim.parked_at,
     sim._moved, sim._held_steps, lengths, new_route, sim._idle_before, sim.broken_until, resume) = a.tolist()
    sim.state = [_STATES[s] for s in states]
    sim._resume = [_STATES[s] for s in resume]
    width = sim._width
    for i in range(n):
        if new_route[i]:
            cells = frozen(routes[i, : lengths[i]].copy())
            rows, cols = divmod(cells, width)
            sim.route[i], sim._rows[i], sim._cols[i] = cells, rows.tolist(), cols.tolist()
            sim._route_rc[i] = None
    sim.assigned, sim.delivery_time = state.assigned.copy(), state.delivery.copy()
    sim.dispatch_time, sim.release = state.dispatch.copy(), state.release.copy()
    rows_i, cols_j = np.nonzero(state.close)
    sim._contact = set(zip(rows_i.tolist(), cols_j.tolist()))
    sim.events.extend(state.events)
    (sim.substep, sim._boundary_done, sim.traffic, sim.contacts, sim.num_delivered, sim._num_unassigned,
     queue_len, truncated, done, sim._revealed, sim._next_incident) = (int(p[s]) for s in (
        k.P_SUBSTEP, k.P_BOUNDARY_DONE, k.P_TRAFFIC, k.P_CONTACTS, k.P_DELIVERED, k.P_UNASSIGNED, k.P_QUEUE_LEN,
        k.P_TRUNCATED, k.P_DONE, k.P_REVEALED, k.P_NEXT_INCIDENT))
    sim.truncated, sim.done = bool(truncated), bool(done)
    sim._queue = state.queue[:queue_len].tolist()
    sim._request = PENDING if p[k.P_STATUS] == k.STATUS_REQUEST else None


def simulation_at(template, state: KernelState):
    """A new simulation in the state ``state`` holds: a copy of ``template`` (the simulation the kernel state was
    taken from, unchanged since) with the state written in; ``template`` is not changed."""
    sim = template._copy()  # not a fork: no look-ahead is counted for building a snapshot
    load_kernel_state(sim, state)
    return sim


__all__ = ["JIT_VARIABLE", "KernelState", "compiled_kernel", "jit_enabled", "kernel_state", "load_kernel_state",
           "simulation_at"]
