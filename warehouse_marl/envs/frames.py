"""The dispatching-agent view's observation: stacked frames and the extra channels (numpy only).

:class:`FrameEncoder` draws a :class:`~warehouse_marl.core.dispatch_episode.DispatchEpisode` as the image the
paper's DQN sees (pixel values below), in the global view (the whole floor) or the egocentric one (the same
window re-centred on the dispatching AMR), and keeps the last ``num_frames`` frames. Two optional channels
(ours) follow the frames: the active AMRs' routes ahead and the distance to the nearest pickup.

Speed: the static background of each map is drawn once (for the egocentric view a padded background, so a
window is one slice), the frame stack is a ring of frames, and a step draws only the few AMR pixels; the
observation is one gather of the ring into a fresh array. ``benchmarks/dispatch_speed.py`` measures it.
"""

from __future__ import annotations

import numpy as np

from warehouse_marl.core import OBSTACLE, WarehouseMap
from warehouse_marl.core.dispatch_episode import DispatchEpisode

VIEWS = ("global", "egocentric")
"""The two views: the whole floor (the paper's), or the same window centred on the dispatching AMR (ours)."""

PIXEL_EMPTY = 0
"""Empty space: floor, and shelf or dock locations that are not candidate pickups."""
PIXEL_OBSTACLE = 64
"""Obstacles (racks, walls, clutter) and, in the egocentric view and in padding, everything off the map."""
PIXEL_PICKUP = 128
"""Candidate pickup locations (the unassigned tasks' pickups)."""
PIXEL_ACTIVE_AMR = 192
"""Active AMRs (every AMR of the fleet but the dispatching one)."""
PIXEL_AGENT = 255
"""The dispatching AMR."""

ROUTE_PIXEL_STEP = 8
"""Route channel (``route_horizon > 0``, ours): an active AMR's cell ``k`` steps ahead is ``256 - 8 * k``."""
MAX_ROUTE_HORIZON = 31
"""The longest ``route_horizon``: 31 steps ahead is the dimmest route pixel, 8."""

DISTANCE_PIXEL_MAX = 255
"""Distance channel (``distance_channel=True``, ours): ``d`` steps from the nearest pickup is ``max(255 - d, 1)``."""


def observation_channels(num_frames: int, route_horizon: int = 0, distance_channel: bool = False) -> int:
    """Channels of an observation: the frames, then the route and distance channels if on."""
    return num_frames + (1 if route_horizon else 0) + (1 if distance_channel else 0)


class _Background:
    """A map's static pixels for one (view, frame shape), shared by every encoder on them."""

    def __init__(self, wmap: WarehouseMap, view: str, frame_shape: tuple[int, int]):
        height, width = wmap.shape
        fh, fw = frame_shape
        map_pixels = np.where(wmap.kinds == OBSTACLE, PIXEL_OBSTACLE, PIXEL_EMPTY).astype(np.uint8)
        if view == "global":
            # The map at the top-left of the frame; any rest of the frame is obstacle padding.
            background = np.full((fh, fw), PIXEL_OBSTACLE, dtype=np.uint8)
            background[:height, :width] = map_pixels
            self.pixel_array = (wmap.rows * fw + wmap.cols).astype(np.int64)  # (num_cells,) flat pixel of each cell
            self.pixels = self.pixel_array.tolist()
        else:
            # The map at offset (fh // 2, fw // 2) in obstacle padding: the window centred on (row, col)
            # is background[row:row + fh, col:col + fw].
            background = np.full((height + fh - 1, width + fw - 1), PIXEL_OBSTACLE, dtype=np.uint8)
            background[fh // 2 : fh // 2 + height, fw // 2 : fw // 2 + width] = map_pixels
            self.pixel_array = None
            self.pixels = None
        background.setflags(write=False)
        self.pixels_static = background
        self.rows = wmap.rows.tolist()
        self.cols = wmap.cols.tolist()


_BACKGROUNDS: dict[tuple[str, tuple[int, int], str, tuple[int, int]], _Background] = {}


def _background(wmap: WarehouseMap, view: str, frame_shape: tuple[int, int]) -> _Background:
    key = (wmap.sha256, wmap.shape, view, frame_shape)
    found = _BACKGROUNDS.get(key)
    if found is None:
        found = _BACKGROUNDS[key] = _Background(wmap, view, frame_shape)
    return found


class FrameEncoder:
    """Draws episodes of one map as ``(channels, H, W) uint8`` observations.

    Pixel values (ours; the paper says only that they differ): 0 empty, 64 obstacle (and off the map), 128 a
    candidate pickup, 192 an active AMR, 255 the dispatching AMR; where they overlap the later wins. The stack
    holds the last ``num_frames`` frames, oldest first; at :meth:`begin` every frame is the starting frame.
    ``route_horizon=L > 0`` adds a channel of the active AMRs' next ``L`` cells (``256 - 8 * k`` for ``k``
    steps ahead, the soonest where they overlap); ``distance_channel`` one of the grid steps ``d`` to the
    nearest pickup (``max(255 - d, 1)``, 0 on obstacles and unreachable cells).

    Args:
        wmap: The map.
        view: ``"global"`` or ``"egocentric"``.
        frame_shape: ``(H, W)`` of a frame (the global view needs at least the map's shape).
        num_frames: Frames stacked.
        route_horizon: Steps of the route channel (0: none; at most :data:`MAX_ROUTE_HORIZON`).
        distance_channel: Add the distance channel.
    """

    def __init__(self, wmap: WarehouseMap, view: str, frame_shape: tuple[int, int], num_frames: int,
                 route_horizon: int = 0, distance_channel: bool = False):
        self.map = wmap
        self.view = view
        self.frame_shape = fh, fw = frame_shape
        self.num_frames = num_frames
        self.route_horizon = route_horizon
        self.distance_channel = distance_channel
        self.shape = (observation_channels(num_frames, route_horizon, distance_channel), fh, fw)
        self._tables = _background(wmap, view, frame_shape)
        self._global = view == "global"
        self._centre = (fh // 2) * fw + fw // 2
        self._ring = np.zeros((num_frames, fh, fw), dtype=np.uint8)  # frame k of the stack lives in slot k
        self._slots = [self._ring[k].reshape(-1) for k in range(num_frames)]  # flat views of each slot
        self._orders = [np.array([(h + 1 + j) % num_frames for j in range(num_frames)]) for h in range(num_frames)]
        self._head = 0

    def __getstate__(self) -> dict:
        """Pickle without the flat views (pickle would copy them as separate arrays, cut off from the ring)."""
        state = dict(self.__dict__)
        state.pop("_slots", None)
        state.pop("_background_flat", None)
        return state

    def __setstate__(self, state: dict) -> None:
        """Rebuild the flat views onto the unpickled ring and background."""
        self.__dict__.update(state)
        self._slots = [self._ring[k].reshape(-1) for k in range(self.num_frames)]
        if "_background" in state:
            self._background_flat = self._background.reshape(-1)

    def begin(self, episode: DispatchEpisode) -> None:
        """Start drawing ``episode``: its static pixels (pickups included), and its first frame in every slot."""
        state = episode.state
        if self.route_horizon:  # the trajectory padded with its last row, so every step sees L steps ahead
            traj = episode.trajectories
            self._route_traj = np.concatenate([traj, np.repeat(traj[-1:], self.route_horizon, axis=0)])
            ahead = 256 - ROUTE_PIXEL_STEP * np.arange(1, self.route_horizon + 1)
            self._route_values = np.repeat(ahead, state.num_active).astype(np.uint8)  # row-major over (k, amr)
        if self.distance_channel:
            self._distance_image = self._distance_background(episode.field)
        tables = self._tables
        background = tables.pixels_static.copy()
        if self._global:
            background.reshape(-1)[tables.pixel_array[state.pickups]] = PIXEL_PICKUP
        else:
            fh, fw = self.frame_shape
            background[self.map.rows[state.pickups] + fh // 2, self.map.cols[state.pickups] + fw // 2] = PIXEL_PICKUP
        self._background = background  # the episode's static pixels, pickups included
        self._background_flat = background.reshape(-1)
        self.draw(episode)
        self._ring[:] = self._ring[self._head]

    def draw(self, episode: DispatchEpisode) -> None:
        """Draw the episode's current positions into the next ring slot, which becomes the newest frame."""
        head = self._head = (self._head + 1) % self.num_frames
        frame = self._slots[head]
        agent = episode.agent
        amrs = episode.amr_cells
        tables = self._tables
        if self._global:
            frame[:] = self._background_flat
            pixels = tables.pixels
            for c in amrs:
                frame[pixels[c]] = PIXEL_ACTIVE_AMR
            frame[pixels[agent]] = PIXEL_AGENT
        else:
            fh, fw = self.frame_shape
            rows, cols = tables.rows, tables.cols
            ar, ac = rows[agent], cols[agent]
            self._ring[head] = self._background[ar : ar + fh, ac : ac + fw]
            dy, dx = fh // 2 - ar, fw // 2 - ac
            for c in amrs:
                y, x = rows[c] + dy, cols[c] + dx
                if 0 <= y < fh and 0 <= x < fw:
                    frame[y * fw + x] = PIXEL_ACTIVE_AMR
            frame[self._centre] = PIXEL_AGENT

    def observation(self, episode: DispatchEpisode) -> np.ndarray:
        """The stack, oldest frame first (then the route and distance channels, if any), as a fresh array."""
        if not (self.route_horizon or self.distance_channel):
            return self._ring.take(self._orders[self._head], axis=0)
        k = self.num_frames
        obs = np.empty(self.shape, dtype=np.uint8)
        self._ring.take(self._orders[self._head], axis=0, out=obs[:k])
        if self.route_horizon:
            obs[k] = self._route_frame(episode)
            k += 1
        if self.distance_channel:
            if self._global:
                obs[k] = self._distance_image
            else:
                fh, fw = self.frame_shape
                ar, ac = self._tables.rows[episode.agent], self._tables.cols[episode.agent]
                obs[k] = self._distance_image[ar : ar + fh, ac : ac + fw]
        return obs

    def _distance_background(self, field: np.ndarray) -> np.ndarray:
        """The episode's distance image: the whole frame (global view) or the padded map (egocentric)."""
        pixels = np.where(field >= 0, np.maximum(DISTANCE_PIXEL_MAX - field, 1), 0).astype(np.uint8)
        fh, fw = self.frame_shape
        height, width = self.map.shape
        if self._global:
            image = np.zeros((fh, fw), dtype=np.uint8)
            image[:height, :width] = pixels.reshape(height, width)
        else:
            image = np.zeros((height + fh - 1, width + fw - 1), dtype=np.uint8)
            image[fh // 2 : fh // 2 + height, fw // 2 : fw // 2 + width] = pixels.reshape(height, width)
        return image

    def _route_frame(self, episode: DispatchEpisode) -> np.ndarray:
        """The route channel now: each active AMR's next ``route_horizon`` cells, the soonest brightest."""
        fh, fw = self.frame_shape
        t = episode.t
        cells = self._route_traj[t + 1 : t + 1 + self.route_horizon].reshape(-1)
        ys, xs, values = self.map.rows[cells], self.map.cols[cells], self._route_values
        if not self._global:
            ys = ys + (fh // 2 - self.map.rows[episode.agent])
            xs = xs + (fw // 2 - self.map.cols[episode.agent])
            inside = (ys >= 0) & (ys < fh) & (xs >= 0) & (xs < fw)
            ys, xs, values = ys[inside], xs[inside], values[inside]
        frame = np.zeros(fh * fw, dtype=np.uint8)
        np.maximum.at(frame, ys * fw + xs, values)
        return frame.reshape(fh, fw)


__all__ = [
    "DISTANCE_PIXEL_MAX", "MAX_ROUTE_HORIZON", "PIXEL_ACTIVE_AMR", "PIXEL_AGENT", "PIXEL_EMPTY", "PIXEL_OBSTACLE",
    "PIXEL_PICKUP", "ROUTE_PIXEL_STEP", "VIEWS", "FrameEncoder", "observation_channels",
]
