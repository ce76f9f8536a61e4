"""A simulation as a request and back: the Python engine's :class:`~warehouse_marl.core.request.DispatchRequest`
snapshot of its state at a boundary, and the simulation :meth:`DispatchRequest.fork` rebuilds from one."""

from __future__ import annotations

import numpy as np

from warehouse_marl.core.forks import count_fork
from warehouse_marl.core.request import DispatchRequest
from warehouse_marl.core.streams import NO_DISRUPTIONS
from warehouse_marl.core.types import AmrState, TaskSet, frozen


def _list_or(values: np.ndarray | None, n: int, default: int) -> list[int]:
    """``values`` as a list, or ``n`` defaults (a request made without the lifelong fields)."""
    return [default] * n if values is None else values.tolist()


class RequestSnapshots:
    """The request half of :class:`~warehouse_marl.core.sim.Simulation` (a mixin over its state)."""

    @classmethod
    def _from_request(cls, request: DispatchRequest):
        """The simulation a complete :class:`DispatchRequest` describes (:meth:`DispatchRequest.fork`)."""
        if request.config is None or request.all_tasks is None or request.in_contact is None:
            raise ValueError("this DispatchRequest does not carry the simulation state (not made by Simulation)")
        count_fork()
        sim = object.__new__(cls)
        wmap, config, n = request.map, request.config, len(request.cells)
        sim.map, sim.config, sim.seed = wmap, config, request.seed
        sim.route_table = request.route_table
        sim.tasks = request.all_tasks
        sim._revealed = sim._total = len(sim.tasks)
        sim._pool = config.stream.kind == "pool"
        sim._disruptions, sim._next_incident = NO_DISRUPTIONS, 0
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
        sim.route = [frozen(r[:, 0].astype(np.int64) * width + r[:, 1]) for r in request.routes]
        sim._rows = [r[:, 0].tolist() for r in request.routes]
        sim._cols = [r[:, 1].tolist() for r in request.routes]
        sim._route_rc = list(request.routes)
        sim.route_idx = [0] * n
        sim.handling_until = request.handling_until.tolist()
        sim.hold_until = request.hold_until.tolist()
        sim.parked_at = request.parked_at.tolist()
        sim._moved = request.amr_distance.tolist()
        sim._held_steps = request.amr_hold_steps.tolist()
        m = len(sim.tasks)
        sim._idle_before = _list_or(request.amr_idle_before, n, 0)
        sim.broken_until = _list_or(request.broken_until, n, 0)
        sim._resume = _list_or(request.resume_states, n, 0)
        sim.assigned = request.assigned.copy()
        sim.delivery_time = request.delivery_times.copy()
        sim.dispatch_time = np.full(m, -1, np.int64) if request.dispatch_times is None else request.dispatch_times.copy()
        sim.release = np.zeros(m, np.int64) if request.release_times is None else request.release_times.copy()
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

    def _make_request(self, t: int) -> DispatchRequest:
        """The read-only snapshot of the state at boundary ``t`` for the first queued AMR."""
        # Few arrays, many read-only views: building a request is a per-decision cost.
        tk = self.tasks
        if self._task_rows is None:  # (M, 7) int32: id, pickup and dropoff cell, pickup and dropoff (row, col)
            self._task_rows = frozen(np.column_stack([tk.ids, tk.pickup_cells, tk.dropoff_cells, tk.pickups,
                                                       tk.dropoffs]).astype(np.int32))
        ids = self._visible()
        rows = frozen(self._task_rows[ids])
        tasks = TaskSet(rows[:, 0], frozen(tk.kinds[ids]), rows[:, 1], rows[:, 2], rows[:, 3:5], rows[:, 5:7])
        w = self._width
        per_amr = frozen(np.array([self._cells, self.task_of, [c // w for c in self._cells],
                                    [c % w for c in self._cells]], dtype=np.int32))  # (4, n)
        timers = frozen(np.array([self.hold_until, self.handling_until, self.parked_at, self._moved,
                                   self._held_steps, self._idle_before, self.broken_until, self._resume],
                                  dtype=np.int64))  # (8, n)
        known = self._revealed
        all_tasks = tk if known == len(tk) else TaskSet(*(frozen(a[:known]) for a in (
            tk.ids, tk.kinds, tk.pickup_cells, tk.dropoff_cells, tk.pickups, tk.dropoffs)))
        return DispatchRequest(
            time=t,
            amr=self._queue[0],
            positions=per_amr[2:].T,
            cells=per_amr[0],
            states=frozen(np.array(self.state, dtype=np.int8)),
            held=frozen(self.held()),
            routes=tuple(self._remaining_rc(i) for i in range(self._n)),
            tasks=tasks,
            map=self.map,
            route_table=self.route_table,
            config=self.config.for_dispatcher(),
            seed=self.seed,
            hold_until=timers[0],
            handling_until=timers[1],
            task_of=per_amr[1],
            parked_at=timers[2],
            amr_distance=timers[3],
            amr_hold_steps=timers[4],
            all_tasks=all_tasks,
            assigned=frozen(self.assigned[:known].copy()),
            delivery_times=frozen(self.delivery_time[:known].copy()),
            dispatch_times=frozen(self.dispatch_time[:known].copy()),
            release_times=frozen(self.release[:known].copy()),
            amr_idle_before=timers[5],
            broken_until=timers[6],
            resume_states=timers[7],
            in_contact=frozen(self.in_contact),
            queue=tuple(self._queue),
            traffic=self.traffic,
            contacts=self.contacts,
        )
