"""The plain simulator, without the package's hot-path optimisations: a baseline for the speed benchmarks only.

``LegacySimulation`` is a ``Simulation`` with the same rules that checks contacts the plain way: per boundary,
every AMR's cells over the span as one ``(span, num_amrs)`` array, all pairs checked with numpy. It shares the
current data types, generators and route table, so both face identical replications; the speed benchmarks
(``benchmarks/sim_scaling.py``) time both in one process and check they agree. Not part of the package; not
maintained beyond that.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.sim import (
    _HANDLING,
    _PENDING,
    _TRAVELLING,
    AmrState,
    Decision,
    DispatchRequest,
    InvalidDecision,
    Metrics,
    TaskSet,
    _frozen,
    _frozen_tasks,
    draw_starts,
    generate_tasks,
    replication_streams,
    route_table,
)

_forks_made = 0


class LegacySimulation:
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
        self.routes = route_table(wmap)
        task_ss, start_ss, self.policy_seed = replication_streams(seed)
        self.tasks = _frozen_tasks(tasks) if tasks is not None else generate_tasks(wmap, config, np.random.default_rng(task_ss))
        n = config.num_amrs
        if starts is None:
            starts = draw_starts(wmap, n, np.random.default_rng(start_ss))
        starts = np.asarray(starts, dtype=np.int64)
        if starts.shape != (n,) or not wmap.passable[starts].all():
            raise ValueError(f"starts must be {n} passable cells, got {starts.tolist()}")
        self._speed = config.speed_cells
        self._radius2 = config.traffic.radius_ft**2
        self._pairs_i, self._pairs_j = (a.astype(np.intp) for a in np.triu_indices(n, 1))
        # Per-AMR state: short Python lists (a handful of AMRs; scalar logic is faster on lists).
        self.pos = starts.copy()  # (n,) int64 flat cells
        self.state = [AmrState.IDLE] * n
        self.task_of = [-1] * n
        self.route: list[np.ndarray] = [_frozen(np.empty(0, np.int64))] * n  # route cells (read-only)
        self.route_idx = [0] * n  # cells of route already travelled
        self.handling_until = [0] * n
        self.hold_until = [0] * n
        self.parked_at = [-1] * n
        self.amr_distance = np.zeros(n, np.int64)
        self.amr_hold = np.zeros(n, np.int64)
        # Tasks.
        m = len(self.tasks)
        self.assigned = np.full(m, -1, np.int32)  # AMR per task
        self.delivery_time = np.full(m, -1, np.int64)
        self.num_delivered = 0
        # Contacts.
        self.in_contact = self._close(self.pos[None, :])[0]  # (num_pairs,) bool; start contacts are not events
        self.events: list[tuple[int, int, int, str]] = []  # (sub-step, amr_i, amr_j, mode) of each new contact
        self.traffic = 0  # traffic events, in TrafficRules.event_unit
        self.contacts = 0  # counted pair contacts
        self.substep = 0  # global sub-step counter; boundary t is substep t * speed
        self._boundary_done = -1
        self._queue: list[int] = []
        self.done = False
        self.truncated = False
        self.request: DispatchRequest | None = None
        self._build_requests = True  # False inside run_std: requests nobody reads are not built
        self.advance()

    # Mutable state that a fork copies; everything else (map, route table, config, tasks, the
    # route arrays, the pending request) is read-only and shared.
    _COPIED_LISTS = ("state", "task_of", "route", "route_idx", "handling_until", "hold_until", "parked_at",
                     "events", "_queue")
    _COPIED_ARRAYS = ("amr_distance", "amr_hold", "assigned", "delivery_time")

    def fork(self) -> LegacySimulation:
        """An independent copy of this simulation, positioned where it is now.

        The map, route table, config, tasks and route arrays are shared (all
        read-only); every mutable field is copied, so dispatching in the fork
        leaves this simulation untouched and vice versa. Under the same
        deterministic policy both have identical futures.
        """
        global _forks_made
        _forks_made += 1
        twin = object.__new__(LegacySimulation)
        twin.__dict__.update(self.__dict__)
        for name in self._COPIED_LISTS:
            setattr(twin, name, list(getattr(self, name)))
        for name in self._COPIED_ARRAYS:
            setattr(twin, name, getattr(self, name).copy())
        return twin

    @classmethod
    def _from_request(cls, request: DispatchRequest) -> LegacySimulation:
        """The simulation a complete :class:`DispatchRequest` describes (:meth:`DispatchRequest.fork`)."""
        if request.config is None or request.all_tasks is None or request.in_contact is None:
            raise ValueError("this DispatchRequest does not carry the simulation state (not made by Simulation)")
        global _forks_made
        _forks_made += 1
        sim = object.__new__(cls)
        wmap, config, n = request.map, request.config, len(request.cells)
        sim.map, sim.config, sim.seed = wmap, config, request.seed
        sim.routes = request.route_table
        sim.policy_seed = replication_streams(request.seed)[2]
        sim.tasks = request.all_tasks
        sim._speed = config.speed_cells
        sim._radius2 = config.traffic.radius_ft**2
        sim._pairs_i, sim._pairs_j = (a.astype(np.intp) for a in np.triu_indices(n, 1))
        sim.pos = request.cells.astype(np.int64)
        sim.state = [AmrState(int(s)) for s in request.states]
        sim.task_of = request.task_of.tolist()
        width = wmap.shape[1]
        sim.route = [_frozen(r[:, 0].astype(np.int64) * width + r[:, 1]) for r in request.routes]
        sim.route_idx = [0] * n
        sim.handling_until = request.handling_until.tolist()
        sim.hold_until = request.hold_until.tolist()
        sim.parked_at = request.parked_at.tolist()
        sim.amr_distance = request.amr_distance.copy()
        sim.amr_hold = request.amr_hold_steps.copy()
        sim.assigned = request.assigned.copy()
        sim.delivery_time = request.delivery_times.copy()
        sim.num_delivered = int((sim.delivery_time >= 0).sum())
        sim.in_contact = request.in_contact.copy()
        sim.events = []
        sim.traffic, sim.contacts = int(request.traffic), int(request.contacts)
        sim.substep = int(request.time) * sim._speed
        sim._boundary_done = int(request.time)
        sim._queue = list(request.queue)
        sim.done = sim.truncated = False
        sim.request = request
        sim._build_requests = True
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
        """
        self.advance()
        self._build_requests = False
        try:
            while self.request is not None:
                self.dispatch(self.std_choice())
        finally:
            self._build_requests = True
            if self.request is _PENDING:  # stopped by an exception: pose the pending request properly
                self.request = self._make_request(self.time)
        return self.metrics()

    def std_choice(self) -> int:
        """STD's task for the pending request: the nearest pickup by grid steps, ties to the lowest id."""
        ids = np.flatnonzero(self.assigned < 0)
        table = self.routes
        dist = table.target_dist[table.target_index[self.tasks.pickup_cells[ids]], self.pos[self._queue[0]]]
        return int(ids[np.argmin(dist)])

    @property
    def time(self) -> int:
        """The current boundary time, or the step in progress."""
        return self.substep // self._speed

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
        if self.request is None:
            raise RuntimeError("no dispatch request is pending")
        task, waypoints = self._validate(decision)
        amr = self._queue[0]
        pickup = int(self.tasks.pickup_cells[task])
        if waypoints:
            try:
                cells = self.routes.route_via(int(self.pos[amr]), waypoints, pickup)
            except ValueError as exc:  # a waypoint in a pocket the AMR cannot reach
                raise InvalidDecision(f"t={self.time}, amr_{amr}: waypoints {decision.waypoints!r}: {exc}") from None
        else:
            cells = self.routes.route(int(self.pos[amr]), pickup)
        # Valid: only now change state.
        self._queue.pop(0)
        t = self.time
        self.assigned[task] = amr
        self.task_of[amr] = task
        self._set_route(amr, AmrState.TO_PICKUP, cells)
        if not cells:
            self._start_handling(amr, t)
        self.request = None
        return self.advance(until)

    def advance(self, until: int | None = None) -> DispatchRequest | None:
        """Run until the next dispatch request, the end, or boundary ``until``."""
        speed = self._speed
        while not self.done and self.request is None:
            t, sub = divmod(self.substep, speed)
            if sub == 0:
                if self._boundary_done < t:
                    self._boundary(t)
                self._serve(t)
                if self.request is not None or self.done:
                    break
            if until is not None and self.substep >= until * speed:
                break
            self._move(until)
        return self.request

    def metrics(self) -> Metrics:
        """The replication's metrics (final once :attr:`done`)."""
        delivered = self.delivery_time[self.delivery_time >= 0]
        makespan = int(delivered.max()) if self.num_delivered == len(self.tasks) else self.time
        idle = np.array([max(makespan - p, 0) if p >= 0 else 0 for p in self.parked_at], np.int64)
        return Metrics(
            makespan=makespan,
            mft=float(delivered.mean()) if len(delivered) else float("nan"),
            distance=int(self.amr_distance.sum()),
            traffic=self.traffic,
            contacts=self.contacts,
            truncated=self.truncated,
            delivered=self.num_delivered,
            amr_distance=self.amr_distance.copy(),
            amr_hold_steps=self.amr_hold.copy(),
            amr_idle_steps=idle,
            delivery_times=self.delivery_time.copy(),
        )

    def unassigned(self) -> np.ndarray:
        """Ids of unassigned tasks."""
        return np.flatnonzero(self.assigned < 0).astype(np.int32)

    def remaining_route(self, amr: int) -> np.ndarray:
        """Flat cells of an AMR's route still ahead of it."""
        return self.route[amr][self.route_idx[amr] :]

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

    def _set_route(self, amr: int, state: AmrState, cells) -> None:
        self.state[amr] = state
        self.route[amr] = _frozen(np.array(cells, dtype=np.int64))  # shared by forks: never written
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
            self._set_route(amr, AmrState.CARRYING, self.routes.route(int(self.pos[amr]), drop))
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
        n = self.config.num_amrs
        for i in range(n):
            if self.state[i] in _TRAVELLING and self.route_idx[i] == len(self.route[i]):
                self._start_handling(i, t)
        for i in range(n):
            if self.state[i] in _HANDLING and self.handling_until[i] == t:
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
        while self._queue and not (self.assigned < 0).any():
            amr = self._queue.pop(0)
            self.state[amr] = AmrState.PARKED
            self.parked_at[amr] = t
        if not self._queue:
            return
        self.request = self._make_request(t) if self._build_requests else _PENDING

    def _make_request(self, t: int) -> DispatchRequest:
        """The read-only snapshot of the state at boundary ``t`` for the first queued AMR."""
        ids = self.unassigned()
        tk = self.tasks
        tasks = TaskSet(*(_frozen(a) for a in (ids, tk.kinds[ids], tk.pickup_cells[ids], tk.dropoff_cells[ids],
                                                tk.pickups[ids], tk.dropoffs[ids])))
        rc = self.map.rc
        return DispatchRequest(
            time=t,
            amr=self._queue[0],
            positions=_frozen(rc(self.pos).astype(np.int32)),
            cells=_frozen(self.pos.astype(np.int32)),
            states=_frozen(np.array(self.state, dtype=np.int8)),
            held=_frozen(self.held()),
            routes=tuple(_frozen(rc(self.remaining_route(i)).reshape(-1, 2).astype(np.int32))
                         for i in range(len(self.pos))),
            tasks=tasks,
            map=self.map,
            route_table=self.routes,
            config=self.config,
            seed=self.seed,
            hold_until=_frozen(np.array(self.hold_until, dtype=np.int64)),
            handling_until=_frozen(np.array(self.handling_until, dtype=np.int64)),
            task_of=_frozen(np.array(self.task_of, dtype=np.int32)),
            parked_at=_frozen(np.array(self.parked_at, dtype=np.int64)),
            amr_distance=_frozen(self.amr_distance.copy()),
            amr_hold_steps=_frozen(self.amr_hold.copy()),
            all_tasks=self.tasks,
            assigned=_frozen(self.assigned.copy()),
            delivery_times=_frozen(self.delivery_time.copy()),
            in_contact=_frozen(self.in_contact.copy()),
            queue=tuple(self._queue),
            traffic=self.traffic,
            contacts=self.contacts,
        )

    def _close(self, cells: np.ndarray) -> np.ndarray:
        """``(K, num_pairs) bool``: pairs closer than the contact radius, per row of ``cells (K, n)``."""
        rows, cols = self.map.rows[cells], self.map.cols[cells]
        dr = rows[:, self._pairs_i] - rows[:, self._pairs_j]
        dc = cols[:, self._pairs_i] - cols[:, self._pairs_j]
        return dr * dr + dc * dc < self._radius2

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
        n = self.config.num_amrs
        mobile, horizon = [], self.config.max_steps
        if until is not None:
            horizon = min(horizon, until)
        for i in range(n):
            state = self.state[i]
            if state in _HANDLING:
                horizon = min(horizon, self.handling_until[i])
            elif state in _TRAVELLING:
                remaining = len(self.route[i]) - self.route_idx[i]
                if remaining == 0:  # arrived mid-step (held or not): handling starts at the next boundary
                    horizon = min(horizon, t + 1)
                elif self.hold_until[i] > t:
                    horizon = min(horizon, self.hold_until[i])
                else:
                    mobile.append(i)
                    horizon = min(horizon, -(-(u + remaining) // speed))  # the boundary after its last cell
        horizon = max(horizon, t + 1)
        span = horizon * speed - u
        if not mobile or span <= 0:
            self.substep = horizon * speed
            return
        steps = np.arange(1, span + 1)
        cells = np.broadcast_to(self.pos, (span, n)).copy()  # (span, n) each AMR's cell after each sub-step
        for i in mobile:
            route, idx = self.route[i], self.route_idx[i]
            cells[:, i] = route[np.minimum(idx + steps, len(route)) - 1]
        close = self._close(cells)
        new = close.copy()
        new[0] &= ~self.in_contact
        new[1:] &= ~close[:-1]
        stop = span
        if new.any():
            modes = [self._mode(int(a), int(b)) for a, b in zip(self._pairs_i, self._pairs_j)]
            live = np.array([m != "ignore" for m in modes])
            hits = np.flatnonzero((new & live).any(axis=1))
            if len(hits):
                stop = int(hits[0]) + 1
        for i in mobile:
            idx = self.route_idx[i]
            moved = min(idx + stop, len(self.route[i])) - idx
            self.route_idx[i] = idx + moved
            self.amr_distance[i] += moved
        self.pos = cells[stop - 1].copy()
        self.in_contact = close[stop - 1].copy()
        self.substep = u + stop
        if stop < span or (stop == span and new[stop - 1].any()):
            self._contacts(new[stop - 1], (self.substep - 1) // speed)

    def _contacts(self, new_pairs: np.ndarray, step: int) -> None:
        """Count and apply the new contacts of one sub-step of step ``step``."""
        rules = self.config.traffic
        held, involved = set(), set()
        contacts_before = self.contacts
        for p in np.flatnonzero(new_pairs):
            i, j = int(self._pairs_i[p]), int(self._pairs_j[p])
            mode = self._mode(i, j)
            if mode == "ignore":
                continue
            self.contacts += 1
            involved.update((i, j))
            self.events.append((self.substep, i, j, mode))
            if mode == "hold":
                for a in (i, j):
                    if rules.holders == "all" or self.state[a] in _TRAVELLING:
                        held.add(a)
        self.traffic += len(involved) if rules.event_unit == "amr" else self.contacts - contacts_before
        until = step + 1 + rules.hold_steps
        for a in held:
            self.amr_hold[a] += max(until - max(self.hold_until[a], step + 1), 0)
            self.hold_until[a] = max(self.hold_until[a], until)
