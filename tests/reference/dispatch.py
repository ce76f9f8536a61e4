"""The paper's dispatching-agent env, re-implemented plainly from ``DispatchEnv``'s docstring.

:class:`ReferenceDispatch` keeps the agent and the active AMRs as ``(row, col)``
tuples, draws every frame pixel by pixel and checks conflicts and passes with
plain loops; ``tests/test_dispatch_env.py`` runs it beside the fast env and
asserts identical observations, rewards and endings every step.
"""

from __future__ import annotations

import numpy as np

from tests.reference.bfs import MOVES, distances_from
from warehouse_marl.core import OBSTACLE
from warehouse_marl.envs.dispatch import (
    PIXEL_ACTIVE_AMR,
    PIXEL_AGENT,
    PIXEL_EMPTY,
    PIXEL_OBSTACLE,
    PIXEL_PICKUP,
    REWARD_CONFLICT,
    REWARD_MOVE,
    REWARD_OBSTACLE,
    REWARD_PICKUP,
)


class ReferenceDispatch:
    """The env's rules re-implemented plainly from its docstring, for checking the fast env."""

    def __init__(self, state, view, frame_shape, num_frames, max_steps, route_horizon=0, distance_channel=False):
        wmap = state.map
        self.route_horizon, self.distance_channel = route_horizon, distance_channel
        self.kinds = wmap.kinds
        self.height, self.width = wmap.shape
        self.view, self.frame_shape, self.max_steps = view, frame_shape, max_steps
        to_rc = lambda cell: divmod(int(cell), self.width)  # noqa: E731
        self.agent = to_rc(state.agent)
        self.tracks = [[to_rc(c)] + [to_rc(x) for x in route] for c, route in zip(state.amr_cells, state.amr_routes)]
        self.pickups = [to_rc(p) for p in state.pickups]
        self.dist = distances_from(wmap, self.pickups)
        self.t = self.hits = self.passes = 0
        self.path = [self.agent]
        self.contact = [self.close(self.amr(i)) for i in range(len(self.tracks))]
        self.frames = [self.render()] * num_frames

    def amr(self, i, t=None):
        track = self.tracks[i]
        return track[min(self.t if t is None else t, len(track) - 1)]

    def close(self, cell):
        return (cell[0] - self.agent[0]) ** 2 + (cell[1] - self.agent[1]) ** 2 < 16

    def render(self):
        fh, fw = self.frame_shape
        frame = np.full((fh, fw), PIXEL_OBSTACLE, dtype=np.uint8)
        if self.view == "global":
            oy, ox = 0, 0
        else:
            oy, ox = fh // 2 - self.agent[0], fw // 2 - self.agent[1]

        def put(cell, value):
            y, x = cell[0] + oy, cell[1] + ox
            if 0 <= y < fh and 0 <= x < fw:
                frame[y, x] = value

        rows, cols = np.mgrid[0 : self.height, 0 : self.width]
        ys, xs = rows + oy, cols + ox
        inside = (ys >= 0) & (ys < fh) & (xs >= 0) & (xs < fw)
        frame[ys[inside], xs[inside]] = np.where(self.kinds == OBSTACLE, PIXEL_OBSTACLE, PIXEL_EMPTY)[inside]
        for p in self.pickups:
            put(p, PIXEL_PICKUP)
        for i in range(len(self.tracks)):
            put(self.amr(i), PIXEL_ACTIVE_AMR)
        put(self.agent, PIXEL_AGENT)
        return frame

    def route_frame(self):
        """Each active AMR's cell k = 1..L steps ahead (at most the last step) at 256 - 8k, the brightest kept."""
        fh, fw = self.frame_shape
        oy, ox = (0, 0) if self.view == "global" else (fh // 2 - self.agent[0], fw // 2 - self.agent[1])
        frame = np.zeros((fh, fw), dtype=np.uint8)
        for k in range(1, self.route_horizon + 1):
            for i in range(len(self.tracks)):
                r, c = self.amr(i, min(self.t + k, self.max_steps))
                if 0 <= r + oy < fh and 0 <= c + ox < fw:
                    frame[r + oy, c + ox] = max(frame[r + oy, c + ox], 256 - 8 * k)
        return frame

    def distance_frame(self):
        """255 - grid steps to the nearest pickup (at least 1) on cells that reach one, else 0."""
        fh, fw = self.frame_shape
        oy, ox = (0, 0) if self.view == "global" else (fh // 2 - self.agent[0], fw // 2 - self.agent[1])
        frame = np.zeros((fh, fw), dtype=np.uint8)
        for (r, c), d in self.dist.items():
            if 0 <= r + oy < fh and 0 <= c + ox < fw:
                frame[r + oy, c + ox] = max(255 - d, 1)
        return frame

    def observation(self):
        frames = self.frames + ([self.route_frame()] if self.route_horizon else [])
        return np.stack(frames + ([self.distance_frame()] if self.distance_channel else []))

    def step(self, action):
        self.t += 1
        old = self.agent
        r, c = old[0] + MOVES[action][0], old[1] + MOVES[action][1]
        if 0 <= r < self.height and 0 <= c < self.width and self.kinds[r, c] != OBSTACLE:
            self.agent = (r, c)
            self.path.append(self.agent)
            reward = REWARD_MOVE
        else:
            self.hits += 1
            reward = REWARD_OBSTACLE
        conflict = False
        for i in range(len(self.tracks)):
            now, before = self.amr(i), self.amr(i, self.t - 1)
            if now == self.agent or (self.agent != old and now == old and before == self.agent):
                conflict = True
            close = self.close(now)
            self.passes += close and not self.contact[i]
            self.contact[i] = close
        outcome = None
        if conflict:
            reward, outcome = REWARD_CONFLICT, "conflict"
        elif self.agent in self.pickups:
            reward, outcome = REWARD_PICKUP, "success"
        elif self.t >= self.max_steps:
            outcome = "timeout"
        self.frames = self.frames[1:] + [self.render()]
        return self.observation(), reward, outcome in ("conflict", "success"), outcome == "timeout", outcome
