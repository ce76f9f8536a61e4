"""A replication driven from request to request by the compiled kernel: the envs' fast path.

:class:`CompiledRun` holds a :class:`~warehouse_marl.core.sim.Simulation`'s state as the arrays of the compiled
kernel (:mod:`warehouse_marl.core.std_kernel`, numba) and advances it one decision per kernel call, with no
Python per boundary or contact. It answers what the envs read at every turn (the time, the requesting AMRs,
the unassigned tasks, the delivery times, each AMR's state row, the metrics) from those arrays, and builds a
full :class:`~warehouse_marl.core.sim.Simulation` (:meth:`CompiledRun.simulation`) only when one is asked for
(``env.sim``, rendering, a :class:`~warehouse_marl.core.sim.DispatchRequest`). Its results are the
simulation's own, event for event (``tests/test_compiled.py``).

It runs where :meth:`CompiledRun.supports` says so: numba installed, the compiled path on
(:func:`~warehouse_marl.core.sim.jit_enabled`), a dense route table whose floor is one connected component
(so no route can be missing) and every task location in it. Elsewhere the envs drive the simulation itself.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core.sim import InvalidDecision, Metrics, Simulation, compiled_kernel, count_fork


def _unassigned_task(task, assigned: np.ndarray, where: str = "") -> int:
    """``task`` as an int if it is an unassigned task id; else :class:`InvalidDecision` (``where`` prefixes it)."""
    if isinstance(task, (bool, np.bool_)) or not isinstance(task, (int, np.integer)):
        raise InvalidDecision(f"{where}expected a task id (int), got {task!r}")
    task = int(task)
    if not 0 <= task < len(assigned) or assigned[task] >= 0:
        raise InvalidDecision(f"{where}task {task} is not unassigned (unassigned: {np.flatnonzero(assigned < 0).tolist()})")
    return task


def _read_only(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.setflags(write=False)
    return view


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
        delivery_time: ``(num_tasks,)`` each task's delivery time, -1 before (live, read-only).
        amr_rows: ``(AMR_ROWS, num_amrs) int64`` the kernel's per-AMR state (live, read-only; rows
            ``std_kernel.CELL``, ``STATE``, ...).
        route_cells: ``(num_amrs, capacity) int64`` each AMR's route, the first ``LENGTH`` cells (live, read-only).
    """

    def __init__(self, sim: Simulation):
        if not self.supports(sim):
            raise ValueError("CompiledRun needs numba, the compiled path on, a dense connected route table, every "
                             "task location in it and a pending request (CompiledRun.supports)")
        self._k = kernel = compiled_kernel()
        self._base = sim
        self._state = state = sim._kernel_state(kernel)
        state.p[kernel.P_STATUS] = kernel.STATUS_REQUEST
        self._p = state.p
        self._sim: Simulation | None = None  # the state as a Simulation, once built and while it is current
        self.tasks, self.map, self.config = sim.tasks, sim.map, sim.config
        self.route_table, self.seed = sim.route_table, sim.seed
        self._views()
        self._speed = int(state.p[kernel.P_SPEED])
        self._std_args = (state.a, state.assigned, sim.tasks.pickup_cells, sim.route_table.target_index,
                          sim.route_table.target_dist)

    def _views(self) -> None:
        """The read-only views of the live arrays (pickle would copy a view apart from its array)."""
        state = self._state
        self.assigned = _read_only(state.assigned)
        self.delivery_time = _read_only(state.delivery)
        self.amr_rows = _read_only(state.a)
        self.route_cells = _read_only(state.routes)

    _VIEWS = ("assigned", "delivery_time", "amr_rows", "route_cells")

    def __getstate__(self) -> dict:
        """Pickle without the kernel module and the views (:meth:`__setstate__` brings both back)."""
        return {name: value for name, value in self.__dict__.items() if name != "_k" and name not in self._VIEWS}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._k = self._state.kernel
        self._views()

    @staticmethod
    def supports(sim: Simulation) -> bool:
        """Whether ``sim`` can run compiled: numba, the switch on, a dense connected table holding every task
        location, and a request pending."""
        table = sim.route_table
        if sim.requesting_amr is None or not table.dense or not table.connected or compiled_kernel() is None:
            return False
        index = table.target_index
        return bool((index[sim.tasks.pickup_cells] >= 0).all() and (index[sim.tasks.dropoff_cells] >= 0).all())

    # ----------------------------------------------------------------- what the envs read
    @property
    def time(self) -> int:
        """The current boundary time (a request's time while one is pending)."""
        return int(self._p[self._k.P_SUBSTEP]) // self._speed

    @property
    def done(self) -> bool:
        """The replication ended (every task delivered, or truncated)."""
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
        if self._p[self._k.P_STATUS] != self._k.STATUS_REQUEST:
            return None
        return int(self._state.queue[0])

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
    def dispatch(self, task: int) -> None:
        """Dispatch ``task`` (an unassigned task id) to the pending request and run to the next one, or the end.

        Raises:
            InvalidDecision: ``task`` is not an unassigned task id (nothing changes).
        """
        amr = self.requesting_amr
        if amr is None:
            raise RuntimeError("no dispatch request is pending")
        task = _unassigned_task(task, self.assigned, f"t={self.time}, amr_{amr}: ")
        self._sim = None
        self._state.run(task, stop=True)
        if self._state.status == self._k.STATUS_FALLBACK:  # supports() rules it out
            raise RuntimeError("the compiled kernel found a goal outside the route table")

    # ----------------------------------------------------------------- the full simulation, on demand
    def simulation(self) -> Simulation:
        """The replication now as a :class:`Simulation` (built on first read after a dispatch, then reused).

        A copy: dispatching on it does not move this run on.
        """
        if self._sim is None:
            sim = self._base._copy()
            sim._load_kernel_state(self._state)
            self._sim = sim
        return self._sim

    @property
    def request(self):
        """The pending :class:`~warehouse_marl.core.sim.DispatchRequest` (built from :meth:`simulation`), or ``None``."""
        return self.simulation().request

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
                             "the compiled path on, a dense connected route table holding every task location)")
        self._take(sim)

    def _take(self, sim: Simulation) -> None:
        kernel = compiled_kernel()
        self._state = sim._kernel_state(kernel)
        self._state.p[kernel.P_STATUS] = kernel.STATUS_REQUEST
        self._assigned = sim.assigned.copy()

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
        task = _unassigned_task(task, self._assigned)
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


__all__ = ["CompiledRun", "StdContinuations"]
