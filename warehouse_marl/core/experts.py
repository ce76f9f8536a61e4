"""The dispatching-agent view's experts: the shortest-path expert and the space-time planner (ours).

Both act in a :class:`~warehouse_marl.core.dispatch_episode.DispatchEpisode`; the DQN's demonstrations and
labels come from them, and the ``planner`` dispatchers drive episodes with the planner. Numpy only.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from warehouse_marl.core.config import PAPER_DISPATCH, DispatchRules
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.routing import UNREACHABLE, bfs_fields, route_table

_INT64_MAX = np.iinfo(np.int64).max


def nearest_pickup_field(wmap: WarehouseMap, pickups: np.ndarray) -> np.ndarray:
    """``(num_cells,) int64`` grid steps from every cell to its nearest pickup (-1: none reachable).

    Shelf and dock pickups use the map's precomputed distance fields (one
    gather and a minimum); other cells get a BFS.
    """
    table = route_table(wmap)
    pickups = np.asarray(pickups, dtype=np.int64)
    index = table.target_index[pickups]
    if table.dense and (index >= 0).all():
        fields = table.target_dist[index]
    else:
        fields = bfs_fields(wmap, pickups)[0]
    field = np.where(fields == UNREACHABLE, _INT64_MAX, fields.astype(np.int64)).min(axis=0)
    field[field == _INT64_MAX] = UNREACHABLE
    return field


def expert_action(wmap: WarehouseMap, cell: int, field: np.ndarray) -> int:
    """The shortest-path expert: the first move of a shortest route to the nearest pickup.

    Among the moves N, S, W, E (actions 0..3), in that order, the first onto a
    passable cell one step closer to the nearest pickup (``field`` from
    :func:`nearest_pickup_field`). It avoids nothing: active AMRs are ignored,
    so it can run into one. Followed from a cell ``d`` steps from the nearest
    pickup it reaches a pickup in exactly ``d`` moves, never hitting an
    obstacle. The tie-break matches the simulator's routes.

    Raises:
        ValueError: ``cell`` is on a pickup (no move needed) or no pickup is reachable.
    """
    cell = int(cell)
    dist = int(field[cell])
    if dist <= 0:
        reason = "is on a pickup" if dist == 0 else "cannot reach any pickup"
        raise ValueError(f"expert_action: cell {wmap.rc(cell).tolist()} {reason}")
    for action, nbr in enumerate(wmap.neighbours[cell].tolist()):
        if nbr >= 0 and field[nbr] == dist - 1:
            return action
    raise AssertionError("a BFS distance field always has a closer neighbour")  # pragma: no cover


PLAN_MOVE_COST = PAPER_DISPATCH.in_moves(PAPER_DISPATCH.reward_move)
"""Planner cost of a move onto a free cell: 1 (the paper's -0.05 is the unit)."""
PLAN_BUMP_COST = PAPER_DISPATCH.in_moves(PAPER_DISPATCH.reward_obstacle)
"""Planner cost of a move into an obstacle, staying put: 10 (the paper's -0.5 in units of -0.05)."""
PLAN_UNREACHABLE = np.float32(np.inf)
"""Cost-to-go of a (step, cell) from which no pickup can be reached without a conflict in time."""


class Plan(NamedTuple):
    """The best conflict-free moves of a dispatching episode (:func:`plan_episode`).

    Attributes:
        costs: ``(T + 1, num_cells) float32`` cost to reach a pickup from each
            cell at each step (:data:`PLAN_UNREACHABLE` where impossible; row
            ``T``, the last step, is all unreachable).
        actions: ``(T, num_cells) int8`` the best move from each cell at each
            step (ties to the first of N, S, W, E); -1 where unreachable.
    """

    costs: np.ndarray
    actions: np.ndarray

    def action(self, step: int, cell: int) -> int | None:
        """The planned move at ``step`` from ``cell``, or ``None`` when no conflict-free path is left."""
        if not 0 <= step < len(self.actions):
            return None
        action = int(self.actions[step, cell])
        return None if action < 0 else action


def plan_episode(
    wmap: WarehouseMap,
    trajectories: np.ndarray,
    pickups: np.ndarray,
    near_penalty: float = 0.0,
    near_radius: float | None = None,
    rules: DispatchRules = PAPER_DISPATCH,
) -> Plan:
    """The planner expert (ours): best paths to a pickup by backward induction in space-time.

    The active AMRs' cells at every step are known in advance
    (``trajectories``), so the best conflict-free path to a pickup is a
    shortest path in the (step, cell) graph: from step ``t`` at cell ``c``,
    action ``a`` leads to ``n = neighbours[c, a]`` (``c`` itself when that is
    an obstacle or off the map) at step ``t + 1``, and is forbidden when an
    active AMR is on ``n`` at ``t + 1`` or moves from ``n`` to ``c`` (the
    episode's conflict rules). Reaching a pickup ends the path. A move costs
    1, a bump ``rules.in_moves(rules.reward_obstacle)`` (10 under the paper's
    rewards: :data:`PLAN_MOVE_COST`, :data:`PLAN_BUMP_COST`), plus ``near_penalty`` (in moves:
    ``rules.penalty_in_moves(near_penalty)``) when the step ends closer than
    ``near_radius`` (feet, cell centres) to an active AMR (a stand-in for
    traffic). No path is longer than ``T = len(trajectories) - 1`` steps.
    With ``near_penalty = 0`` the plan maximises the paper's return among the
    paths that succeed. About 100 vectorised steps: a few milliseconds.

    Args:
        wmap: The map.
        trajectories: ``(T + 1, K) int`` flat cell of each active AMR at steps 0..T.
        pickups: Flat cells of the candidate pickups.
        near_penalty: The reward subtracted per step ending near an active AMR (>= 0), as the env's
            ``near_penalty``.
        near_radius: What "near" means, in feet; default ``rules.traffic_radius_ft``.
        rules: The rewards the costs derive from.
    """
    traj = np.asarray(trajectories, dtype=np.int64)
    if traj.ndim != 2 or len(traj) < 1:
        raise ValueError(f"plan_episode: trajectories must be (T + 1, K), got shape {traj.shape}")
    if not near_penalty >= 0:
        raise ValueError(f"plan_episode: near_penalty must be >= 0, got {near_penalty}")
    near_cost = rules.penalty_in_moves(near_penalty)  # in moves
    if near_radius is None:
        near_radius = rules.traffic_radius_ft
    move_cost, bump_cost = np.float32(1.0), np.float32(rules.in_moves(rules.reward_obstacle))
    steps, num_cells = len(traj) - 1, wmap.num_cells
    height, width = wmap.shape
    targets = np.where(wmap.neighbours >= 0, wmap.neighbours, np.arange(num_cells)[:, None])  # (num_cells, 4)
    base = np.where(wmap.neighbours >= 0, move_cost, bump_cost).astype(np.float32)  # (num_cells, 4)
    is_pickup = np.zeros(num_cells, dtype=bool)
    is_pickup[np.asarray(pickups, dtype=np.int64)] = True
    reach = int(np.ceil(near_radius))
    dr, dc = np.mgrid[-reach : reach + 1, -reach : reach + 1]
    close = dr**2 + dc**2 < near_radius**2
    offsets = np.stack([dr[close], dc[close]], axis=1)  # (M, 2) cells nearer than near_radius
    costs = np.full((steps + 1, num_cells), PLAN_UNREACHABLE, dtype=np.float32)
    actions = np.full((steps, num_cells), -1, dtype=np.int8)
    for t in range(steps - 1, -1, -1):
        after = np.where(is_pickup, np.float32(0.0), costs[t + 1])  # (num_cells,) cost-to-go once there at t + 1
        if near_cost > 0 and traj.shape[1]:
            rows, cols = np.divmod(traj[t + 1], width)
            r = (rows[:, None] + offsets[None, :, 0]).ravel()
            c = (cols[:, None] + offsets[None, :, 1]).ravel()
            ok = (r >= 0) & (r < height) & (c >= 0) & (c < width)
            near = np.zeros(num_cells, dtype=bool)
            near[r[ok] * width + c[ok]] = True
            after = after + np.float32(near_cost) * near
        step_cost = base + after[targets]  # (num_cells, 4)
        occupied = np.zeros(num_cells, dtype=bool)
        occupied[traj[t + 1]] = True
        step_cost[occupied[targets]] = PLAN_UNREACHABLE
        for before, now in zip(traj[t].tolist(), traj[t + 1].tolist()):
            if before != now:  # from `now`, a move onto `before` would swap cells with that AMR
                step_cost[now, targets[now] == before] = PLAN_UNREACHABLE
        best = step_cost.argmin(axis=1)
        costs[t] = step_cost[np.arange(num_cells), best]
        actions[t] = np.where(np.isfinite(costs[t]), best, -1)
    return Plan(costs, actions)


__all__ = ["PLAN_BUMP_COST", "PLAN_MOVE_COST", "PLAN_UNREACHABLE", "Plan", "expert_action", "nearest_pickup_field",
           "plan_episode"]
