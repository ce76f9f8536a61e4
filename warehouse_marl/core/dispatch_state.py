"""Episode states of the paper's dispatching-agent view, and where they come from.

A :class:`DispatchState` is the start of one episode
(:class:`~warehouse_marl.core.dispatch_episode.DispatchEpisode`, which the Gymnasium
:class:`~warehouse_marl.envs.dispatch.DispatchEnv` drives): the dispatching AMR's cell,
every active AMR's cell and the route it will follow, and the candidate pickup
locations. Three sources:

* :func:`state_from_request`: from a live
  :class:`~warehouse_marl.core.DispatchRequest` of the simulator (what a DQN
  dispatcher does at every request; a few small array operations);
* :func:`sample_paper_state`: the paper's training episodes (paper, section 3.2);
* :class:`DesRequestStream`: consecutive real requests of simulator
  replications under a dispatching policy, on training seeds.

Also :func:`task_at_agent`: a request whose AMR already stands on a pickup needs no episode.

Numpy only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.request import DispatchRequest, std_task
from warehouse_marl.core.routing import route_table
from warehouse_marl.core.seeds import training_seeds
from warehouse_marl.core.sim import Simulation
from warehouse_marl.core.streams import draw_starts, generate_tasks


def _cells_array(name: str, values, wmap: WarehouseMap) -> np.ndarray:
    """``values`` as a read-only 1-D int64 array of passable flat cells; ValueError naming ``name``."""
    cells = np.asarray(values)
    if cells.ndim != 1 or (cells.size and not np.issubdtype(cells.dtype, np.integer)):
        raise ValueError(f"DispatchState.{name} must be a 1-D array of flat cell indices, got {cells!r}")
    cells = cells.astype(np.int64)
    if cells.size:
        if cells.min() < 0 or cells.max() >= wmap.num_cells:
            raise ValueError(f"DispatchState.{name}: cells must be in [0, {wmap.num_cells}), got {cells.tolist()}")
        blocked = cells[~wmap.passable[cells]]
        if blocked.size:
            raise ValueError(f"DispatchState.{name}: obstacle cell(s) {wmap.rc(blocked).tolist()} (row, col)")
    cells.setflags(write=False)
    return cells


@dataclass(frozen=True, eq=False)
class DispatchState:
    """Where one dispatching episode starts, and where the active AMRs will go.

    Cells are flat indices (``cell = row * width + col``); :meth:`from_cells`
    builds a state from ``(row, col)`` pairs.

    Attributes:
        map: The warehouse map.
        agent: Flat cell of the dispatching AMR.
        amr_cells: ``(num_active,) int64`` flat cells of the active AMRs (the
            other AMRs of the fleet) now.
        amr_routes: Per active AMR, ``(L,) int64`` the flat cells of its route
            ahead, in order, excluding its current cell; each cell a
            4-neighbour of the one before (the first of the current cell). An
            empty route: the AMR stays where it is.
        pickups: ``(num_pickups,) int64`` distinct flat cells of the candidate
            pickup locations; at least one.
        pickup_tasks: ``(num_pickups,) int64`` the task id of each pickup (the
            lowest, when several unassigned tasks share the cell), or ``None``
            for a state not built from a live request.

    Raises:
        ValueError: A field is malformed (the message names it): a cell off the
            map or on an obstacle, a route that jumps, repeated or no pickups.
    """

    map: WarehouseMap
    agent: int
    amr_cells: np.ndarray
    amr_routes: tuple[np.ndarray, ...]
    pickups: np.ndarray
    pickup_tasks: np.ndarray | None = None

    def __post_init__(self) -> None:
        wmap = self.map
        if not isinstance(wmap, WarehouseMap):
            raise ValueError(f"DispatchState.map must be a WarehouseMap, got {type(wmap).__name__}")
        if isinstance(self.agent, (bool, np.bool_)) or not isinstance(self.agent, (int, np.integer)):
            raise ValueError(f"DispatchState.agent must be a flat cell index (int), got {self.agent!r}")
        agent = int(self.agent)
        if not 0 <= agent < wmap.num_cells or not wmap.passable[agent]:
            raise ValueError(f"DispatchState.agent: cell {agent} is off the map or an obstacle")
        object.__setattr__(self, "agent", agent)
        amr_cells = _cells_array("amr_cells", self.amr_cells, wmap)
        object.__setattr__(self, "amr_cells", amr_cells)
        routes = tuple(self.amr_routes)
        if len(routes) != len(amr_cells):
            raise ValueError(
                f"DispatchState.amr_routes must have one route per active AMR ({len(amr_cells)}), got {len(routes)}"
            )
        checked = []
        for i, route in enumerate(routes):
            cells = _cells_array(f"amr_routes[{i}]", route, wmap)
            if cells.size:
                prev = np.concatenate(([amr_cells[i]], cells[:-1]))
                adjacent = (wmap.neighbours[prev] == cells[:, None]).any(axis=1)
                if not adjacent.all():
                    k = int(np.argmin(adjacent))
                    raise ValueError(
                        f"DispatchState.amr_routes[{i}]: step {k} jumps from {wmap.rc(prev[k]).tolist()} "
                        f"to {wmap.rc(cells[k]).tolist()}; a route moves one cell (N, S, W or E) at a time"
                    )
            checked.append(cells)
        object.__setattr__(self, "amr_routes", tuple(checked))
        pickups = _cells_array("pickups", self.pickups, wmap)
        if pickups.size == 0:
            raise ValueError("DispatchState.pickups must hold at least one pickup location")
        if np.unique(pickups).size != pickups.size:
            raise ValueError(f"DispatchState.pickups must be distinct, got {wmap.rc(pickups).tolist()}")
        object.__setattr__(self, "pickups", pickups)
        if self.pickup_tasks is not None:
            tasks = np.asarray(self.pickup_tasks).astype(np.int64)
            if tasks.shape != pickups.shape:
                raise ValueError(
                    f"DispatchState.pickup_tasks must have one task id per pickup ({pickups.size}), "
                    f"got shape {tasks.shape}"
                )
            tasks.setflags(write=False)
            object.__setattr__(self, "pickup_tasks", tasks)

    @property
    def num_active(self) -> int:
        """Active AMRs (the fleet minus the dispatching AMR)."""
        return len(self.amr_cells)

    @classmethod
    def from_cells(
        cls,
        wmap: WarehouseMap,
        agent: tuple[int, int],
        pickups: Sequence[tuple[int, int]],
        amrs: Sequence[Sequence[tuple[int, int]]] = (),
        pickup_tasks: Sequence[int] | None = None,
    ) -> DispatchState:
        """A state from ``(row, col)`` cells (tests, hand-made scenes).

        Args:
            wmap: The map.
            agent: The dispatching AMR's ``(row, col)``.
            pickups: ``(row, col)`` of each candidate pickup location.
            amrs: Per active AMR, its current ``(row, col)`` followed by the
                cells of its route ahead.
            pickup_tasks: Optional task id per pickup.
        """

        def flat(points) -> list[int]:
            out = []
            for p in points:
                r, c = (int(v) for v in p)
                if not (0 <= r < wmap.shape[0] and 0 <= c < wmap.shape[1]):
                    raise ValueError(f"cell {(r, c)} is not a (row, col) inside the {wmap.shape} map")
                out.append(wmap.cell(r, c))
            return out

        tracks = [flat(track) for track in amrs]
        if any(not track for track in tracks):
            raise ValueError("amrs: each active AMR needs at least its current (row, col)")
        return cls(
            map=wmap,
            agent=flat([agent])[0],
            amr_cells=np.array([t[0] for t in tracks], dtype=np.int64),
            amr_routes=tuple(np.array(t[1:], dtype=np.int64) for t in tracks),
            pickups=np.array(flat(pickups), dtype=np.int64),
            pickup_tasks=None if pickup_tasks is None else np.asarray(pickup_tasks, dtype=np.int64),
        )

    def start_pickup(self) -> int | None:
        """Index into :attr:`pickups` of a pickup under the dispatching AMR, or ``None``.

        Such a state needs no rollout (the pickup is reached in zero moves), so
        the env refuses it; a dispatcher takes that task directly.
        """
        hits = np.flatnonzero(self.pickups == self.agent)
        return int(hits[0]) if hits.size else None


def task_at_agent(request: DispatchRequest) -> int | None:
    """The lowest-id unassigned task whose pickup the requesting AMR stands on (no episode needed), or ``None``."""
    here = int(request.cells[request.amr])
    hits = np.flatnonzero(request.tasks.pickup_cells == here)
    return int(request.tasks.ids[hits[0]]) if len(hits) else None


def state_from_request(request: DispatchRequest) -> DispatchState:
    """The dispatching-agent episode for a live dispatch request of the simulator.

    The requesting AMR is the dispatching AMR; every other AMR of the fleet is
    an active AMR at its current cell with its remaining route
    (``request.routes``; an AMR that is loading, unloading, idle or parked has
    none and stays put). A traffic hold is ignored: a held AMR is taken to
    follow its route at once; at t = 0, AMRs served later at the same boundary
    have no route yet. The pickups are the distinct pickup cells of the
    unassigned tasks, each with the lowest task id at that cell.

    Cheap: a handful of small array operations and the state's validation.

    Args:
        request: The pending request (``sim.request``).

    Returns:
        The state; see :meth:`DispatchState.start_pickup` for the case where the
        requesting AMR already stands on a pickup.
    """
    wmap = request.map
    width = wmap.shape[1]
    amr = int(request.amr)
    others = [i for i in range(len(request.cells)) if i != amr]
    routes = tuple(
        request.routes[i][:, 0].astype(np.int64) * width + request.routes[i][:, 1] for i in others
    )
    cells, first = np.unique(request.tasks.pickup_cells, return_index=True)  # ids are sorted: first = lowest id
    return DispatchState(
        map=wmap,
        agent=int(request.cells[amr]),
        amr_cells=request.cells[others].astype(np.int64),
        amr_routes=routes,
        pickups=cells.astype(np.int64),
        pickup_tasks=request.tasks.ids[first].astype(np.int64),
    )


def pickup_weights(wmap: WarehouseMap, retrieval_prob: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Candidate pickup cells and the probability of each being drawn, as the DES draws pickups.

    A retrieval (probability ``retrieval_prob``) picks up at a uniformly drawn
    shelf location, a storage at a uniformly drawn dock location.

    Returns:
        ``cells``: ``(num_shelves + num_docks,) int64`` shelf then dock cells;
        ``probs``: ``(same,) float64`` summing to 1.
    """
    cells = np.concatenate([wmap.shelf_cells, wmap.dock_cells]).astype(np.int64)
    probs = np.concatenate([
        np.full(len(wmap.shelf_cells), retrieval_prob / len(wmap.shelf_cells)),
        np.full(len(wmap.dock_cells), (1.0 - retrieval_prob) / len(wmap.dock_cells)),
    ])
    if probs.sum() <= 0:
        raise ValueError(f"retrieval_prob={retrieval_prob} leaves no pickup location with positive probability")
    return cells, probs / probs.sum()


def sample_paper_state(
    wmap: WarehouseMap,
    num_active: int,
    rng: np.random.Generator,
    *,
    max_pickups: int = 15,
    retrieval_prob: float = 0.5,
    route_limit: int | None = None,
) -> DispatchState:
    """A training episode as the paper draws them (section 3.2).

    * The dispatching AMR and ``num_active`` active AMRs start on distinct
      random floor cells (``WarehouseMap.start_cells``, the DES's start cells).
    * Each active AMR gets one random task, drawn as the DES draws tasks
      (:func:`warehouse_marl.core.generate_tasks`: a retrieval, shelf to dock,
      with probability ``retrieval_prob``, else a storage, dock to shelf;
      locations uniform), and follows the shortest route to its pickup and on
      to its drop-off without pausing to load (ours: the paper gives the route
      only). Then it stays at the drop-off.
    * ``K`` pickup locations, ``K`` uniform in ``1 .. max_pickups`` (capped at
      the number of shelf and dock locations), distinct, drawn one after
      another without replacement with the DES's pickup probabilities
      (:func:`pickup_weights`: half shelf, half dock under the default
      ``retrieval_prob``; ours: the paper says only "shelf or dock").

    Args:
        wmap: The map.
        num_active: Active AMRs (fleet size minus one).
        rng: The episode's generator (the env's ``np_random``).
        max_pickups: Most pickup locations (the paper: 15).
        retrieval_prob: The DES's retrieval probability.
        route_limit: Keep only this many cells of each route (an episode of
            ``max_steps`` steps needs ``max_steps``); ``None`` keeps all.
    """
    table = route_table(wmap)
    starts = draw_starts(wmap, num_active + 1, rng)
    routes = []
    if num_active:
        tasks = generate_tasks(wmap, SimConfig(num_amrs=1, num_tasks=num_active, retrieval_prob=retrieval_prob), rng)
        for start, pick, drop in zip(starts[1:].tolist(), tasks.pickup_cells.tolist(), tasks.dropoff_cells.tolist()):
            cells = table.route(start, pick)
            if route_limit is None or len(cells) < route_limit:
                cells += table.route(pick, drop)
            routes.append(np.array(cells[:route_limit], dtype=np.int64))
    cells, probs = pickup_weights(wmap, retrieval_prob)
    num_pickups = int(rng.integers(1, min(max_pickups, len(cells)) + 1))
    pickups = rng.choice(cells, size=num_pickups, replace=False, p=probs)
    return DispatchState(
        map=wmap, agent=int(starts[0]), amr_cells=starts[1:], amr_routes=tuple(routes), pickups=pickups
    )


class DesRequestStream:
    """Episode states from consecutive real dispatch requests of simulator replications.

    Each replication runs on a training seed
    (:func:`warehouse_marl.core.seeds.training_seeds`, never an official
    or dev seed) drawn from the generator passed to :meth:`next_state`; every
    request is answered by ``policy`` (the DES goes on as that policy would run
    it, whatever the DQN does in the episode). A
    request whose AMR already stands on an unassigned task's pickup needs no
    rollout, so it is skipped. When a replication ends the next one starts.

    Args:
        wmap: The map.
        config: The simulation's rules and fleet.
        policy: A policy object (``policy(request) -> task | Decision``, e.g. ``make_policy("rollout")``), or
            ``"std"`` / ``None`` for STD (:func:`~warehouse_marl.core.sim.std_task`).
    """

    def __init__(self, wmap: WarehouseMap, config: SimConfig, policy: Callable | str | None = "std"):
        self.map = wmap
        self.config = config
        if policy is None or policy == "std":
            policy = std_task
        elif isinstance(policy, str):
            raise ValueError(
                f"policy {policy!r}: pass a policy object (warehouse_marl.make_policy({policy!r})); "
                "the core knows only 'std'"
            )
        if not callable(policy):
            raise ValueError(f"policy must be 'std' or a callable policy, got {policy!r}")
        self.policy = policy
        self.simulation: Simulation | None = None
        self._answer_pending = False

    def restart(self) -> None:
        """Drop the current replication; the next state comes from a fresh one (on a new seed)."""
        self.simulation = None
        self._answer_pending = False

    def _new_simulation(self, rng: np.random.Generator) -> Simulation:
        seed = training_seeds(1, start=int(rng.integers(0, 2**31)))[0]
        sim = Simulation(self.map, self.config, seed)
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset(np.random.default_rng(sim.policy_seed))
        return sim

    def next_state(self, rng: np.random.Generator) -> DispatchState:
        """The state of the next usable request (answering the previous one with the policy first)."""
        for _ in range(100_000):
            sim = self.simulation
            if sim is None or sim.request is None:
                self.simulation = self._new_simulation(rng)
                self._answer_pending = False
                continue
            if self._answer_pending:
                self._answer_pending = False
                sim.dispatch(self.policy(sim.request))
                continue
            self._answer_pending = True
            state = state_from_request(sim.request)
            if state.start_pickup() is None:
                return state
        raise RuntimeError(f"no dispatch request with a pickup away from the AMR on map {self.map.name!r}")


__all__ = [
    "DesRequestStream", "DispatchState", "pickup_weights", "sample_paper_state", "state_from_request", "task_at_agent",
]
