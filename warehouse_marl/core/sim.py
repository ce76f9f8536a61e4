"""The discrete-time warehouse simulation (the paper's DES, made exact).

One replication: at t = 0, ``num_tasks`` tasks are released (each a retrieval,
shelf to dock, or a storage, dock to shelf); AMRs start on distinct random floor
cells. An idle AMR asks for a dispatch, travels to the task's pickup, loads,
carries it to the drop-off, unloads and asks again; with no task left it parks.

Time. Integer times t = 0, 1, ... are step boundaries; step t runs from t to
t + 1 and has ``speed_cells`` motion sub-steps, in each of which every moving
AMR advances one cell (1 ft) and contacts are checked (:class:`TrafficRules`).
At a boundary, in this order: AMRs that reached their goal during the last step
start loading or unloading; handling that ends now completes (a load starts the
trip to the drop-off, an unload delivers the task); idle AMRs ask for a dispatch
in AMR order, each seeing the earlier choices. So an AMR that reaches a pickup
during step t - 1 loads during steps t .. t + 14 and leaves in step t + 15; a
task's delivery time is the boundary at which its unload ends. AMR states
change only at boundaries: an AMR that reached its goal mid-step counts as
travelling until the next boundary.

Speed. Between boundaries the simulation does not loop over sub-steps: it
jumps to the next scheduled change (an arrival, the end of a load, unload or
hold), or to the first new contact before it, found without stepping: pairs of
AMRs that cannot come within the radius over the span are ruled out from where
they are and how far they move (:meth:`Simulation._scan`), and for the rest the
sub-steps at which their closeness cannot change are skipped. Per-AMR state is
plain Python lists (a handful of AMRs: scalars beat numpy's call overhead).
``tests/reference/sim.py`` is the plain sub-step loop; tests check that both
give identical results, event for event.
"""

from __future__ import annotations

import enum
import math
import os
import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.routing import RouteTable

_ROUTE_TABLES: dict[str, RouteTable] = {}


def _frozen(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only (it must own its data or be a view of a read-only array)."""
    array.setflags(write=False)
    return array


def _frozen_tasks(tasks: TaskSet) -> TaskSet:
    """Read-only copies of a task set's arrays."""
    return TaskSet(*(_frozen(np.array(a)) for a in (tasks.ids, tasks.kinds, tasks.pickup_cells,
                                                     tasks.dropoff_cells, tasks.pickups, tasks.dropoffs)))


def route_table(wmap: WarehouseMap) -> RouteTable:
    """The process-wide cached :class:`RouteTable` of a map (keyed by its sha256)."""
    table = _ROUTE_TABLES.get(wmap.sha256)
    if table is None:
        table = _ROUTE_TABLES[wmap.sha256] = RouteTable(wmap)
    return table


class AmrState(enum.IntEnum):
    """What an AMR is doing. A traffic hold is separate (``held``)."""

    IDLE = 0  # asking for a dispatch (only at a boundary)
    TO_PICKUP = 1
    LOADING = 2
    CARRYING = 3
    UNLOADING = 4
    PARKED = 5  # no unassigned task was left when it asked


class TaskKind(enum.IntEnum):
    RETRIEVAL = 0  # shelf -> dock
    STORAGE = 1  # dock -> shelf


_STATES = tuple(AmrState)  # by value
_TRAVELLING = (AmrState.TO_PICKUP, AmrState.CARRYING)
_HANDLING = (AmrState.LOADING, AmrState.UNLOADING)


_EMPTY_ROUTE = _frozen(np.empty(0, np.int64))

_SWEEP_FROM = 12  # fleets larger than this find the pairs that can meet by a sweep, not by testing all pairs

_PENDING = object()  # a request is pending but not built yet (built when read: run_std never reads it)

_forks_made = 0  # this process's forks, for the harness's look-ahead count (fork_count)

_MODE_CODES = {"hold": 0, "count": 1, "ignore": 2}  # contact modes as the compiled kernel codes them
_kernel: object = None  # the compiled kernel module once imported; False where numba is missing


def jit_enabled() -> bool:
    """Whether the compiled path may run: unless the environment variable ``WAREHOUSE_MARL_JIT`` is ``0``.

    Read at every call (so a test or a user can switch it at run time). The compiled path also needs numba
    (:func:`compiled_kernel`); without it the pure-Python path runs, with the same results.
    """
    return os.environ.get("WAREHOUSE_MARL_JIT", "1").strip() != "0"


def compiled_kernel():
    """The compiled :meth:`Simulation.run_std` kernel module (:mod:`warehouse_marl.core.std_kernel`), or ``None``.

    ``None`` if :func:`jit_enabled` is false or numba cannot be imported. The module (and numba) is imported
    on the first call only, so importing the core never imports numba; its first run compiles the kernel, or
    loads it from numba's on-disk cache. Where the cache is cold (a new install), a ``UserWarning`` says so
    before the wait (``std_kernel.COMPILE_NOTICE``).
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
            warnings.warn(module.COMPILE_NOTICE, UserWarning, stacklevel=2)
        _kernel = module
    return _kernel or None


def fork_count() -> int:
    """Forks (``Simulation.fork`` and ``DispatchRequest.fork``) made in this process so far.

    The evaluation harness reads it around each ``policy(request)`` call to
    record how much look-ahead a policy uses (``lookahead``: forks per decision).
    """
    return _forks_made


def count_fork() -> None:
    """Count one fork in :func:`fork_count`: for look-ahead that copies a simulation's state by other means
    (:class:`~warehouse_marl.core.compiled.StdContinuations`)."""
    global _forks_made
    _forks_made += 1


class InvalidDecision(ValueError):
    """A policy returned something that is not a valid dispatch decision."""


@dataclass(frozen=True)
class Decision:
    """A dispatch choice: a task id and, optionally, waypoints to the pickup.

    Attributes:
        task: Id of an unassigned task.
        waypoints: ``(row, col)`` cells visited in order on the way to the
            pickup. Consecutive 4-neighbours are stepped directly; other legs
            take the shortest route. ``None``: the shortest route.
    """

    task: int
    waypoints: Sequence[tuple[int, int]] | None = None


@dataclass(frozen=True)
class TaskSet:
    """Tasks as arrays (structure of arrays), sorted by id."""

    ids: np.ndarray  # (M,) int32
    kinds: np.ndarray  # (M,) int8 TaskKind
    pickup_cells: np.ndarray  # (M,) int32 flat cells
    dropoff_cells: np.ndarray  # (M,) int32 flat cells
    pickups: np.ndarray  # (M, 2) int32 (row, col)
    dropoffs: np.ndarray  # (M, 2) int32 (row, col)

    def __len__(self) -> int:
        return len(self.ids)


@dataclass(frozen=True)
class DispatchRequest:
    """Everything a policy sees when an AMR asks for a task.

    A request from :class:`Simulation` is a complete, read-only snapshot of the
    replication at that boundary: :meth:`fork` rebuilds from it alone a
    simulation whose future is identical to the live one's, so a policy can
    look ahead (even in a process that holds no simulator). Every array is
    ``writeable=False``; writing into one raises ``ValueError``.

    Attributes:
        time: The boundary time of the request.
        amr: Index of the requesting AMR.
        positions: ``(num_amrs, 2) int32`` every AMR's ``(row, col)``.
        cells: ``(num_amrs,) int32`` the same as flat cells.
        states: ``(num_amrs,) int8`` :class:`AmrState` values.
        held: ``(num_amrs,) bool`` whether each AMR is in a traffic hold.
        routes: per AMR, the ``(L, 2) int32`` cells of its remaining route.
        tasks: The unassigned tasks (at least one).
        map: The map.
        route_table: Distances and shortest routes on the map.
        config: The replication's rules and fleet.
        seed: The replication seed (its policy stream seeds a fork's ``run``).
        hold_until: ``(num_amrs,) int64`` boundary at which each AMR's traffic
            hold ends (held while ``hold_until > time``).
        handling_until: ``(num_amrs,) int64`` boundary at which a loading or
            unloading AMR finishes (meaningful in those states only).
        task_of: ``(num_amrs,) int32`` the task each AMR carries out, -1 if none.
        parked_at: ``(num_amrs,) int64`` boundary at which each AMR parked, -1 if not parked.
        amr_distance: ``(num_amrs,) int64`` ft moved so far per AMR.
        amr_hold_steps: ``(num_amrs,) int64`` hold steps so far per AMR.
        all_tasks: Every task of the replication, by id.
        assigned: ``(num_tasks,) int32`` the AMR each task went to, -1 if unassigned.
        delivery_times: ``(num_tasks,) int64`` delivery time per task, -1 if not delivered yet.
        in_contact: ``(num_pairs,) bool`` pairs in contact now, in the order of
            ``np.triu_indices(num_amrs, 1)`` (a pair in contact is not counted again until it separates).
        queue: The AMRs asking at this boundary, in the order they are served (``queue[0] == amr``).
        traffic: Traffic events so far (in ``TrafficRules.event_unit``).
        contacts: Pair contacts so far.
    """

    time: int
    amr: int
    positions: np.ndarray
    cells: np.ndarray
    states: np.ndarray
    held: np.ndarray
    routes: tuple[np.ndarray, ...]
    tasks: TaskSet
    map: WarehouseMap
    route_table: RouteTable
    config: SimConfig | None = None
    seed: int = 0
    hold_until: np.ndarray | None = None
    handling_until: np.ndarray | None = None
    task_of: np.ndarray | None = None
    parked_at: np.ndarray | None = None
    amr_distance: np.ndarray | None = None
    amr_hold_steps: np.ndarray | None = None
    all_tasks: TaskSet | None = None
    assigned: np.ndarray | None = None
    delivery_times: np.ndarray | None = None
    in_contact: np.ndarray | None = None
    queue: tuple[int, ...] = ()
    traffic: int = 0
    contacts: int = 0

    def distances_to_pickups(self) -> np.ndarray:
        """``(M,) int32`` grid steps from the requesting AMR to each task's pickup."""
        return self.route_table.distances(self.tasks.pickup_cells, int(self.cells[self.amr]))

    def fork(self) -> Simulation:
        """A new simulation positioned at this request, built from the request alone.

        Its future under any deterministic policy equals the live
        simulation's (the same metrics, and the same events from here on; the
        fork's :attr:`Simulation.events` starts empty). Dispatch a choice for
        its pending :attr:`Simulation.request` (this request) to go on.

        Raises:
            ValueError: The request does not carry the full state (one built by hand).
        """
        return Simulation._from_request(self)


def std_task(request: DispatchRequest) -> int:
    """STD, the paper's baseline rule: the unassigned task whose pickup is the fewest grid steps away.

    Distance is the shortest 4-connected route from the requesting AMR's cell to each pickup; ties go to the
    lowest task id. The one definition of the rule: the ``"std"`` policy and the look-ahead dispatchers'
    fallback call it; :meth:`Simulation.std_choice` is its request-free fast path (tested equal), which the
    envs' answer to an invalid action uses (and ``std_kernel.std_choice``, the compiled one).
    """
    return int(request.tasks.ids[np.argmin(request.distances_to_pickups())])


@dataclass(frozen=True)
class Metrics:
    """The outcome of a replication.

    Attributes:
        makespan: Time the last task was delivered (the cap if truncated).
        mft: Mean flow time: mean over delivered tasks of delivery minus release time.
        distance: Total ft moved by all AMRs.
        traffic: Traffic events counted (in ``TrafficRules.event_unit``).
        contacts: Pair contacts counted (equals ``traffic`` when the unit is ``"pair"``).
        truncated: Whether the replication hit ``max_steps`` before finishing.
        delivered: Tasks delivered.
        amr_distance: ``(num_amrs,)`` ft moved per AMR.
        amr_hold_steps: ``(num_amrs,)`` time steps each AMR spent in traffic holds.
        amr_idle_steps: ``(num_amrs,)`` time steps each AMR spent parked before the end.
        delivery_times: ``(num_tasks,)`` delivery time per task, -1 if not delivered.
    """

    makespan: int
    mft: float
    distance: int
    traffic: int
    contacts: int
    truncated: bool
    delivered: int
    amr_distance: np.ndarray
    amr_hold_steps: np.ndarray
    amr_idle_steps: np.ndarray
    delivery_times: np.ndarray

    def summary(self) -> dict[str, int | float]:
        """The paper's four measures as plain numbers (``mft`` is NaN if nothing was delivered)."""
        return {
            "traffic": int(self.traffic),
            "distance": int(self.distance),
            "makespan": int(self.makespan),
            "mft": float(self.mft),
        }


def replication_metrics(delivery_time: np.ndarray, num_delivered: int, time: int, moved, held_steps, parked_at,
                        traffic: int, contacts: int, truncated: bool) -> Metrics:
    """:class:`Metrics` from a replication's state now (``moved``, ``held_steps``, ``parked_at``: per AMR)."""
    delivered = delivery_time[delivery_time >= 0]
    makespan = int(delivered.max()) if num_delivered == len(delivery_time) else time
    idle = np.array([max(makespan - p, 0) if p >= 0 else 0 for p in parked_at], np.int64)
    return Metrics(
        makespan=makespan,
        mft=float(delivered.mean()) if len(delivered) else float("nan"),
        distance=int(sum(moved)),
        traffic=int(traffic),
        contacts=int(contacts),
        truncated=bool(truncated),
        delivered=int(num_delivered),
        amr_distance=np.array(moved, dtype=np.int64),
        amr_hold_steps=np.array(held_steps, dtype=np.int64),
        amr_idle_steps=idle,
        delivery_times=delivery_time.copy(),
    )


def generate_tasks(wmap: WarehouseMap, config: SimConfig, rng: np.random.Generator) -> TaskSet:
    """Draw the tasks of a replication: kind, then shelf and dock location, uniformly."""
    n = config.num_tasks
    kinds = (rng.random(n) >= config.retrieval_prob).astype(np.int8)  # 0 retrieval, 1 storage
    shelves = wmap.shelf_cells[rng.integers(len(wmap.shelf_cells), size=n)]
    docks = wmap.dock_cells[rng.integers(len(wmap.dock_cells), size=n)]
    pickups = np.where(kinds == TaskKind.RETRIEVAL, shelves, docks).astype(np.int32)
    dropoffs = np.where(kinds == TaskKind.RETRIEVAL, docks, shelves).astype(np.int32)
    arrays = (np.arange(n, dtype=np.int32), kinds, pickups, dropoffs, wmap.rc(pickups), wmap.rc(dropoffs))
    return TaskSet(*(_frozen(a) for a in arrays))


def draw_starts(wmap: WarehouseMap, num_amrs: int, rng: np.random.Generator) -> np.ndarray:
    """Distinct random start cells among the map's floor cells."""
    if num_amrs > len(wmap.start_cells):
        raise ValueError(f"map {wmap.name!r} has {len(wmap.start_cells)} start cells, fewer than {num_amrs} AMRs")
    return rng.choice(wmap.start_cells, size=num_amrs, replace=False).astype(np.int64)


def replication_streams(seed: int) -> tuple[np.random.SeedSequence, ...]:
    """The child seed streams of a replication: ``(tasks, starts, policy)``.

    New random features get new children appended, so existing seeds keep their
    tasks and starts.
    """
    return tuple(np.random.SeedSequence(seed).spawn(3))


class KernelState:
    """A simulation's state as the compiled kernel's arrays (:mod:`warehouse_marl.core.std_kernel`), and its runs.

    Made by ``Simulation._kernel_state``; :meth:`run` advances it in place, and ``Simulation._load_kernel_state``
    writes it back into a simulation. ``events`` collects the counted contacts of every run, as
    :attr:`Simulation.events` holds them.
    """

    __slots__ = ("kernel", "p", "a", "routes", "queue", "close", "assigned", "delivery", "events", "_args")

    def __init__(self, kernel, p, radius2, a, routes, queue, close, assigned, delivery, tasks: TaskSet,
                 table: RouteTable):
        self.kernel, self.p, self.a, self.routes = kernel, p, a, routes
        self.queue, self.close, self.assigned, self.delivery = queue, close, assigned, delivery
        self.events: list[tuple[int, int, int, str]] = []
        self._args = (p, radius2, a, routes, queue, close, assigned, delivery, tasks.pickup_cells,
                      tasks.dropoff_cells, table.target_index, table.packed_directions(), table.target_dist)

    def __getstate__(self) -> dict:
        """Pickle without the kernel module (a module does not pickle); :meth:`__setstate__` imports it again."""
        return {name: getattr(self, name) for name in self.__slots__ if name != "kernel"}

    def __setstate__(self, state: dict) -> None:
        for name, value in state.items():
            setattr(self, name, value)
        self.kernel = compiled_kernel()
        if self.kernel is None:
            raise RuntimeError("this KernelState was pickled with the compiled path; here numba is missing or "
                               "WAREHOUSE_MARL_JIT=0")

    @property
    def status(self) -> int:
        """How the last run ended: the kernel's ``STATUS_*``."""
        return int(self.p[self.kernel.P_STATUS])

    def copy(self) -> KernelState:
        """An independent copy: the mutable arrays copied, the read-only ones (tasks, route table) shared, no events."""
        twin = object.__new__(KernelState)
        twin.kernel, twin.events = self.kernel, []
        for name in ("p", "a", "routes", "queue", "close", "assigned", "delivery"):
            setattr(twin, name, getattr(self, name).copy())
        twin._args = (twin.p, self._args[1], twin.a, twin.routes, twin.queue, twin.close, twin.assigned,
                      twin.delivery, *self._args[8:])
        return twin

    def metrics(self) -> Metrics:
        """The replication's metrics from the arrays (final once the kernel's run ended)."""
        k, p, a = self.kernel, self.p, self.a
        return replication_metrics(self.delivery, int(p[k.P_DELIVERED]), int(p[k.P_SUBSTEP] // p[k.P_SPEED]),
                                   a[k.MOVED].tolist(), a[k.HELD].tolist(), a[k.PARKED].tolist(), p[k.P_TRAFFIC],
                                   p[k.P_CONTACTS], p[k.P_TRUNCATED])

    def run(self, task: int, stop: bool = False) -> None:
        """Dispatch ``task`` to the pending request (-1: none), then run to the end, or to the next request (``stop``)."""
        k = self.kernel
        self.p[k.P_STOP] = stop
        events, num = k.run(*self._args, task)
        if num:
            modes = k.MODES
            self.events.extend([(u, i, j, modes[c]) for u, i, j, c in events[:num].tolist()])


class Simulation:
    """One replication, advanced from dispatch request to dispatch request.

    Example::

        sim = Simulation(wmap, SimConfig(num_amrs=4), seed=7)
        while sim.request is not None:
            sim.dispatch(policy(sim.request))
        print(sim.metrics().summary())

    Args:
        wmap: The map.
        config: The rules and fleet.
        seed: The replication seed; tasks and starts are a pure function of it.
        tasks: Override the generated tasks (tests, custom studies).
        starts: Override the start cells (flat), one per AMR.
    """

    def __init__(
        self,
        wmap: WarehouseMap,
        config: SimConfig,
        seed: int = 0,
        *,
        tasks: TaskSet | None = None,
        starts: Sequence[int] | None = None,
    ):
        self.map = wmap
        self.config = config
        self.seed = seed
        self.route_table = route_table(wmap)
        task_ss, start_ss, self.policy_seed = replication_streams(seed)
        self.tasks = _frozen_tasks(tasks) if tasks is not None else generate_tasks(wmap, config, np.random.default_rng(task_ss))
        n = config.num_amrs
        if starts is None:
            starts = draw_starts(wmap, n, np.random.default_rng(start_ss))
        starts = np.asarray(starts, dtype=np.int64)
        if starts.shape != (n,) or not wmap.passable[starts].all():
            raise ValueError(f"starts must be {n} passable cells, got {starts.tolist()}")
        self._n = n
        self._width = wmap.shape[1]
        self._speed = config.speed_cells
        self._radius = float(config.traffic.radius_ft)
        self._radius2 = config.traffic.radius_ft**2
        self._pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        self._can_ignore = "ignore" in (config.traffic.handling_contacts, config.traffic.parked_contacts)
        # Per-AMR state: short Python lists (scalar logic on a handful of AMRs beats numpy's call overhead).
        self._cells = starts.tolist()  # flat cell per AMR (``pos`` is the array view of it)
        self.state = [AmrState.IDLE] * n
        self.task_of = [-1] * n
        self.route: list[np.ndarray] = [_EMPTY_ROUTE] * n  # route cells (read-only, shared by forks)
        self._rows: list[list[int]] = [[]] * n  # the route's rows and cols as lists (shared by forks, never written)
        self._cols: list[list[int]] = [[]] * n
        self._route_rc: list[np.ndarray | None] = [None] * n  # (L, 2) int32 (row, col) of a route, made on demand
        self.route_idx = [0] * n  # cells of route already travelled
        self.handling_until = [0] * n
        self.hold_until = [0] * n
        self.parked_at = [-1] * n
        self._moved = [0] * n  # ft moved per AMR
        self._held_steps = [0] * n  # hold steps per AMR
        # Tasks.
        m = len(self.tasks)
        self.assigned = np.full(m, -1, np.int32)  # AMR per task
        self.delivery_time = np.full(m, -1, np.int64)
        self.num_delivered = 0
        self._num_unassigned = m
        self._task_rows: np.ndarray | None = None  # the tasks as one int32 table, for requests (made on demand)
        self._pickup_rows: np.ndarray | None = None  # each task's pickup row of the dense table (made on demand)
        # Contacts: the pairs (i < j) closer than the radius now; start contacts are not events.
        rows, cols = (v.tolist() for v in divmod(starts, self._width))
        self._contact = {(i, j) for i in range(n) for j in range(i + 1, n)
                         if (rows[i] - rows[j]) ** 2 + (cols[i] - cols[j]) ** 2 < self._radius2}
        self.events: list[tuple[int, int, int, str]] = []  # (sub-step, amr_i, amr_j, mode) of each new contact
        self.traffic = 0  # traffic events, in TrafficRules.event_unit
        self.contacts = 0  # counted pair contacts
        self.substep = 0  # global sub-step counter; boundary t is substep t * speed
        self._boundary_done = -1
        self._queue: list[int] = []
        self.done = False
        self.truncated = False
        self._request: DispatchRequest | object | None = None  # None, _PENDING or the built request
        self._advance(None)

    # Mutable state that a fork copies; everything else (map, route table, config, tasks, the
    # route arrays, the pending request) is read-only and shared.
    _COPIED_LISTS = ("state", "task_of", "route", "_rows", "_cols", "_route_rc", "route_idx", "handling_until",
                     "hold_until", "parked_at", "_moved", "_held_steps", "events", "_queue", "_cells")
    _COPIED_ARRAYS = ("assigned", "delivery_time")

    def fork(self) -> Simulation:
        """An independent copy of this simulation, positioned where it is now.

        The map, route table, config, tasks and route arrays are shared (all
        read-only); every mutable field is copied, so dispatching in the fork
        leaves this simulation untouched and vice versa. Under the same
        deterministic policy both have identical futures.
        """
        count_fork()
        return self._copy()

    def _copy(self) -> Simulation:
        """:meth:`fork` without counting it (:func:`fork_count` counts the policies' look-ahead)."""
        twin = object.__new__(Simulation)
        twin.__dict__.update(self.__dict__)
        for name in self._COPIED_LISTS:
            setattr(twin, name, list(getattr(self, name)))
        for name in self._COPIED_ARRAYS:
            setattr(twin, name, getattr(self, name).copy())
        twin._contact = set(self._contact)
        return twin

    @classmethod
    def _from_request(cls, request: DispatchRequest) -> Simulation:
        """The simulation a complete :class:`DispatchRequest` describes (:meth:`DispatchRequest.fork`)."""
        if request.config is None or request.all_tasks is None or request.in_contact is None:
            raise ValueError("this DispatchRequest does not carry the simulation state (not made by Simulation)")
        count_fork()
        sim = object.__new__(cls)
        wmap, config, n = request.map, request.config, len(request.cells)
        sim.map, sim.config, sim.seed = wmap, config, request.seed
        sim.route_table = request.route_table
        sim.policy_seed = replication_streams(request.seed)[2]
        sim.tasks = request.all_tasks
        sim._n, sim._width = n, wmap.shape[1]
        sim._speed = config.speed_cells
        sim._radius = float(config.traffic.radius_ft)
        sim._radius2 = config.traffic.radius_ft**2
        sim._pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        sim._can_ignore = "ignore" in (config.traffic.handling_contacts, config.traffic.parked_contacts)
        sim._cells = request.cells.tolist()
        sim.state = [AmrState(int(s)) for s in request.states]
        sim.task_of = request.task_of.tolist()
        width = sim._width
        sim.route = [_frozen(r[:, 0].astype(np.int64) * width + r[:, 1]) for r in request.routes]
        sim._rows = [r[:, 0].tolist() for r in request.routes]
        sim._cols = [r[:, 1].tolist() for r in request.routes]
        sim._route_rc = list(request.routes)
        sim.route_idx = [0] * n
        sim.handling_until = request.handling_until.tolist()
        sim.hold_until = request.hold_until.tolist()
        sim.parked_at = request.parked_at.tolist()
        sim._moved = request.amr_distance.tolist()
        sim._held_steps = request.amr_hold_steps.tolist()
        sim.assigned = request.assigned.copy()
        sim.delivery_time = request.delivery_times.copy()
        sim.num_delivered = int((sim.delivery_time >= 0).sum())
        sim._num_unassigned = int((sim.assigned < 0).sum())
        sim._task_rows = sim._pickup_rows = None
        pairs_i, pairs_j = np.triu_indices(n, 1)
        sim._contact = set(zip(pairs_i[request.in_contact].tolist(), pairs_j[request.in_contact].tolist()))
        sim.events = []
        sim.traffic, sim.contacts = int(request.traffic), int(request.contacts)
        sim.substep = int(request.time) * sim._speed
        sim._boundary_done = int(request.time)
        sim._queue = list(request.queue)
        sim.done = sim.truncated = False
        sim._request = request
        return sim

    # ----------------------------------------------------------------- public API
    def run(self, policy) -> Metrics:
        """Dispatch every request with ``policy`` until the end; return the metrics.

        ``policy.reset(rng)``, if the policy has it, is called first with a
        generator from this replication's policy stream.
        """
        reset = getattr(policy, "reset", None)
        if callable(reset):
            reset(np.random.default_rng(self.policy_seed))
        self.advance()  # resumes a simulation paused with ``until``
        while self.request is not None:
            self.dispatch(policy(self.request))
        return self.metrics()

    def run_std(self) -> Metrics:
        """Dispatch every remaining request by STD until the end; the metrics.

        The same choices as ``run(ShortestTravelDistance())`` (tested), made from
        the simulation's own arrays without building a :class:`DispatchRequest`
        per decision: the fast path of look-ahead dispatchers whose base policy is STD.

        Which path runs: the compiled kernel (:mod:`warehouse_marl.core.std_kernel`, numba) where numba is
        installed, the compiled path is on (:func:`jit_enabled`: not ``WAREHOUSE_MARL_JIT=0``) and the route
        table is dense (the paper's maps); otherwise, or if a goal is outside the dense table or unreachable,
        the pure-Python loop. Both give identical metrics, events and final state (tested).
        """
        if not self.done and self.route_table.dense:
            kernel = compiled_kernel()
            if kernel is not None and self._run_std_compiled(kernel):
                return self.metrics()
        self._advance(None)
        while self._request is not None:
            self._dispatch(self.std_choice(), None)
        return self.metrics()

    def _run_std_compiled(self, kernel) -> bool:
        """:meth:`run_std` by the compiled kernel; False (and nothing changed) where it falls back to Python."""
        state = self._kernel_state(kernel)
        state.run(-1)
        if state.status != kernel.STATUS_DONE:
            return False
        self._load_kernel_state(state)
        return True

    def _kernel_state(self, kernel) -> KernelState:
        """This simulation's state as the compiled kernel's arrays (copies: running them changes nothing here)."""
        n, table, rules, config = self._n, self.route_table, self.config.traffic, self.config
        lengths = [len(r) for r in self._rows]
        capacity = max(table.max_target_distance, *lengths, 1)
        routes = np.empty((n, capacity), np.int64)
        for i in range(n):
            if lengths[i]:
                routes[i, : lengths[i]] = self.route[i]
        a = np.array([self._cells, self.state, self.task_of, self.route_idx, self.handling_until, self.hold_until,
                      self.parked_at, self._moved, self._held_steps, lengths, [0] * n], dtype=np.int64)
        queue = np.zeros(n, np.int64)
        queue[: len(self._queue)] = self._queue
        close = np.zeros((n, n), dtype=np.bool_)
        for i, j in self._contact:
            close[i, j] = True
        codes = _MODE_CODES
        p = np.array([self.substep, self._boundary_done, self._speed, config.load_steps, config.unload_steps,
                      config.max_steps, rules.hold_steps, rules.holders == "all", codes[rules.handling_contacts],
                      codes[rules.parked_contacts], rules.event_unit == "amr", self._width, self.traffic,
                      self.contacts, self.num_delivered, self._num_unassigned, len(self._queue), 0, 0, 0, 0],
                     dtype=np.int64)
        return KernelState(kernel, p, float(self._radius2), a, routes, queue, close, self.assigned.copy(),
                           self.delivery_time.copy(), self.tasks, table)

    def _load_kernel_state(self, state: KernelState) -> None:
        """Take the end state of a kernel run on :meth:`_kernel_state`'s arrays (this simulation's, unchanged since).

        The arrays are copied, so the kernel state may run on afterwards.
        """
        k, a, p, routes, n = state.kernel, state.a, state.p, state.routes, self._n
        (self._cells, states, self.task_of, self.route_idx, self.handling_until, self.hold_until, self.parked_at,
         self._moved, self._held_steps, lengths, new_route) = a.tolist()
        self.state = [_STATES[s] for s in states]
        width = self._width
        for i in range(n):
            if new_route[i]:
                cells = _frozen(routes[i, : lengths[i]].copy())
                rows, cols = divmod(cells, width)
                self.route[i], self._rows[i], self._cols[i] = cells, rows.tolist(), cols.tolist()
                self._route_rc[i] = None
        self.assigned, self.delivery_time = state.assigned.copy(), state.delivery.copy()
        rows_i, cols_j = np.nonzero(state.close)
        self._contact = set(zip(rows_i.tolist(), cols_j.tolist()))
        self.events.extend(state.events)
        (self.substep, self._boundary_done, self.traffic, self.contacts, self.num_delivered, self._num_unassigned,
         queue_len, truncated, done) = (int(p[s]) for s in (k.P_SUBSTEP, k.P_BOUNDARY_DONE, k.P_TRAFFIC,
                                                             k.P_CONTACTS, k.P_DELIVERED, k.P_UNASSIGNED,
                                                             k.P_QUEUE_LEN, k.P_TRUNCATED, k.P_DONE))
        self.truncated, self.done = bool(truncated), bool(done)
        self._queue = state.queue[:queue_len].tolist()
        self._request = _PENDING if p[k.P_STATUS] == k.STATUS_REQUEST else None

    def std_choice(self) -> int:
        """STD's task for the pending request: the nearest pickup by grid steps, ties to the lowest id."""
        ids = np.flatnonzero(self.assigned < 0)
        table = self.route_table
        rows = self._pickup_rows
        if rows is None and table.dense:
            rows = self._pickup_rows = table.target_index[self.tasks.pickup_cells]
        if rows is not None and rows.min() >= 0:  # one gather from the dense table (every pickup is a target in it)
            dist = table.target_dist[rows[ids], self._cells[self._queue[0]]]
        else:  # a sparse table, or a custom task's pickup off the shelf and dock cells
            dist = table.distances(self.tasks.pickup_cells[ids], self._cells[self._queue[0]])
        return int(ids[dist.argmin()])

    @property
    def time(self) -> int:
        """The current boundary time, or the step in progress."""
        return self.substep // self._speed

    @property
    def request(self) -> DispatchRequest | None:
        """The pending dispatch request, or ``None`` (running, or done). Built on first read."""
        request = self._request
        if request is _PENDING:
            request = self._request = self._make_request(self.time)
        return request

    @property
    def queue(self) -> tuple[int, ...]:
        """The AMRs asking now, in the order they are served (``()`` unless a request is pending)."""
        return () if self._request is None else tuple(self._queue)

    @property
    def requesting_amr(self) -> int | None:
        """The AMR of the pending request (without building it), or ``None``."""
        return None if self._request is None else self._queue[0]

    @property
    def cells(self) -> np.ndarray:
        """``(num_amrs,) int64`` every AMR's flat cell now (a new array; ``request.cells`` at a request)."""
        return np.array(self._cells, dtype=np.int64)

    @property
    def pos(self) -> np.ndarray:
        """Deprecated alias of :attr:`cells` (flat cells, unlike ``request.positions``); kept for one release."""
        warnings.warn("Simulation.pos is deprecated: use Simulation.cells", DeprecationWarning, stacklevel=2)
        return self.cells

    @property
    def routes(self) -> RouteTable:
        """Deprecated alias of :attr:`route_table` (``request.routes`` is each AMR's remaining route); one release."""
        warnings.warn("Simulation.routes is deprecated: use Simulation.route_table", DeprecationWarning, stacklevel=2)
        return self.route_table

    @property
    def amr_distance(self) -> np.ndarray:
        """``(num_amrs,) int64`` ft moved so far per AMR (a new array)."""
        return np.array(self._moved, dtype=np.int64)

    @property
    def amr_hold(self) -> np.ndarray:
        """``(num_amrs,) int64`` traffic-hold steps so far per AMR (a new array)."""
        return np.array(self._held_steps, dtype=np.int64)

    @property
    def in_contact(self) -> np.ndarray:
        """``(num_pairs,) bool`` pairs closer than the radius now, in ``np.triu_indices(num_amrs, 1)`` order."""
        n = self._n
        close = np.zeros(n * (n - 1) // 2, dtype=bool)
        for i, j in self._contact:
            close[i * (2 * n - i - 1) // 2 + j - i - 1] = True
        return close

    def dispatch(self, decision: int | Decision, *, until: int | None = None) -> DispatchRequest | None:
        """Apply the policy's choice for :attr:`request` and advance to the next request.

        Args:
            decision: A task id or a :class:`Decision`.
            until: Stop early at this boundary time (for frame-by-frame use).

        Raises:
            InvalidDecision: The choice is not an unassigned task id, or its
                waypoints are not passable ``(row, col)`` cells reachable in
                order. Nothing changes.
        """
        self._dispatch(decision, until)
        return self.request

    def _dispatch(self, decision: int | Decision, until: int | None) -> None:
        if self._request is None:
            raise RuntimeError("no dispatch request is pending")
        task, waypoints = self._validate(decision)
        amr = self._queue[0]
        pickup = int(self.tasks.pickup_cells[task])
        if waypoints:
            try:
                path = self.route_table.path_of(self.route_table.route_via(self._cells[amr], waypoints, pickup))
            except ValueError as exc:  # a waypoint in a pocket the AMR cannot reach
                raise InvalidDecision(f"t={self.time}, amr_{amr}: waypoints {decision.waypoints!r}: {exc}") from None
        else:
            path = self.route_table.path(self._cells[amr], pickup)
        # Valid: only now change state.
        self._queue.pop(0)
        t = self.time
        self.assigned[task] = amr
        self._num_unassigned -= 1
        self.task_of[amr] = task
        self._set_route(amr, AmrState.TO_PICKUP, path)
        if not len(path[0]):
            self._start_handling(amr, t)
        self._request = None
        self._advance(until)

    def advance(self, until: int | None = None) -> DispatchRequest | None:
        """Run until the next dispatch request, the end, or boundary ``until``."""
        self._advance(until)
        return self.request

    def _advance(self, until: int | None) -> None:
        speed = self._speed
        while not self.done and self._request is None:
            t, sub = divmod(self.substep, speed)
            if sub == 0:
                if self._boundary_done < t:
                    self._boundary(t)
                self._serve(t)
                if self._request is not None or self.done:
                    break
            if until is not None and self.substep >= until * speed:
                break
            self._move(until)

    def metrics(self) -> Metrics:
        """The replication's metrics (final once :attr:`done`)."""
        return replication_metrics(self.delivery_time, self.num_delivered, self.time, self._moved, self._held_steps,
                                   self.parked_at, self.traffic, self.contacts, self.truncated)

    def unassigned(self) -> np.ndarray:
        """Ids of unassigned tasks."""
        return np.flatnonzero(self.assigned < 0).astype(np.int32)

    def remaining_route(self, amr: int) -> np.ndarray:
        """Flat cells of an AMR's route still ahead of it."""
        return self.route[amr][self.route_idx[amr] :]

    def _remaining_rc(self, amr: int) -> np.ndarray:
        """``(L, 2) int32`` read-only ``(row, col)`` of the route still ahead of an AMR."""
        rc = self._route_rc[amr]
        if rc is None:
            rc = self._route_rc[amr] = _frozen(np.array((self._rows[amr], self._cols[amr]), dtype=np.int32)).T
        return rc[self.route_idx[amr] :]

    def held(self) -> np.ndarray:
        """``(num_amrs,) bool``: in a traffic hold now."""
        t = self.time
        return np.array([h > t for h in self.hold_until], dtype=bool)

    # ----------------------------------------------------------------- internals
    def _validate(self, decision) -> tuple[int, list[int]]:
        where = f"t={self.time}, amr_{self._queue[0]}"
        waypoints = None
        if isinstance(decision, Decision):
            task, waypoints = decision.task, decision.waypoints
        else:
            task = decision
        if isinstance(task, (bool, np.bool_)) or not isinstance(task, (int, np.integer)):
            raise InvalidDecision(f"{where}: expected a task id (int) or Decision, got {decision!r}")
        task = int(task)
        if not 0 <= task < len(self.tasks) or self.assigned[task] >= 0:
            raise InvalidDecision(
                f"{where}: task {task} is not unassigned (unassigned: {self.unassigned().tolist()})"
            )
        cells = []
        if waypoints is not None:
            height, width = self.map.shape
            if isinstance(waypoints, (str, bytes)):
                raise InvalidDecision(f"{where}: waypoints must be a sequence of (row, col), got {waypoints!r}")
            try:
                points = [tuple(p) for p in waypoints]
            except TypeError:
                raise InvalidDecision(f"{where}: waypoints must be a sequence of (row, col), got {waypoints!r}")
            for p in points:
                ok = len(p) == 2 and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in p)
                if not ok or not (0 <= p[0] < height and 0 <= p[1] < width):
                    raise InvalidDecision(f"{where}: waypoint {p!r} is not a (row, col) inside the map")
                cell = self.map.cell(int(p[0]), int(p[1]))
                if not self.map.passable[cell]:
                    raise InvalidDecision(f"{where}: waypoint {p!r} is an obstacle")
                cells.append(cell)
        return task, cells

    def _set_route(self, amr: int, state: AmrState, path: tuple[np.ndarray, list[int], list[int]]) -> None:
        """Start a route given as :meth:`RouteTable.path` returns it (shared with the route cache and forks)."""
        self.state[amr] = state
        self.route[amr], self._rows[amr], self._cols[amr] = path
        self._route_rc[amr] = None
        self.route_idx[amr] = 0

    def _start_handling(self, amr: int, t: int) -> None:
        """Start loading or unloading at the goal just reached; zero-length handling completes at once."""
        if self.state[amr] == AmrState.TO_PICKUP:
            self.state[amr] = AmrState.LOADING
            self.handling_until[amr] = t + self.config.load_steps
        else:
            self.state[amr] = AmrState.UNLOADING
            self.handling_until[amr] = t + self.config.unload_steps
        if self.handling_until[amr] == t:
            self._finish_handling(amr, t)

    def _finish_handling(self, amr: int, t: int) -> None:
        task = self.task_of[amr]
        if self.state[amr] == AmrState.LOADING:
            drop = int(self.tasks.dropoff_cells[task])
            self._set_route(amr, AmrState.CARRYING, self.route_table.path(self._cells[amr], drop))
            if len(self.route[amr]) == 0:
                self._start_handling(amr, t)
        else:
            self.delivery_time[task] = t
            self.num_delivered += 1
            self.task_of[amr] = -1
            self.state[amr] = AmrState.IDLE
            self._queue.append(amr)

    def _boundary(self, t: int) -> None:
        """Arrivals, handling completions and dispatch requests at boundary ``t``."""
        self._boundary_done = t
        n, state = self._n, self.state
        for i in range(n):
            if state[i] in _TRAVELLING and self.route_idx[i] == len(self._rows[i]):
                self._start_handling(i, t)
        for i in range(n):
            if state[i] in _HANDLING and self.handling_until[i] == t:
                self._finish_handling(i, t)
        if t == 0:
            self._queue = [i for i in range(n) if self.state[i] == AmrState.IDLE]

    def _serve(self, t: int) -> None:
        """At a boundary: end the replication, or pose the first queued AMR's request.

        AMRs that find no unassigned task park.
        """
        if self.num_delivered == len(self.tasks):
            self.done = True
            return
        if t >= self.config.max_steps:
            self.done = self.truncated = True
            return
        while self._queue and not self._num_unassigned:
            amr = self._queue.pop(0)
            self.state[amr] = AmrState.PARKED
            self.parked_at[amr] = t
        if not self._queue:
            return
        self._request = _PENDING

    def _make_request(self, t: int) -> DispatchRequest:
        """The read-only snapshot of the state at boundary ``t`` for the first queued AMR."""
        # Few arrays, many read-only views: building a request is a per-decision cost.
        tk = self.tasks
        if self._task_rows is None:  # (M, 7) int32: id, pickup and dropoff cell, pickup and dropoff (row, col)
            self._task_rows = _frozen(np.column_stack([tk.ids, tk.pickup_cells, tk.dropoff_cells, tk.pickups,
                                                       tk.dropoffs]).astype(np.int32))
        ids = np.flatnonzero(self.assigned < 0)
        rows = _frozen(self._task_rows[ids])
        tasks = TaskSet(rows[:, 0], _frozen(tk.kinds[ids]), rows[:, 1], rows[:, 2], rows[:, 3:5], rows[:, 5:7])
        w = self._width
        per_amr = _frozen(np.array([self._cells, self.task_of, [c // w for c in self._cells],
                                    [c % w for c in self._cells]], dtype=np.int32))  # (4, n)
        timers = _frozen(np.array([self.hold_until, self.handling_until, self.parked_at, self._moved,
                                   self._held_steps], dtype=np.int64))  # (5, n)
        return DispatchRequest(
            time=t,
            amr=self._queue[0],
            positions=per_amr[2:].T,
            cells=per_amr[0],
            states=_frozen(np.array(self.state, dtype=np.int8)),
            held=_frozen(self.held()),
            routes=tuple(self._remaining_rc(i) for i in range(self._n)),
            tasks=tasks,
            map=self.map,
            route_table=self.route_table,
            config=self.config,
            seed=self.seed,
            hold_until=timers[0],
            handling_until=timers[1],
            task_of=per_amr[1],
            parked_at=timers[2],
            amr_distance=timers[3],
            amr_hold_steps=timers[4],
            all_tasks=self.tasks,
            assigned=_frozen(self.assigned.copy()),
            delivery_times=_frozen(self.delivery_time.copy()),
            in_contact=_frozen(self.in_contact),
            queue=tuple(self._queue),
            traffic=self.traffic,
            contacts=self.contacts,
        )

    def _mode(self, i: int, j: int) -> str:
        rules = self.config.traffic
        if self.state[i] in _HANDLING or self.state[j] in _HANDLING:
            return rules.handling_contacts
        if self.state[i] == AmrState.PARKED or self.state[j] == AmrState.PARKED:
            return rules.parked_contacts
        return "hold"

    def _move(self, until: int | None) -> None:
        """Advance motion to the next scheduled change, or to the first new contact before it."""
        speed, u = self._speed, self.substep
        t = u // speed
        horizon = self.config.max_steps
        if until is not None and until < horizon:
            horizon = until
        state, route_idx, rows, hold_until = self.state, self.route_idx, self._rows, self.hold_until
        mobile = []
        for i in range(self._n):
            s = state[i]
            if s in _HANDLING:
                change = self.handling_until[i]
            elif s in _TRAVELLING:
                remaining = len(rows[i]) - route_idx[i]
                if remaining == 0:  # arrived mid-step (held or not): handling starts at the next boundary
                    change = t + 1
                elif hold_until[i] > t:
                    change = hold_until[i]
                else:
                    mobile.append(i)
                    change = -(-(u + remaining) // speed)  # the boundary after its last cell
            else:
                continue
            if change < horizon:
                horizon = change
        end = max(horizon, t + 1) * speed
        if not mobile:
            self.substep = end
            return
        stop, new = self._scan(mobile, end - u)
        cols, cells, moved = self._cols, self._cells, self._moved
        for i in mobile:
            idx = route_idx[i]
            step = min(stop, len(rows[i]) - idx)
            route_idx[i] = idx + step
            moved[i] += step
            cells[i] = rows[i][idx + step - 1] * self._width + cols[i][idx + step - 1]
        self.substep = u + stop
        if new:
            self._contacts(new, (self.substep - 1) // speed)

    def _scan(self, mobile: list[int], span: int) -> tuple[int, list[tuple[int, int]]]:
        """The first sub-step (1..span) of this motion with a new counted contact, and those contacts.

        Returns ``(span, [])`` if there is none. Also updates ``_contact`` to the pairs close at that sub-step.

        No sub-step loop: an AMR that moves ``e`` cells in the span stays in the square of half-side ``e``
        around its cell, and two AMRs whose squares are at least the radius apart cannot meet. Small fleets
        test every pair (a few scalar tests beat anything else); larger ones sweep the squares sorted by
        top row (:meth:`_sweep`, O(n log n + k), k the pairs whose rows overlap) instead of testing all
        n (n - 1) / 2 pairs. For a pair that can meet, the distance changes by at most one cell per moving
        AMR and sub-step, so :meth:`_first_contact` jumps over sub-steps whose closeness cannot change.
        """
        n, w, r2 = self._n, self._width, self._radius2
        rows, cols, route_idx = self._rows, self._cols, self.route_idx
        ends = [0] * n  # sub-steps of this span in which each AMR moves
        for i in mobile:
            ends[i] = min(span, len(rows[i]) - route_idx[i])
        here = [divmod(c, w) for c in self._cells]
        pairs = self._pairs if n <= _SWEEP_FROM else self._sweep(here, ends)
        radius = self._radius
        near = []
        for pair in pairs:
            i, j = pair
            e = ends[i] + ends[j]
            if not e:
                continue  # neither moves: their closeness cannot change
            (ri, ci), (rj, cj) = here[i], here[j]
            gap_r = abs(ri - rj) - e
            gap_c = abs(ci - cj) - e
            if gap_r >= radius or gap_c >= radius:
                continue
            gap_r = gap_r if gap_r > 0 else 0
            gap_c = gap_c if gap_c > 0 else 0
            if gap_r * gap_r + gap_c * gap_c < r2:
                near.append(pair)
        if not near:
            return span, []
        stop, first = span, {}
        can_ignore = self._can_ignore
        for pair in near:
            if not can_ignore or self._mode(*pair) != "ignore":
                k = self._first_contact(pair, ends, stop)
                if k is not None:
                    first[pair] = k
                    if k < stop:
                        stop = k
        at = {}  # (row, col) after ``stop`` sub-steps
        for i in {a for pair in near for a in pair}:
            k = min(stop, ends[i])
            at[i] = (rows[i][route_idx[i] + k - 1], cols[i][route_idx[i] + k - 1]) if k else here[i]
        contact = self._contact
        for pair in near:
            (ri, ci), (rj, cj) = at[pair[0]], at[pair[1]]
            if (ri - rj) ** 2 + (ci - cj) ** 2 < r2:
                contact.add(pair)
            else:
                contact.discard(pair)
        return stop, sorted(pair for pair, k in first.items() if k == stop)

    def _sweep(self, here: list[tuple[int, int]], ends: list[int]) -> list[tuple[int, int]]:
        """Pairs ``(i, j)``, ``i < j``, whose row ranges over the span come within the radius (sweep and prune).

        AMR ``a`` spans rows ``row_a - ends[a] .. row_a + ends[a]``; sorted by the top row, each range is
        compared only with those that start before it ends (plus the radius).
        """
        radius = self._radius
        spans = sorted((r - e, r + e, i) for (r, _), e, i in zip(here, ends, range(self._n)))
        pairs = []
        for p, (_, bottom, i) in enumerate(spans):
            reach = bottom + radius
            for q in range(p + 1, len(spans)):
                top, _, j = spans[q]
                if top >= reach:
                    break
                pairs.append((i, j) if i < j else (j, i))
        return pairs

    def _first_contact(self, pair: tuple[int, int], ends: list[int], limit: int) -> int | None:
        """The first sub-step ``k <= limit`` at which the pair comes into a new contact, or ``None``.

        From a sub-step at distance ``d``, with ``v`` of the two AMRs still moving, the distance after ``m``
        more sub-steps is within ``d +- m v``: closeness cannot change while ``m v < |d - r|``, so those
        sub-steps are skipped (the bound is rounded down, so a skip is never too long).
        """
        i, j = pair
        radius, r2, sqrt = self._radius, self._radius2, math.sqrt
        ri, ci = divmod(self._cells[i], self._width)
        rj, cj = divmod(self._cells[j], self._width)
        # After k sub-steps AMR a is at route cell idx_a + min(k, end_a) - 1 (its current cell while k = 0).
        end_i, end_j = ends[i], ends[j]
        base_i, base_j = self.route_idx[i] - 1, self.route_idx[j] - 1
        rows_i, cols_i, rows_j, cols_j = self._rows[i], self._cols[i], self._rows[j], self._cols[j]
        d2 = (ri - rj) ** 2 + (ci - cj) ** 2
        close = pair in self._contact
        k = 0
        while True:
            moving = (k < end_i) + (k < end_j)
            if not moving:
                return None
            k += 1 + int(abs(sqrt(d2) - radius) / moving - 1e-9)
            if k > limit:
                return None
            if end_i:
                a = base_i + min(k, end_i)
                ri, ci = rows_i[a], cols_i[a]
            if end_j:
                a = base_j + min(k, end_j)
                rj, cj = rows_j[a], cols_j[a]
            d2 = (ri - rj) ** 2 + (ci - cj) ** 2
            now = d2 < r2
            if now and not close:
                return k
            close = now

    def _contacts(self, new_pairs: list[tuple[int, int]], step: int) -> None:
        """Count and apply the new counted contacts (pairs ``i < j``, sorted) of one sub-step of step ``step``."""
        rules = self.config.traffic
        held, involved = set(), set()
        for i, j in new_pairs:
            mode = self._mode(i, j)
            self.contacts += 1
            involved.update((i, j))
            self.events.append((self.substep, i, j, mode))
            if mode == "hold":
                for a in (i, j):
                    if rules.holders == "all" or self.state[a] in _TRAVELLING:
                        held.add(a)
        self.traffic += len(involved) if rules.event_unit == "amr" else len(new_pairs)
        until = step + 1 + rules.hold_steps
        for a in held:
            self._held_steps[a] += max(until - max(self.hold_until[a], step + 1), 0)
            self.hold_until[a] = max(self.hold_until[a], until)
