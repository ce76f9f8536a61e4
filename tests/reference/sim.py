"""A deliberately naive reference simulator, written from the rules, for tests.

It implements the rules of :mod:`warehouse_marl.core.sim` (step boundaries,
``speed_cells`` motion sub-steps per step, contacts and holds per
:class:`~warehouse_marl.core.TrafficRules`) with a plain loop over every time
step and every sub-step, and shortest routes from a fresh breadth-first search
per query (``collections.deque``, neighbour order N, S, W, E). It shares no
logic with the fast simulator: only its public data types (``TaskSet``,
``Decision``, ``DispatchRequest``, ``AmrState``, ``InvalidDecision``) and its
task and start generators, so that both face identical replications.

The rules, as implemented here:

* Step ``t`` runs from boundary ``t`` to ``t + 1`` and holds the global
  sub-steps ``u = t * speed + 1 .. (t + 1) * speed``. In each sub-step every
  travelling AMR that is not held and has route left moves one cell; then every
  pair ``i < j`` is checked: a *new contact* is a pair closer than the radius
  now and not at the previous sub-step (pairs close at ``t = 0`` start in
  contact). Its mode: ``handling_contacts`` if either AMR is loading or
  unloading, else ``parked_contacts`` if either is parked, else ``"hold"``.
  ``"count"`` counts the contact; ``"hold"`` also holds the holders until
  ``t + 1 + hold_steps`` (a held AMR does not move for the rest of step ``t``
  nor in any step before that). Traffic adds, per sub-step, the counted pair
  contacts (``event_unit="pair"``) or the AMRs in them (``"amr"``).
* At boundary ``t``, in order: (1) travelling AMRs whose route is exhausted
  start loading or unloading (zero duration completes at once); (2) handling
  that ends at ``t`` completes; (3) the replication ends if every task is
  delivered (or truncates at ``max_steps``); otherwise the queued idle AMRs
  are served in order: parked if no task is unassigned, else dispatched.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from warehouse_marl.core import (
    OBSTACLE,
    AmrState,
    Decision,
    DispatchRequest,
    InvalidDecision,
    SimConfig,
    TaskSet,
    WarehouseMap,
    draw_starts,
    generate_tasks,
    replication_streams,
)

NSWE = ((-1, 0), (1, 0), (0, -1), (0, 1))
TRAVELLING = (AmrState.TO_PICKUP, AmrState.CARRYING)
HANDLING = (AmrState.LOADING, AmrState.UNLOADING)


# --------------------------------------------------------------------------- routes
def neighbours(wmap: WarehouseMap, cell: int) -> list[int]:
    """Passable 4-neighbours of a passable cell, in the order N, S, W, E."""
    height, width = wmap.kinds.shape
    row, col = divmod(cell, width)
    out = []
    for dr, dc in NSWE:
        r, c = row + dr, col + dc
        if 0 <= r < height and 0 <= c < width and wmap.kinds[r, c] != OBSTACLE:
            out.append(r * width + c)
    return out


def bfs_distances(wmap: WarehouseMap, source: int) -> dict[int, int]:
    """Grid steps from ``source`` to every cell reachable from it."""
    dist = {source: 0}
    frontier = deque([source])
    while frontier:
        cell = frontier.popleft()
        for nb in neighbours(wmap, cell):
            if nb not in dist:
                dist[nb] = dist[cell] + 1
                frontier.append(nb)
    return dist


def shortest_route(wmap: WarehouseMap, src: int, goal: int) -> list[int]:
    """Cells from ``src`` (excluded) to ``goal``: each hop is the first of N, S, W, E one step closer."""
    dist = bfs_distances(wmap, goal)  # undirected grid: distance to the goal
    if src not in dist:
        raise ValueError(f"no route from cell {src} to cell {goal}")
    route, cell = [], src
    while cell != goal:
        cell = next(nb for nb in neighbours(wmap, cell) if dist.get(nb, -1) == dist[cell] - 1)
        route.append(cell)
    return route


def route_via(wmap: WarehouseMap, src: int, waypoints: list[int], goal: int) -> list[int]:
    """Shortest legs through each waypoint in order, then to ``goal``."""
    route, here = [], src
    for cell in [*waypoints, goal]:
        route += shortest_route(wmap, here, cell)
        here = cell
    return route


def reference_std(request: DispatchRequest) -> int:
    """STD from a fresh BFS: the nearest pickup from the requesting AMR, ties to the lowest id."""
    dist = bfs_distances(request.map, int(request.cells[request.amr]))
    best = min(zip(request.tasks.ids.tolist(), request.tasks.pickup_cells.tolist()), key=lambda p: (dist[p[1]], p[0]))
    return best[0]


# --------------------------------------------------------------------------- simulation
@dataclass
class ReferenceResult:
    """The metrics of :class:`~warehouse_marl.core.Metrics`, as plain lists, plus a trace."""

    makespan: int
    mft: float
    distance: int
    traffic: int
    contacts: int
    truncated: bool
    delivered: int
    amr_distance: list[int]
    amr_hold_steps: list[int]
    amr_idle_steps: list[int]
    delivery_times: list[int]
    events: list[tuple[int, int, int, str]]  # (sub-step, i, j, mode) of each counted contact
    boundary_positions: list[tuple[int, ...]] = field(repr=False)  # flat cell per AMR at each boundary 0..end
    boundary_states: list[tuple[int, ...]] = field(repr=False)  # AmrState per AMR after each boundary
    visited: set[int] = field(repr=False, default_factory=set)  # every cell any AMR occupied


class ReferenceSim:
    """One replication, simulated sub-step by sub-step; same arguments as ``Simulation``.

    Call :meth:`run` once per instance.

    ``route_table`` is only handed on in the dispatch requests (for policies
    that use it); the reference never uses it.
    """

    def __init__(self, wmap: WarehouseMap, config: SimConfig, seed: int = 0, *, tasks=None, starts=None,
                 route_table=None):
        self.map, self.config, self.seed = wmap, config, seed
        task_ss, start_ss, self.policy_seed = replication_streams(seed)[:3]
        if tasks is None:
            tasks = generate_tasks(wmap, config, np.random.default_rng(task_ss))
        self.tasks: TaskSet = tasks
        if starts is None:
            starts = draw_starts(wmap, config.num_amrs, np.random.default_rng(start_ss))
        self.pos = [int(s) for s in starts]
        self.route_table = route_table

    # ----------------------------------------------------------------- helpers
    def _rc(self, cell: int) -> tuple[int, int]:
        return divmod(cell, self.map.kinds.shape[1])

    def _close(self, i: int, j: int) -> bool:
        (ri, ci), (rj, cj) = self._rc(self.pos[i]), self._rc(self.pos[j])
        radius = self.config.traffic.radius_ft
        return (ri - rj) ** 2 + (ci - cj) ** 2 < radius * radius

    def _request(self, t: int, amr: int) -> DispatchRequest:
        ids = [k for k in range(len(self.tasks)) if self.assigned[k] < 0]
        tk = self.tasks
        tasks = TaskSet(tk.ids[ids], tk.kinds[ids], tk.pickup_cells[ids], tk.dropoff_cells[ids],
                        tk.pickups[ids], tk.dropoffs[ids])
        positions = np.array([self._rc(c) for c in self.pos], dtype=np.int32).reshape(-1, 2)
        routes = tuple(np.array([self._rc(c) for c in r], dtype=np.int32).reshape(-1, 2) for r in self.route)
        return DispatchRequest(
            time=t, amr=amr, positions=positions, cells=np.array(self.pos, dtype=np.int32),
            states=np.array([int(s) for s in self.state], dtype=np.int8),
            held=np.array([h > t for h in self.hold_until], dtype=bool),
            routes=routes, tasks=tasks, map=self.map, route_table=self.route_table,
        )

    def _decode(self, decision) -> tuple[int, list[int]]:
        """Task id and waypoint cells of a decision; ``InvalidDecision`` if it is not valid."""
        waypoints = None
        if isinstance(decision, Decision):
            task, waypoints = decision.task, decision.waypoints
        else:
            task = decision
        if isinstance(task, (bool, np.bool_)) or not isinstance(task, (int, np.integer)):
            raise InvalidDecision(f"not a task id: {decision!r}")
        task = int(task)
        if not (0 <= task < len(self.tasks)) or self.assigned[task] >= 0:
            raise InvalidDecision(f"task {task} is not unassigned")
        height, width = self.map.kinds.shape
        cells = []
        for r, c in waypoints or ():
            if not (0 <= r < height and 0 <= c < width) or self.map.kinds[r, c] == OBSTACLE:
                raise InvalidDecision(f"waypoint {(r, c)} is not a passable cell")
            cells.append(int(r) * width + int(c))
        return task, cells

    def _start_handling(self, i: int, t: int) -> None:
        if self.state[i] == AmrState.TO_PICKUP:
            self.state[i], self.handling_until[i] = AmrState.LOADING, t + self.config.load_steps
        else:
            self.state[i], self.handling_until[i] = AmrState.UNLOADING, t + self.config.unload_steps
        if self.handling_until[i] == t:
            self._finish_handling(i, t)

    def _finish_handling(self, i: int, t: int) -> None:
        task = self.task_of[i]
        if self.state[i] == AmrState.LOADING:
            self.state[i] = AmrState.CARRYING
            self.route[i] = shortest_route(self.map, self.pos[i], int(self.tasks.dropoff_cells[task]))
            if not self.route[i]:
                self._start_handling(i, t)
        else:
            self.delivery[task] = t
            self.task_of[i] = -1
            self.state[i] = AmrState.IDLE
            self.queue.append(i)

    def _contact(self, i: int, j: int, u: int, t: int) -> bool:
        """A new contact of pair ``(i, j)`` at sub-step ``u`` of step ``t``; whether it counts."""
        rules = self.config.traffic
        states = (self.state[i], self.state[j])
        if any(s in HANDLING for s in states):
            mode = rules.handling_contacts
        elif AmrState.PARKED in states:
            mode = rules.parked_contacts
        else:
            mode = "hold"
        if mode == "ignore":
            return False
        self.events.append((u, i, j, mode))
        if mode == "count":
            return True
        until = t + 1 + rules.hold_steps
        for a in (i, j):
            if rules.holders == "all" or self.state[a] in TRAVELLING:
                gained = until - max(self.hold_until[a], t + 1)
                if gained > 0:
                    self.hold[a] += gained
                self.hold_until[a] = max(self.hold_until[a], until)
        return True

    # ----------------------------------------------------------------- the loop
    def run(self, policy) -> ReferenceResult:
        """Simulate the whole replication, dispatching with ``policy``."""
        reset = getattr(policy, "reset", None)
        if callable(reset):
            reset(np.random.default_rng(self.policy_seed))
        cfg, n, m = self.config, self.config.num_amrs, len(self.tasks)
        self.state = [AmrState.IDLE] * n
        self.route: list[list[int]] = [[] for _ in range(n)]
        self.task_of, self.handling_until, self.hold_until = [-1] * n, [0] * n, [0] * n
        self.parked_at, self.dist, self.hold = [-1] * n, [0] * n, [0] * n
        self.assigned, self.delivery = [-1] * m, [-1] * m
        self.events: list[tuple[int, int, int, str]] = []
        self.queue = list(range(n))
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        was_close = {p: self._close(*p) for p in pairs}
        positions, states, visited = [], [], set(self.pos)
        t, u, truncated, traffic = 0, 0, False, 0
        while True:
            # (1) arrivals, (2) handling completions.
            for i in range(n):
                if self.state[i] in TRAVELLING and not self.route[i]:
                    self._start_handling(i, t)
            for i in range(n):
                if self.state[i] in HANDLING and self.handling_until[i] == t:
                    self._finish_handling(i, t)
            # (3) the end, or dispatches.
            if all(d >= 0 for d in self.delivery):
                break
            if t >= cfg.max_steps:
                truncated = True
                break
            while self.queue:
                i = self.queue[0]
                if all(a >= 0 for a in self.assigned):
                    self.queue.pop(0)
                    self.state[i], self.parked_at[i] = AmrState.PARKED, t
                    continue
                task, waypoints = self._decode(policy(self._request(t, i)))
                self.queue.pop(0)
                self.assigned[task], self.task_of[i] = i, task
                self.state[i] = AmrState.TO_PICKUP
                self.route[i] = route_via(self.map, self.pos[i], waypoints, int(self.tasks.pickup_cells[task]))
                if not self.route[i]:
                    self._start_handling(i, t)
            positions.append(tuple(self.pos))
            states.append(tuple(int(s) for s in self.state))
            # Step t, sub-step by sub-step.
            for _ in range(cfg.speed_cells):
                u += 1
                for i in range(n):
                    if self.state[i] in TRAVELLING and self.hold_until[i] <= t and self.route[i]:
                        self.pos[i] = self.route[i].pop(0)
                        self.dist[i] += 1
                        visited.add(self.pos[i])
                counted = []
                for p in pairs:
                    close = self._close(*p)
                    if close and not was_close[p] and self._contact(*p, u, t):
                        counted.append(p)
                    was_close[p] = close
                if cfg.traffic.event_unit == "amr":
                    traffic += len({a for p in counted for a in p})
                else:
                    traffic += len(counted)
            t += 1
        positions.append(tuple(self.pos))
        states.append(tuple(int(s) for s in self.state))
        done = [d for d in self.delivery if d >= 0]
        return ReferenceResult(
            makespan=t,
            mft=sum(done) / len(done) if done else float("nan"),
            distance=sum(self.dist),
            traffic=traffic,
            contacts=len(self.events),
            truncated=truncated,
            delivered=len(done),
            amr_distance=list(self.dist),
            amr_hold_steps=list(self.hold),
            amr_idle_steps=[t - p if p >= 0 else 0 for p in self.parked_at],
            delivery_times=list(self.delivery),
            events=self.events,
            boundary_positions=positions,
            boundary_states=states,
            visited=visited,
        )
