"""One episode of the paper's dispatching-agent view as plain numpy: the rules of a step (paper, section 3).

A :class:`DispatchEpisode` starts from a :class:`~warehouse_marl.core.dispatch_state.DispatchState` and moves
the dispatching AMR one cell per :meth:`~DispatchEpisode.step` while every active AMR follows its known route;
it scores the step by :class:`~warehouse_marl.core.config.DispatchRules` and ends it on a pickup, a conflict or
the step limit. The experts (shortest path, conflict-free, space-time planner) act in it. The Gymnasium
:class:`~warehouse_marl.envs.dispatch.DispatchEnv` drives one and adds frames; the ``planner`` dispatchers
drive one directly, without gymnasium.

Python lists where the step loop reads single entries (faster than numpy scalar indexing on 2-4 AMRs).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from warehouse_marl.core.config import PAPER_DISPATCH, DispatchRules
from warehouse_marl.core.dispatch_state import DispatchState
from warehouse_marl.core.experts import expert_action, nearest_pickup_field, plan_episode
from warehouse_marl.core.grid import WarehouseMap

OUTCOMES = ("success", "conflict", "timeout")
"""How an episode ends: a pickup reached, an active AMR met, or ``max_steps`` steps without either."""


class StepResult(NamedTuple):
    """What one :meth:`DispatchEpisode.step` did.

    Attributes:
        reward: The step's reward (:class:`DispatchRules`).
        terminated: A pickup was reached or a conflict happened.
        truncated: ``max_steps`` steps passed without either.
        outcome: ``"success"``, ``"conflict"`` or ``"timeout"`` once the episode ended, else ``None``.
    """

    reward: float
    terminated: bool
    truncated: bool
    outcome: str | None


class _GridLists:
    """A map's neighbour table and cell rows/cols as Python lists (shared by every episode on the map)."""

    def __init__(self, wmap: WarehouseMap):
        self.neighbours = [tuple(n) for n in wmap.neighbours.tolist()]  # per cell, N S W E, -1 = blocked
        self.rows = wmap.rows.tolist()
        self.cols = wmap.cols.tolist()


_GRIDS: dict[tuple[str, tuple[int, int]], _GridLists] = {}


def _grid_lists(wmap: WarehouseMap) -> _GridLists:
    key = (wmap.sha256, wmap.shape)
    grid = _GRIDS.get(key)
    if grid is None:
        grid = _GRIDS[key] = _GridLists(wmap)
    return grid


def trajectories(state: DispatchState, steps: int) -> np.ndarray:
    """``(steps + 1, num_active) int64`` each active AMR's flat cell at steps 0..steps.

    An AMR follows its route one cell a step and stays on its last cell once the route ends (an empty route:
    it stays where it is).
    """
    traj = np.empty((steps + 1, state.num_active), dtype=np.int64)
    for i in range(state.num_active):
        route = state.amr_routes[i][:steps]
        traj[0, i] = state.amr_cells[i]
        traj[1 : 1 + len(route), i] = route
        traj[1 + len(route) :, i] = route[-1] if len(route) else state.amr_cells[i]
    return traj


class DispatchEpisode:
    """The dispatching AMR walking to a candidate pickup among active AMRs that follow their routes.

    Per step (the paper's rewards by default, :class:`DispatchRules`), after the dispatching AMR and every
    active AMR have moved one cell:

    * ``reward_conflict`` (-2.5), conflict, ends the episode: the dispatching AMR and an active AMR are on the
      same cell, or they swapped cells. Wins over every reward below.
    * ``reward_pickup`` (+2.5), success, ends the episode: the dispatching AMR moved onto a candidate pickup.
    * ``reward_obstacle`` (-0.5): the move was into an obstacle or off the map; the AMR stays where it was.
    * ``reward_move`` (-0.05): any other move. Following an active AMR into the cell it just left is not a
      conflict.
    * minus ``near_penalty`` (ours; 0 by default) when the step ends within ``traffic_radius_ft`` of an active AMR.

    After ``max_steps`` steps without an end the episode is truncated (``"timeout"``). AMRs sharing a cell at
    the start is not a conflict; only the positions after a step count.

    A pass (the paper's "traffic", Figure 3): after a step, the dispatching AMR is closer than
    ``traffic_radius_ft`` (Euclidean between cell centres) to an active AMR it was not that close to after the
    previous step (or at the start); a pair counts again only after separating.

    Args:
        state: Where the episode starts (refused if the dispatching AMR already stands on a pickup).
        rules: The rewards, limits and radius.

    Raises:
        ValueError: The dispatching AMR already stands on a pickup (no episode needed).
    """

    def __init__(self, state: DispatchState, rules: DispatchRules = PAPER_DISPATCH):
        if state.start_pickup() is not None:
            raise ValueError(
                f"the dispatching AMR already stands on pickup {state.map.rc(state.agent).tolist()}; "
                "such a request needs no rollout (dispatch that task directly)"
            )
        self.state = state
        self.map = state.map
        self.rules = rules
        self._grid = _grid_lists(state.map)
        self.trajectories = trajectories(state, rules.max_steps)  # (max_steps + 1, num_active) int64
        self._traj = [tuple(row) for row in self.trajectories.tolist()]
        self._radius2 = rules.traffic_radius_ft**2
        self._num_actions = rules.num_actions
        self.agent = state.agent
        self.t = 0
        self.obstacle_hits = 0
        self.traffic = 0
        self.path = [state.agent]
        self.outcome: str | None = None
        self._field: np.ndarray | None = None
        self._plans: dict[float, Any] = {}
        self._pickup_index = {cell: i for i, cell in enumerate(state.pickups.tolist())}
        rows, cols = self._grid.rows, self._grid.cols
        ar, ac = rows[state.agent], cols[state.agent]
        self._contact = [
            (rows[c] - ar) ** 2 + (cols[c] - ac) ** 2 < self._radius2 for c in self._traj[0]
        ]  # start contacts are not passes

    @property
    def done(self) -> bool:
        """Whether the episode has ended."""
        return self.outcome is not None

    @property
    def amr_cells(self) -> tuple[int, ...]:
        """Flat cells of the active AMRs now."""
        return self._traj[self.t]

    def active_cells_at(self, step: int) -> tuple[int, ...]:
        """Flat cells of the active AMRs at step ``step`` (clamped to the episode; the routes are known)."""
        return self._traj[min(max(int(step), 0), len(self._traj) - 1)]

    @property
    def field(self) -> np.ndarray:
        """``(num_cells,) int64`` grid steps from each cell to the nearest candidate pickup (computed once)."""
        if self._field is None:
            self._field = nearest_pickup_field(self.map, self.state.pickups)
        return self._field

    def step(self, action: int) -> StepResult:
        """Move the dispatching AMR (0..3: N, S, W, E) and every active AMR one cell; score the step.

        Raises:
            ValueError: ``action`` is not 0..3.
            RuntimeError: The episode has ended.
        """
        a = int(action)
        if not 0 <= a < self._num_actions:
            raise ValueError(f"action must be 0 (N), 1 (S), 2 (W) or 3 (E), got {action!r}")
        if self.outcome is not None:
            raise RuntimeError("DispatchEpisode.step: the episode has ended")
        rules = self.rules
        t = self.t = self.t + 1
        old = self.agent
        new = self._grid.neighbours[old][a]
        traj = self._traj
        amrs = traj[t]
        if new < 0:
            new = old
            self.obstacle_hits += 1
            reward = rules.reward_obstacle
        else:
            self.path.append(new)
            reward = rules.reward_move
        self.agent = new
        # Conflict: same cell after the step, or a swap (the active AMR came from `new` to `old`).
        conflict = new in amrs
        if not conflict and new != old and old in amrs:
            conflict = any(p == new and c == old for p, c in zip(traj[t - 1], amrs))
        # Passes: new contacts within the traffic radius.
        rows, cols = self._grid.rows, self._grid.cols
        ar, ac = rows[new], cols[new]
        contact, radius2 = self._contact, self._radius2
        near = False
        for i, c in enumerate(amrs):
            dr, dc = rows[c] - ar, cols[c] - ac
            close = dr * dr + dc * dc < radius2
            if close and not contact[i]:
                self.traffic += 1
            contact[i] = close
            near = near or close
        terminated, outcome = False, None
        if conflict:
            reward, terminated, outcome = rules.reward_conflict, True, "conflict"
        elif new in self._pickup_index:
            reward, terminated, outcome = rules.reward_pickup, True, "success"
        if near and rules.near_penalty:
            reward -= rules.near_penalty
        truncated = not terminated and t >= rules.max_steps
        if truncated:
            outcome = "timeout"
        self.outcome = outcome
        return StepResult(reward, terminated, truncated, outcome)

    def final_info(self) -> dict[str, Any]:
        """The ended episode's summary (the env's final ``info``).

        Keys: ``outcome``, ``is_success``, ``steps``, ``obstacle_hits``, ``traffic`` (passes), ``path``
        (``(row, col)`` cells the dispatching AMR occupied from its start, one per cell entered: waypoints for
        a ``Decision``), ``pickup`` (the ``(row, col)`` reached, or ``None``), ``pickup_index`` (into
        ``state.pickups``) and ``task`` (that pickup's task id for a state from a live request, else ``None``).
        """
        rows, cols = self._grid.rows, self._grid.cols
        outcome = self.outcome
        index = self._pickup_index.get(self.agent) if outcome == "success" else None
        tasks = self.state.pickup_tasks
        return {
            "outcome": outcome,
            "is_success": outcome == "success",
            "steps": self.t,
            "obstacle_hits": self.obstacle_hits,
            "traffic": self.traffic,
            "path": [(rows[c], cols[c]) for c in self.path],
            "pickup": None if index is None else (rows[self.agent], cols[self.agent]),
            "pickup_index": index,
            "task": None if index is None or tasks is None else int(tasks[index]),
        }

    # ----------------------------------------------------------------- experts
    def conflict_free_moves(self) -> np.ndarray:
        """Which of the actions (N, S, W, E) would not end the next step in a conflict, as a ``(4,) bool`` array.

        A move conflicts when it ends on an active AMR's next cell or swaps cells with one (bumping into an
        obstacle counts as staying put): the test :meth:`step` applies, one step ahead, exact because the
        active AMRs' routes are known.
        """
        here = self.agent
        now, nxt = self.active_cells_at(self.t), self.active_cells_at(self.t + 1)
        free = np.ones(self._num_actions, dtype=bool)
        for action in range(self._num_actions):
            target = int(self.map.neighbours[here, action])
            target = here if target < 0 else target
            free[action] = target not in nxt and not any(a == target and b == here for a, b in zip(now, nxt))
        return free

    def expert_action(self) -> int:
        """The shortest-path expert: the first move, in the order N, S, W, E, one step closer to the nearest
        pickup; it ignores active AMRs (:func:`~warehouse_marl.core.experts.expert_action`)."""
        return expert_action(self.map, self.agent, self.field)

    def safe_expert_action(self) -> int:
        """The shortest-path expert, but never into a conflict (ours, for demonstrations).

        Among the moves that do not end on an active AMR's next cell or swap cells with one, the one leaving
        the agent closest to the nearest pickup (ties in the order N, S, W, E); bumping into an obstacle counts
        as staying put. If every move conflicts, the plain expert's move.
        """
        plain = self.expert_action()
        field, here = self.field, self.agent
        free = self.conflict_free_moves()
        best, best_dist = None, None
        for action in range(self._num_actions):
            target = int(self.map.neighbours[here, action])
            target = here if target < 0 else target
            if not free[action] or field[target] < 0:
                continue
            if best is None or field[target] < best_dist:
                best, best_dist = action, field[target]
        return plain if best is None else best

    def planner_action(self, near_penalty: float = 0.0) -> int:
        """The planner expert (ours): the best conflict-free move now.

        :func:`~warehouse_marl.core.experts.plan_episode` finds, by backward induction over (step, cell), the
        path to a pickup with the best return under the rules that meets no active AMR and fits in the steps
        left, paying ``near_penalty`` (reward units, as ``rules.near_penalty``) per step ending within the
        traffic radius of an active AMR. Planned once per episode and ``near_penalty``. When no such path is
        left, the safe expert's move.
        """
        key = float(near_penalty)
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = plan_episode(self.map, self.trajectories, self.state.pickups,
                                                   near_penalty=key, rules=self.rules)
        action = plan.action(self.t, self.agent)
        return self.safe_expert_action() if action is None else action


__all__ = ["OUTCOMES", "DispatchEpisode", "StepResult", "trajectories"]
