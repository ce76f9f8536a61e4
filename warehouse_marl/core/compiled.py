"""The compiled engine: a replication driven from request to request by the compiled kernel (numba).

:class:`CompiledRun` holds a :class:`~warehouse_marl.core.sim.Simulation`'s state as the arrays of the compiled
kernel (:mod:`warehouse_marl.core.std_kernel`) and advances it one decision per kernel call, with no Python per
boundary or contact. It answers what the evaluation and the envs read at every turn (the time, the requesting
AMRs, the unassigned tasks, the delivery times, each AMR's state row, the metrics) from those arrays; its
requests (:class:`KernelRequest`) are read from them field by field, when a policy reads a field; it builds a
full :class:`~warehouse_marl.core.sim.Simulation` (:meth:`CompiledRun.simulation`) only when one is asked for
(``env.sim``, rendering). Its results are the Python engine's, event for event (``tests/test_compiled.py``).
:func:`~warehouse_marl.core.replication.open_replication` chooses it where :meth:`CompiledRun.supports` holds:
numba installed, the engine on (:func:`~warehouse_marl.core.kernel.jit_enabled`), a dense route table whose floor
is one connected component (so no route can be missing) and every task location in it.

:class:`StdContinuations` is the rollout's step: every candidate's STD continuation from one request.
"""

from __future__ import annotations

import dataclasses
import weakref

import numpy as np

from warehouse_marl.core.forks import count_fork
from warehouse_marl.core.kernel import JIT_VARIABLE, compiled_kernel, jit_enabled, kernel_state, simulation_at
from warehouse_marl.core.request import DispatchRequest
from warehouse_marl.core.sim import Simulation
from warehouse_marl.core.types import Decision, InvalidDecision, Metrics, TaskSet, frozen, validate_decision


def _unassigned_task(task, assigned: np.ndarray, max_visible: int | None) -> int:
    """``task`` as an int if it is a visible unassigned task id (``assigned``: the revealed tasks'); else
    :class:`InvalidDecision`."""
    if isinstance(task, Decision):
        raise InvalidDecision(f"continuation: expected a task id (int), got {task!r}")
    return validate_decision(task, assigned, None, "continuation", max_visible)[0]


def _NOTHING_ISSUED() -> None:
    return None


def _read_only(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.setflags(write=False)
    return view


class _field:
    """A :class:`KernelRequest` field computed on its first read and then kept in the instance (like
    ``functools.cached_property``, without its per-read lock on Python 3.11: a request is read in one thread)."""

    def __init__(self, compute):
        self.compute, self.__doc__ = compute, compute.__doc__

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, request, owner=None):
        if request is None:
            return self
        value = request.__dict__[self.name] = self.compute(request)
        return value


class _UnassignedTasks(TaskSet):
    """The unassigned tasks of a :class:`KernelRequest`, each array taken from the replication's on first read."""

    def __init__(self, tasks: TaskSet, unassigned: np.ndarray):
        object.__setattr__(self, "_all", tasks)
        object.__setattr__(self, "_unassigned", unassigned)

    def __reduce__(self):
        return TaskSet, tuple(getattr(self, field.name) for field in dataclasses.fields(TaskSet))

    def __len__(self) -> int:
        return len(self._unassigned)

    def _take(self, name: str) -> np.ndarray:
        return frozen(getattr(self._all, name)[self._unassigned])

    ids = _field(lambda self: self._take("ids"))
    kinds = _field(lambda self: self._take("kinds"))
    pickup_cells = _field(lambda self: self._take("pickup_cells"))
    dropoff_cells = _field(lambda self: self._take("dropoff_cells"))
    pickups = _field(lambda self: self._take("pickups"))
    dropoffs = _field(lambda self: self._take("dropoffs"))


def _row_field(row: str, dtype) -> _field:
    """A :class:`KernelRequest` field that is the kernel's per-AMR row ``row`` (``std_kernel.CELL``, ...)."""
    return _field(lambda request: frozen(request._source.a[getattr(request._source.kernel, row)].astype(dtype)))


class KernelRequest(DispatchRequest):
    """A :class:`DispatchRequest` read from the compiled engine's arrays, each field on its first read.

    Equal, field by field, to the request the Python engine builds at the same boundary (tested), but a policy
    that reads two fields pays for two: STD reads the tasks and the requester's cell, not the routes, timers
    and contacts. Until the replication moves on it reads the live arrays; :class:`CompiledRun` gives it a
    copy of them before it dispatches, if the request is still referenced then (so a kept request stays the
    snapshot of its boundary). It pickles as a plain :class:`DispatchRequest`.
    """

    def __init__(self, run: CompiledRun):
        state = run._state
        fields = self.__dict__  # the frozen dataclass refuses setattr; its fields are plain instance entries
        fields.update(run._request_fields)
        fields["_source"] = state
        fields["time"], fields["amr"] = run._time, run._amr

    def _detach(self) -> None:
        """Read from here on a copy of the arrays as they are now (before the replication moves on)."""
        object.__setattr__(self, "_source", self._source.copy())

    def __reduce__(self):
        values = [getattr(self, field.name) for field in dataclasses.fields(DispatchRequest)]
        return DispatchRequest, tuple(values)

    # The per-AMR fields: a row of the kernel's state array each, in the Python engine's dtype.
    cells = _row_field("CELL", np.int32)
    states = _row_field("STATE", np.int8)
    hold_until = _row_field("HOLD", np.int64)
    handling_until = _row_field("HANDLE", np.int64)
    task_of = _row_field("TASK", np.int32)
    parked_at = _row_field("PARKED", np.int64)
    amr_distance = _row_field("MOVED", np.int64)
    amr_hold_steps = _row_field("HELD", np.int64)
    amr_idle_before = _row_field("IDLE_BEFORE", np.int64)
    broken_until = _row_field("BROKEN_UNTIL", np.int64)
    resume_states = _row_field("RESUME", np.int64)

    @_field
    def _revealed(self) -> int:
        return int(self._source.p[self._source.kernel.P_REVEALED])

    @_field
    def all_tasks(self) -> TaskSet:
        tasks, known = self._all, self._revealed
        if known == len(tasks):
            return tasks
        return TaskSet(*(frozen(getattr(tasks, field.name)[:known]) for field in dataclasses.fields(TaskSet)))

    @_field
    def positions(self) -> np.ndarray:
        return frozen(np.stack(np.divmod(self.cells, self.map.shape[1]), axis=1))

    @_field
    def held(self) -> np.ndarray:
        return frozen(self.hold_until > self.time)

    @_field
    def routes(self) -> tuple[np.ndarray, ...]:
        state, k, width = self._source, self._source.kernel, self.map.shape[1]
        out = []
        for i in range(state.a.shape[1]):
            cells = state.routes[i, state.a[k.IDX, i] : state.a[k.LENGTH, i]]
            out.append(frozen(np.stack(np.divmod(cells, width), axis=1).astype(np.int32)))
        return tuple(out)

    @_field
    def _unassigned(self) -> np.ndarray:
        """The visible unassigned task ids: the oldest ``max_visible`` revealed ones (none below the first open)."""
        state = self._source
        first = int(state.p[state.kernel.P_FIRST_OPEN])
        ids = (state.assigned[first : self._revealed] < 0).nonzero()[0]
        if first:
            ids += first
        limit = self.config.max_visible
        return ids if limit is None else ids[:limit]

    @_field
    def tasks(self) -> TaskSet:
        return _UnassignedTasks(self.all_tasks, self._unassigned)

    def distances_to_pickups(self) -> np.ndarray:
        """``(M,) int32`` grid steps from the requesting AMR to each task's pickup (one gather: every pickup is a
        target of the engine's dense route table)."""
        cell = self._source.a[self._source.kernel.CELL, self.amr]
        return self.route_table.target_dist[self._pickup_rows[self._unassigned], cell]

    @_field
    def assigned(self) -> np.ndarray:
        return frozen(self._source.assigned[: self._revealed].astype(np.int32))

    @_field
    def delivery_times(self) -> np.ndarray:
        return frozen(self._source.delivery[: self._revealed].copy())

    @_field
    def dispatch_times(self) -> np.ndarray:
        return frozen(self._source.dispatch[: self._revealed].copy())

    @_field
    def release_times(self) -> np.ndarray:
        return frozen(self._source.release[: self._revealed].copy())

    @_field
    def in_contact(self) -> np.ndarray:
        close = self._source.close
        return frozen(close[np.triu_indices(close.shape[0], 1)])

    @_field
    def queue(self) -> tuple[int, ...]:
        state = self._source
        return tuple(state.queue[: state.p[state.kernel.P_QUEUE_LEN]].tolist())

    @_field
    def traffic(self) -> int:
        return int(self._source.p[self._source.kernel.P_TRAFFIC])

    @_field
    def contacts(self) -> int:
        return int(self._source.p[self._source.kernel.P_CONTACTS])


class CompiledRun:
    """A replication advanced by the compiled kernel, from the pending request of ``sim`` on.

    ``sim`` is never changed and must not be dispatched on afterwards (dispatch through this object; it is the
    template of :meth:`simulation`). The array attributes are read-only views of the live state: they change as
    the replication goes on.

    Args:
        sim: A simulation with a request pending (:meth:`supports` true).

    Attributes:
        tasks, map, config, route_table, seed: Those of ``sim``.
        assigned: ``(num_tasks,)`` the AMR each task went to, -1 if unassigned (live, read-only).
        delivery_time: ``(num_tasks,)`` each task's delivery time, -1 before (live, read-only); ``dispatch_time``
            and ``release`` likewise.
        amr_rows: ``(AMR_ROWS, num_amrs) int64`` the kernel's per-AMR state (live, read-only; rows
            ``std_kernel.CELL``, ``STATE``, ...).
        route_cells: ``(num_amrs, capacity) int64`` each AMR's route, the first ``LENGTH`` cells (live, read-only).
    """

    def __init__(self, sim: Simulation):
        if not self.supports(sim):
            raise ValueError("CompiledRun needs numba, the compiled engine on, a dense connected route table, every "
                             "task location in it and a pending request (CompiledRun.supports)")
        self._start(sim)

    @classmethod
    def of(cls, sim: Simulation) -> CompiledRun | None:
        """The compiled run of ``sim`` from its pending request on, or ``None`` where :meth:`supports` is false."""
        if not cls.supports(sim):
            return None
        run = object.__new__(cls)  # supports() just held: no second check
        run._start(sim)
        return run

    def _start(self, sim: Simulation) -> None:
        self._k = kernel = compiled_kernel()
        self._base = sim
        self._state = state = kernel_state(sim, kernel)
        state.p[kernel.P_STATUS] = kernel.STATUS_REQUEST
        self._p = state.p
        self._sim: Simulation | None = None  # the state as a Simulation, once built and while it is current
        self.tasks, self.map, self.config = sim.tasks, sim.map, sim.config
        self.route_table, self.seed = sim.route_table, sim.seed
        # What every request of this run shares (KernelRequest); _pickup_rows: each pickup's row of the table.
        self._request_fields = {"map": sim.map, "route_table": sim.route_table, "config": sim.config.for_dispatcher(),
                                "seed": sim.seed, "_all": sim.tasks,
                                "_pickup_rows": sim.route_table.target_index[sim.tasks.pickup_cells]}
        if not sim.config.lifelong:  # every task is known from the start: no per-request slices
            self._request_fields.update(all_tasks=sim.tasks, _revealed=len(sim.tasks))
        self._any_visible = sim.config.max_visible is None
        self._issued = _NOTHING_ISSUED  # a weak reference to the last request handed out
        self._views()
        self._speed = int(state.p[kernel.P_SPEED])
        self._read_turn()
        self._std_args = (state.p, state.a, state.assigned, sim.tasks.pickup_cells, sim.route_table.target_index,
                          sim.route_table.target_dist)

    def _views(self) -> None:
        """The read-only views of the live arrays (pickle would copy a view apart from its array)."""
        state = self._state
        self.assigned = _read_only(state.assigned)
        self.delivery_time = _read_only(state.delivery)
        self.amr_rows = _read_only(state.a)
        self.route_cells = _read_only(state.routes)

    _VIEWS = ("assigned", "delivery_time", "amr_rows", "route_cells")

    @property
    def dispatch_time(self) -> np.ndarray:
        """``(num_tasks,)`` each task's dispatch time, -1 before (live, read-only)."""
        return _read_only(self._state.dispatch)

    @property
    def release(self) -> np.ndarray:
        """``(num_tasks,)`` each task's arrival, -1 while not known (a pool's; live, read-only)."""
        return _read_only(self._state.release)

    def __getstate__(self) -> dict:
        """Pickle without the kernel module and the views (:meth:`__setstate__` brings both back)."""
        skip = ("_k", "_issued", *self._VIEWS)
        return {name: value for name, value in self.__dict__.items() if name not in skip}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._k, self._issued = self._state.kernel, _NOTHING_ISSUED
        self._views()

    @staticmethod
    def supports(sim: Simulation) -> bool:
        """Whether ``sim`` can run compiled: a request pending and nothing :meth:`unsupported` names."""
        return sim.requesting_amr is not None and CompiledRun.unsupported(sim) is None

    @staticmethod
    def unsupported(sim: Simulation) -> str | None:
        """Why the compiled engine cannot run ``sim``'s replication (a phrase for a notice), or ``None``: it needs
        numba, the engine on, and a dense route table over one connected floor holding every task location."""
        if compiled_kernel() is None:
            return "numba is not installed" if jit_enabled() else f"{JIT_VARIABLE}=0"
        table = sim.route_table
        if not table.dense:
            return "its route table is over the memory budget for a dense one"
        if not table.connected:
            return "its floor is not one connected area"
        index = table.target_index
        if not ((index[sim.tasks.pickup_cells] >= 0).all() and (index[sim.tasks.dropoff_cells] >= 0).all()):
            return "a task location is outside the route table"
        return None

    # ----------------------------------------------------------------- what the envs read
    @property
    def policy_seed(self):
        """The replication's policy stream (``Simulation.policy_seed``)."""
        return self._base.policy_seed

    @property
    def time(self) -> int:
        """The current boundary time (a request's time while one is pending)."""
        return self._time

    @property
    def revealed(self) -> int:
        """How many tasks have been revealed (ids ``0 .. revealed - 1``; all of a batch's)."""
        return int(self._p[self._k.P_REVEALED])

    @property
    def disruptions(self):
        """The replication's breakdowns and delays (``Simulation.disruptions``)."""
        return self._base.disruptions

    @property
    def done(self) -> bool:
        """The replication ended (every task delivered, the horizon, or truncated)."""
        return bool(self._p[self._k.P_DONE])

    @property
    def truncated(self) -> bool:
        """It ended at the ``max_steps`` cap."""
        return bool(self._p[self._k.P_TRUNCATED])

    @property
    def num_delivered(self) -> int:
        """Tasks delivered so far."""
        return int(self._p[self._k.P_DELIVERED])

    @property
    def queue(self) -> tuple[int, ...]:
        """The AMRs asking now, in the order they are served (``()`` once the replication ended)."""
        if self._p[self._k.P_STATUS] != self._k.STATUS_REQUEST:
            return ()
        return tuple(self._state.queue[: self._p[self._k.P_QUEUE_LEN]].tolist())

    @property
    def requesting_amr(self) -> int | None:
        """The AMR of the pending request, or ``None`` once the replication ended."""
        return self._amr

    def _read_turn(self) -> None:
        """Keep the time and the requesting AMR as Python ints after each kernel run (they are read often)."""
        p, k = self._p, self._k
        self._time = int(p[k.P_SUBSTEP]) // self._speed
        self._amr = int(self._state.queue[0]) if p[k.P_STATUS] == k.STATUS_REQUEST else None

    @property
    def cells(self) -> np.ndarray:
        """``(num_amrs,) int64`` every AMR's flat cell now (a new array)."""
        return self._state.a[self._k.CELL].copy()

    def remaining_route(self, amr: int) -> np.ndarray:
        """Flat cells of an AMR's route still ahead of it."""
        a, k = self._state.a, self._k
        return self.route_cells[amr, a[k.IDX, amr] : a[k.LENGTH, amr]]

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p, a, assigned)``: the kernel's live scalars, per-AMR rows and assignment, for compiled readers (the
        envs' feature encoder); the same objects for the whole replication. Read them, never write."""
        state = self._state
        return state.p, state.a, state.assigned

    def std_choice(self) -> int:
        """STD's task for the pending request (:meth:`Simulation.std_choice`)."""
        return int(self._k.std_choice(self._state.queue[0], *self._std_args))

    # ----------------------------------------------------------------- acting
    def dispatch(self, decision: int | Decision) -> None:
        """Apply a choice for the pending request and run to the next request, or the end.

        Args:
            decision: A task id, or a :class:`~warehouse_marl.core.types.Decision` whose waypoints route the AMR
                to the pickup (checked and routed as :meth:`Simulation.dispatch` does).

        Raises:
            InvalidDecision: Not an unassigned task id, or waypoints that are not passable ``(row, col)`` cells
                reachable in order (nothing changes).
        """
        amr = self.requesting_amr
        if amr is None:
            raise RuntimeError("no dispatch request is pending")
        if (type(decision) is int and self._any_visible and 0 <= decision < self._p[self._k.P_REVEALED]
                and self.assigned[decision] < 0):
            task, waypoints = decision, None  # the common case, checked without building a message
        else:
            task, waypoints = validate_decision(decision, self.assigned[: self.revealed], self.map,
                                                f"t={self.time}, amr_{amr}", self.config.max_visible)
        cells = None
        if waypoints:
            table, here = self.route_table, int(self._state.a[self._k.CELL, amr])
            try:
                cells = table.route_via(here, waypoints, int(self.tasks.pickup_cells[task]))
            except ValueError as exc:  # a waypoint in a pocket the AMR cannot reach
                raise InvalidDecision(f"t={self.time}, amr_{amr}: waypoints {decision.waypoints!r}: {exc}") from None
        issued = self._issued()
        if issued is not None:  # someone kept the request: it keeps this boundary's arrays
            issued._detach()
        self._issued, self._sim = _NOTHING_ISSUED, None
        if cells:  # the kernel's dispatch, with the policy's route instead of the shortest one
            self._assign_route(amr, task, np.asarray(cells, np.int64))
            self._views()  # the route array may have grown
            task = -1
        self._state.run(task, stop=True)
        if self._state.status == self._k.STATUS_FALLBACK:  # supports() rules it out
            raise RuntimeError("the compiled kernel found a goal outside the route table")
        self._read_turn()

    def _assign_route(self, amr: int, task: int, cells: np.ndarray) -> None:
        """The kernel's ``_assign`` for a route given as cells (never empty: an empty one is the shortest route)."""
        state, k = self._state, self._k
        k.take_task(task, self._time, state.a, state.p, state.queue, state.assigned, state.dispatch)
        state.set_route(amr, cells)

    # ----------------------------------------------------------------- the full simulation, on demand
    def simulation(self) -> Simulation:
        """The replication now as a :class:`Simulation` (built on first read after a dispatch, then reused).

        A copy: dispatching on it does not move this run on.
        """
        if self._sim is None:
            self._sim = simulation_at(self._base, self._state)
        return self._sim

    @property
    def request(self) -> DispatchRequest | None:
        """The pending request (a :class:`KernelRequest`, read from the arrays on demand), or ``None``."""
        if self.requesting_amr is None:
            return None
        request = self._issued()
        if request is None:
            request = KernelRequest(self)
            self._issued = weakref.ref(request)
        return request

    def metrics(self) -> Metrics:
        """The replication's metrics (final once :attr:`done`), read from the arrays."""
        return self._state.metrics()


class StdContinuations:
    """Every candidate's STD continuation from one pending request, by the compiled kernel: the rollout's step.

    The state of ``sim`` is taken once, as the kernel's arrays; each call copies them, dispatches a task to the
    pending request and runs every later request by STD to the end, inside one kernel run. It returns the
    same metrics as ``fork = sim.fork(); fork.dispatch(task); fork.run_std()`` (tested), without the Python
    motion up to the next request and the rebuilding of a simulation from the arrays. ``sim`` is unchanged
    (later changes to it do not reach this object), and each call counts as one fork in
    :func:`~warehouse_marl.core.sim.fork_count`, as the forks it replaces did.

    Build it with :meth:`of`, which answers ``None`` where :meth:`CompiledRun.supports` does not hold.
    """

    def __init__(self, sim: Simulation):
        if not CompiledRun.supports(sim):
            raise ValueError("StdContinuations needs what CompiledRun.supports checks (a pending request, numba, "
                             "the compiled engine on, a dense connected route table holding every task location)")
        self._take(sim)

    def _take(self, sim: Simulation) -> None:
        kernel = compiled_kernel()
        self._state = kernel_state(sim, kernel)
        self._state.forget_future()
        self._state.p[kernel.P_STATUS] = kernel.STATUS_REQUEST
        self._assigned = sim.assigned[: sim.revealed].copy()
        self._max_visible = sim.config.max_visible

    @classmethod
    def of(cls, sim: Simulation) -> StdContinuations | None:
        """The continuations of ``sim``'s pending request, or ``None`` where the compiled kernel cannot run them."""
        if not CompiledRun.supports(sim):
            return None
        continuations = object.__new__(cls)  # supports() just held: no second check
        continuations._take(sim)
        return continuations

    def __call__(self, task: int, delays: np.ndarray | None = None) -> Metrics:
        """The finished replication's metrics after dispatching ``task`` (an unassigned task id).

        Args:
            task: The task dispatched to the pending request.
            delays: ``(num_amrs,)`` non-negative steps: AMR ``i`` makes no move before the request's time plus
                ``delays[i]`` (as if held; a hold already longer stays). A perturbation of the timing, for
                studies of how much a continuation depends on its exact timing
                (``benchmarks/rollout_sensitivity.py``); ``None``: the exact continuation.

        Raises:
            InvalidDecision: ``task`` is not an unassigned task id.
            ValueError: ``delays`` is not one non-negative integer per AMR.
        """
        task = _unassigned_task(task, self._assigned, self._max_visible)
        state = self._state.copy()
        if delays is not None:
            delays = np.asarray(delays)
            if delays.shape != (state.a.shape[1],) or delays.dtype.kind not in "iu" or (delays < 0).any():
                raise ValueError(f"delays must be {state.a.shape[1]} non-negative integers (one per AMR), "
                                 f"got {delays!r}")
            k = state.kernel
            np.maximum(state.a[k.HOLD], state.p[k.P_SUBSTEP] // state.p[k.P_SPEED] + delays, out=state.a[k.HOLD])
        count_fork()
        state.run(task)
        if state.status != state.kernel.STATUS_DONE:  # supports() rules it out
            raise RuntimeError("the compiled kernel found a goal outside the route table")
        return state.metrics()


__all__ = ["CompiledRun", "KernelRequest", "StdContinuations"]
