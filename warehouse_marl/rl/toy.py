"""A tiny grid env with the dispatching-agent env's spaces, for tests and benchmarks of the learning code.

It lets the DQN machinery be tested and timed without the warehouse: same
observation space (``Box(0, 255, (4, 110, 110), uint8)``, 4 stacked frames) and
action space (``Discrete(4)``: N, S, W, E), the paper's reward values, and a
step cost of microseconds.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

__all__ = ["GoalGridEnv", "goal_grid_expert"]

# (row, col) change per action: N, S, W, E.
MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)], dtype=np.int64)  # (4, 2)
EMPTY, GOAL, AGENT = 0, 128, 255


class GoalGridEnv(gym.Env):
    """Walk to a goal cell on a small grid, seen as a 4-frame stack of 110 x 110 images.

    ## Description

    A stand-in for ``warehouse_marl/Dispatch-*`` in tests and benchmarks: a
    ``grid_size`` x ``grid_size`` grid drawn with square blocks of
    ``110 // grid_size`` pixels (the rest of the 110 x 110 image is empty), one
    agent and one goal cell. The optimal policy walks the Manhattan distance.

    ## Action Space

    ``Discrete(4)``: 0 north (row - 1), 1 south, 2 west (col - 1), 3 east.

    ## Observation Space

    ``Box(0, 255, (4, 110, 110), uint8)``: the last 4 frames, oldest first;
    pixels are 0 empty, 128 goal, 255 agent. At reset the stack holds 4 copies
    of the first frame.

    ## Rewards

    The paper's values: -0.05 for a move, -0.5 for a move off the grid (the
    agent stays), +2.5 for reaching the goal.

    ## Starting State

    Agent and goal on distinct uniformly drawn cells (the env's generator).

    ## Episode End

    Termination on reaching the goal; truncation after ``max_steps`` steps.

    ## Arguments

    - ``grid_size``: cells per side, 2..110 (5 by default).
    - ``max_steps``: the time limit (20 by default).

    ## Version History

    - v0: first version.
    """

    metadata = {"render_modes": []}

    def __init__(self, grid_size: int = 5, max_steps: int = 20) -> None:
        if not 2 <= int(grid_size) <= 110:
            raise ValueError(f"grid_size must be in [2, 110], got {grid_size}")
        if int(max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self.grid_size = int(grid_size)
        self.max_steps = int(max_steps)
        self.block = 110 // self.grid_size
        self.observation_space = spaces.Box(0, 255, (4, 110, 110), np.uint8)
        self.action_space = spaces.Discrete(4)
        self.agent = np.zeros(2, dtype=np.int64)  # (2,) (row, col)
        self.goal = np.zeros(2, dtype=np.int64)  # (2,) (row, col)
        self.frames = np.zeros((4, 110, 110), dtype=np.uint8)  # (4, 110, 110) oldest first
        self.steps = 0

    def _frame(self) -> np.ndarray:
        cells = np.zeros((self.grid_size, self.grid_size), dtype=np.uint8)  # (grid, grid)
        cells[tuple(self.goal)] = GOAL
        cells[tuple(self.agent)] = AGENT
        frame = np.zeros((110, 110), dtype=np.uint8)  # (110, 110)
        size = self.grid_size * self.block
        frame[:size, :size] = np.repeat(np.repeat(cells, self.block, axis=0), self.block, axis=1)
        return frame

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Draw agent and goal cells; return the observation and ``{"distance": Manhattan distance}``."""
        super().reset(seed=seed)
        cells = self.np_random.choice(self.grid_size**2, size=2, replace=False)
        self.agent = np.array(divmod(int(cells[0]), self.grid_size), dtype=np.int64)
        self.goal = np.array(divmod(int(cells[1]), self.grid_size), dtype=np.int64)
        self.steps = 0
        self.frames[:] = self._frame()
        return self.frames.copy(), {"distance": int(np.abs(self.goal - self.agent).sum())}

    def step(self, action: int):
        """Move one cell; see the class docstring for rewards and episode end."""
        if not self.action_space.contains(action):
            raise ValueError(f"action must be in 0..3 (N, S, W, E), got {action!r}")
        target = self.agent + MOVES[int(action)]
        if np.all((target >= 0) & (target < self.grid_size)):
            self.agent = target
            reward = -0.05
        else:
            reward = -0.5
        self.steps += 1
        terminated = bool(np.array_equal(self.agent, self.goal))
        if terminated:
            reward = 2.5
        truncated = not terminated and self.steps >= self.max_steps
        self.frames[:-1] = self.frames[1:]
        self.frames[-1] = self._frame()
        info = {"distance": int(np.abs(self.goal - self.agent).sum()), "is_success": terminated}
        return self.frames.copy(), reward, terminated, truncated, info


def goal_grid_expert(env: gym.Env, obs: np.ndarray, info: dict[str, Any]) -> int:
    """The shortest-path action for :class:`GoalGridEnv`: close the row gap first, then the column gap."""
    grid = env.unwrapped
    row_gap, col_gap = (int(g) for g in grid.goal - grid.agent)
    if row_gap:
        return 0 if row_gap < 0 else 1
    return 2 if col_gap < 0 else 3
