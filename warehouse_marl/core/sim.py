"""The discrete-time warehouse simulation (the paper's DES, made exact), as the Python reference engine.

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
they are and how far they move, and for the rest the sub-steps at which their
closeness cannot change are skipped (:mod:`.contacts`). Per-AMR state is
plain Python lists (a handful of AMRs: scalars beat numpy's call overhead).
``tests/reference/sim.py`` is the plain sub-step loop; tests check that both
give identical results, event for event.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from warehouse_marl.core import kernel as _kernel
from warehouse_marl.core import request as request_module
from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.contacts import ContactDetection
from warehouse_marl.core.forks import count_fork
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.measures import lifelong_measures
from warehouse_marl.core.request import PENDING, DispatchRequest
from warehouse_marl.core.routing import route_table
from warehouse_marl.core.snapshots import RequestSnapshots
from warehouse_marl.core.streams import (
    NO_DISRUPTIONS,
    Disruptions,
    draw_arrivals,
    draw_disruptions,
    draw_starts,
    replication_stream,
)
from warehouse_marl.core.types import (
    HANDLING_STATES,
    TRAVELLING_STATES,
    AmrState,
    Decision,
    InvalidDecision,
    Metrics,
    TaskSet,
    frozen,
    frozen_tasks,
    replication_metrics,
    validate_decision,
)

_EMPTY_ROUTE = frozen(np.empty(0, np.int64))


class Simulation(ContactDetection, RequestSnapshots):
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
        if tasks is not None:
            if config.stream.kind != "batch":
                raise ValueError("tasks= overrides a batch replication's tasks; a lifelong one takes a trace stream")
            self.tasks = frozen_tasks(tasks)
            self.release = np.zeros(len(self.tasks), np.int64)
            self._revealed = 0
        else:
            arrivals = draw_arrivals(wmap, config, seed)
            self.tasks, self.release, self._revealed = arrivals.tasks, arrivals.release.copy(), arrivals.initial
        self._total = len(self.tasks)  # tasks this replication can reveal (a fork: those revealed so far)
        self._pool = config.stream.kind == "pool"
        self._disruptions = draw_disruptions(config, seed)
        self._next_incident = 0
        n = config.num_amrs
        if starts is None:
            starts = draw_starts(wmap, n, np.random.default_rng(replication_stream(seed, "starts")))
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
        self._idle_before = [0] * n  # steps parked in spells that ended (a lifelong AMR parks and leaves again)
        self.broken_until = [0] * n  # boundary at which a stopped (BROKEN) AMR's incident ends
        self._resume = [0] * n  # the state a stopped AMR goes back to
        # Tasks: the first ``_revealed`` are known (all of a batch); revealing one makes it unassigned.
        m = len(self.tasks)
        self.assigned = np.full(m, -1, np.int32)  # AMR per task
        self.delivery_time = np.full(m, -1, np.int64)
        self.dispatch_time = np.full(m, -1, np.int64)
        self.num_delivered = 0
        self._num_unassigned = self._revealed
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
        self._request: DispatchRequest | object | None = None  # None, PENDING or the built request
        self._advance(None)

    # Mutable state that a fork copies; everything else (map, route table, config, tasks, the
    # route arrays, the pending request) is read-only and shared.
    _COPIED_LISTS = ("state", "task_of", "route", "_rows", "_cols", "_route_rc", "route_idx", "handling_until",
                     "hold_until", "parked_at", "_moved", "_held_steps", "events", "_queue", "_cells",
                     "_idle_before", "broken_until", "_resume")
    _COPIED_ARRAYS = ("assigned", "delivery_time", "dispatch_time", "release")

    def fork(self) -> Simulation:
        """An independent copy of this simulation, positioned where it is now, knowing only the present.

        The map, route table, config, tasks and route arrays are shared (all
        read-only); every mutable field is copied, so dispatching in the fork
        leaves this simulation untouched and vice versa. A batch fork under the
        same deterministic policy has the same future as this simulation. A
        lifelong fork knows the tasks revealed so far and no future arrival,
        breakdown or delay (an AMR stopped now stays stopped until its incident
        ends, which is known): what a dispatcher can know.
        """
        count_fork()
        twin = self._copy()
        twin._forget_future()
        return twin

    def _forget_future(self) -> None:
        """Drop the tasks not yet revealed and the incidents not yet started (what a fork cannot know)."""
        self._total = self._revealed
        self._disruptions = NO_DISRUPTIONS
        self._next_incident = 0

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

    # ----------------------------------------------------------------- public API
    def run(self, policy) -> Metrics:
        """Dispatch every request with ``policy`` until the end, on this (the Python) engine; the metrics.

        ``policy.reset(rng)``, if the policy has it, is called first with a
        generator from this replication's policy stream.
        :func:`~warehouse_marl.core.replication.run_policy` does the same on the
        compiled engine where it can (what :meth:`Scenario.run
        <warehouse_marl.core.scenarios.Scenario.run>` uses; the same results).
        """
        reset = getattr(policy, "reset", None)
        if callable(reset):
            reset(np.random.default_rng(self.policy_seed))
        self._advance(None)  # resumes a simulation paused with ``until``
        while self.request is not None:
            self._dispatch(policy(self.request), None)
        return self.metrics()

    def run_std(self) -> Metrics:
        """Dispatch every remaining request by STD until the end; the metrics.

        The same choices as ``run(ShortestTravelDistance())`` (tested), made from
        the simulation's own arrays without building a :class:`DispatchRequest`
        per decision: the fast path of look-ahead dispatchers whose base policy is STD.

        Which path runs: the compiled kernel (:mod:`warehouse_marl.core.std_kernel`, numba) where numba is
        installed and the compiled engine is on (:func:`jit_enabled`: not ``WAREHOUSE_MARL_JIT=0``), on a dense
        route table (the paper's maps) or, without one, with its own route searches (W500); otherwise, or if a
        goal is outside the dense table or unreachable, the pure-Python loop. Both give identical metrics,
        events and final state (tested).
        """
        if not self.done:
            kernel = _kernel.compiled_kernel()
            if kernel is not None and self._run_std_compiled(kernel):
                return self.metrics()
        self._advance(None)
        while self._request is not None:
            self._dispatch(self.std_choice(), None)
        return self.metrics()

    def _run_std_compiled(self, kernel) -> bool:
        """:meth:`run_std` by the compiled kernel; False (and nothing changed) where it falls back to Python."""
        state = _kernel.kernel_state(self, kernel)
        state.run(-1)
        if state.status != kernel.STATUS_DONE:
            return False
        _kernel.load_kernel_state(self, state)
        return True

    def std_choice(self) -> int:
        """STD's task for the pending request: the nearest pickup by grid steps, ties to the lowest id."""
        ids = self._visible()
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
    def policy_seed(self) -> np.random.SeedSequence:
        """The replication's policy stream (what a policy's ``reset`` gets a generator from)."""
        return replication_stream(self.seed, "policy")

    def simulation(self) -> Simulation:
        """This simulation (the :class:`~warehouse_marl.core.replication.Replication` interface)."""
        return self

    @property
    def time(self) -> int:
        """The current boundary time, or the step in progress."""
        return self.substep // self._speed

    @property
    def request(self) -> DispatchRequest | None:
        """The pending dispatch request, or ``None`` (running, or done). Built on first read."""
        request = self._request
        if request is PENDING:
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
    def resume_states(self) -> np.ndarray:
        """``(num_amrs,) int64`` the :class:`AmrState` each stopped (``BROKEN``) AMR goes back to (a new array;
        ``request.resume_states`` at a request; meaningless for an AMR that is not stopped)."""
        return np.array(self._resume, dtype=np.int64)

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
        self.dispatch_time[task] = t
        self._num_unassigned -= 1
        if self.parked_at[amr] >= 0:  # a lifelong AMR that waited for a task
            self._idle_before[amr] += t - self.parked_at[amr]
            self.parked_at[amr] = -1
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
        """The replication's metrics (final once :attr:`done`); a lifelong one's with its measures."""
        config = self.config
        lifelong = None
        if config.lifelong:
            lifelong = lifelong_measures(config, self.release, self.dispatch_time, self.delivery_time,
                                         self._revealed, self._disruptions.lost_steps(config.warmup, config.horizon))
        return replication_metrics(self.delivery_time, self.num_delivered, self.time, self._moved, self._held_steps,
                                   self.parked_at, self.traffic, self.contacts, self.truncated,
                                   idle_before=self._idle_before, release=self.release if config.lifelong else None,
                                   lifelong=lifelong)

    def unassigned(self) -> np.ndarray:
        """Ids of the revealed unassigned tasks, oldest first."""
        return np.flatnonzero(self.assigned[: self._revealed] < 0).astype(np.int32)

    def _visible(self) -> np.ndarray:
        """Ids of the tasks a dispatcher may choose: the oldest ``max_visible`` revealed unassigned ones."""
        ids = np.flatnonzero(self.assigned[: self._revealed] < 0)
        limit = self.config.max_visible
        return ids if limit is None else ids[:limit]

    @property
    def revealed(self) -> int:
        """How many tasks have been revealed (ids ``0 .. revealed - 1``; all of a batch's)."""
        return self._revealed

    @property
    def disruptions(self) -> Disruptions:
        """The replication's breakdowns and delays, drawn up front (none in a fork: it cannot know them)."""
        return self._disruptions

    def remaining_route(self, amr: int) -> np.ndarray:
        """Flat cells of an AMR's route still ahead of it."""
        return self.route[amr][self.route_idx[amr] :]

    def _remaining_rc(self, amr: int) -> np.ndarray:
        """``(L, 2) int32`` read-only ``(row, col)`` of the route still ahead of an AMR."""
        rc = self._route_rc[amr]
        if rc is None:
            rc = self._route_rc[amr] = frozen(np.array((self._rows[amr], self._cols[amr]), dtype=np.int32)).T
        return rc[self.route_idx[amr] :]

    def held(self) -> np.ndarray:
        """``(num_amrs,) bool``: in a traffic hold now."""
        t = self.time
        return np.array([h > t for h in self.hold_until], dtype=bool)

    # ----------------------------------------------------------------- internals
    def _validate(self, decision) -> tuple[int, list[int]]:
        return validate_decision(decision, self.assigned[: self._revealed], self.map,
                                 f"t={self.time}, amr_{self._queue[0]}", self.config.max_visible)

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
            if self._pool and self._revealed < self._total:  # the pool's replacement, revealed at once
                self.release[self._revealed] = t
                self._revealed += 1
                self._num_unassigned += 1

    def _incidents(self, t: int) -> None:
        """At boundary ``t``: stopped AMRs whose incident ends go back to what they did; new incidents start.

        A stopped AMR stays where it is; a loading or unloading one finishes that much later. An idle or parked
        one leaves the queue and asks again when it is back. A breakdown of an AMR on its way to a pickup under
        ``on_breakdown="release"`` sends the task back to the unassigned tasks.
        """
        state = self.state
        for i in range(self._n):
            if state[i] == AmrState.BROKEN and self.broken_until[i] <= t:
                state[i] = self._resume[i]
                if state[i] == AmrState.IDLE:
                    self._queue.append(i)
        incidents = self._disruptions
        while self._next_incident < len(incidents) and incidents.start[self._next_incident] <= t:
            k = self._next_incident
            self._next_incident += 1
            i, end = int(incidents.amr[k]), int(incidents.end[k])
            resume = state[i]
            if resume in (AmrState.IDLE, AmrState.PARKED):
                self._queue.remove(i)
                if self.parked_at[i] >= 0:
                    self._idle_before[i] += t - self.parked_at[i]
                    self.parked_at[i] = -1
                resume = AmrState.IDLE
            elif resume in HANDLING_STATES:
                self.handling_until[i] += end - t
            elif (resume == AmrState.TO_PICKUP and incidents.breakdown[k]
                  and self.config.on_breakdown == "release"):
                task = self.task_of[i]
                self.assigned[task] = -1
                self.dispatch_time[task] = -1
                self._num_unassigned += 1
                self.task_of[i] = -1
                self._set_route(i, AmrState.IDLE, (_EMPTY_ROUTE, [], []))
                resume = AmrState.IDLE
            state[i] = AmrState.BROKEN
            self._resume[i] = resume
            self.broken_until[i] = end

    def _reveal(self, t: int) -> None:
        """Reveal the tasks whose arrival is boundary ``t`` or earlier (the pool's come with deliveries)."""
        release, k = self.release, self._revealed
        while k < self._total and 0 <= release[k] <= t:
            k += 1
        self._num_unassigned += k - self._revealed
        self._revealed = k

    def _boundary(self, t: int) -> None:
        """Incidents, arrivals at goals, handling completions, new tasks and dispatch requests at boundary ``t``."""
        self._boundary_done = t
        n, state = self._n, self.state
        if self._next_incident < len(self._disruptions) or AmrState.BROKEN in state:
            self._incidents(t)
        for i in range(n):
            if state[i] in TRAVELLING_STATES and self.route_idx[i] == len(self._rows[i]):
                self._start_handling(i, t)
        for i in range(n):
            if state[i] in HANDLING_STATES and self.handling_until[i] == t:
                self._finish_handling(i, t)
        if t == 0:
            self._queue = [i for i in range(n) if self.state[i] == AmrState.IDLE]
        if self._revealed < self._total:
            self._reveal(t)

    def _serve(self, t: int) -> None:
        """At a boundary: end the replication, or pose the first queued AMR's request.

        A batch replication ends at its last delivery; a lifelong one at the horizon, or once every task it can
        reveal is delivered. AMRs that find no visible unassigned task park, and stay in the queue in their
        order: they ask again when a task is revealed.
        """
        horizon = self.config.horizon
        if self.num_delivered == self._total and self._revealed == self._total:
            self.done = True
            return
        if horizon is not None and t >= horizon:
            self.done = True
            return
        if t >= self.config.max_steps:
            self.done = self.truncated = True
            return
        if not self._queue:
            return
        if not self._num_unassigned:
            for amr in self._queue:
                if self.state[amr] == AmrState.IDLE:
                    self.state[amr] = AmrState.PARKED
                    self.parked_at[amr] = t
            return
        self._request = PENDING

    def _next_change(self) -> int:
        """The first boundary after now at which the stream or the incidents change something, or the end."""
        config = self.config
        change = config.max_steps if config.horizon is None else config.horizon
        k = self._revealed
        if k < self._total and 0 <= self.release[k] < change:
            change = int(self.release[k])
        k = self._next_incident
        if k < len(self._disruptions) and self._disruptions.start[k] < change:
            change = int(self._disruptions.start[k])
        return change

    def _move(self, until: int | None) -> None:
        """Advance motion to the next scheduled change, or to the first new contact before it."""
        speed, u = self._speed, self.substep
        t = u // speed
        horizon = self._next_change()
        if until is not None and until < horizon:
            horizon = until
        state, route_idx, rows, hold_until = self.state, self.route_idx, self._rows, self.hold_until
        mobile = []
        for i in range(self._n):
            s = state[i]
            if s == AmrState.BROKEN:
                change = self.broken_until[i]
            elif s in HANDLING_STATES:
                change = self.handling_until[i]
            elif s in TRAVELLING_STATES:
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
            horizon = min(horizon, change)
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


request_module.bind_simulation(Simulation._from_request)
