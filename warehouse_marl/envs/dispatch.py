"""The paper's dispatching-agent view as a Gymnasium env (paper section 3.1-3.2).

``gymnasium.make("warehouse_marl/Dispatch-S2A3-v0")`` (also ``-S1A2-v0`` and
``-S2A4-v0``) after ``import warehouse_marl.envs.dispatch``; :class:`DispatchEnv`
for custom maps, fleets and options. The rules are in the class docstring.

A layer over ``warehouse_marl.core``: maps, start cells, routes and distance
fields come from there; episode states are built in
:mod:`warehouse_marl.envs.dispatch_state`.

Speed: the static background of each map is drawn once (for the egocentric view
a padded background, so a window is one slice), the frame stack is a ring of
frames, and a step draws only the few AMR pixels; the observation is one gather
of the ring into a fresh array. ``benchmarks/dispatch_speed.py`` measures it.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from warehouse_marl.core import OBSTACLE, AmrState, DispatchRequest, SimConfig, WarehouseMap, load_map
from warehouse_marl.envs.dispatch_state import (
    DesRequestStream,
    DispatchState,
    expert_action,
    nearest_pickup_field,
    plan_episode,
    sample_paper_state,
    state_from_request,
)
from warehouse_marl.render.rgb import AMR_COLOURS, PICKUP_COLOUR, MapCanvas
from warehouse_marl.scenarios import V0_TRAFFIC, Scenario, get_scenario

ACTIONS = ("N", "S", "W", "E")
"""Action ``k`` moves the dispatching AMR one cell: 0 north (row - 1), 1 south, 2 west (col - 1), 3 east."""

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

REWARD_MOVE = -0.05
"""A move onto a free cell (paper)."""
REWARD_PICKUP = 2.5
"""Reaching a candidate pickup location (paper); ends the episode."""
REWARD_CONFLICT = -2.5
"""Meeting an active AMR on a cell (paper); ends the episode."""
REWARD_OBSTACLE = -0.5
"""A move into an obstacle or off the map; the AMR stays put (paper)."""

ROUTE_PIXEL_STEP = 8
"""Route channel (``route_horizon > 0``, ours): an active AMR's cell ``k`` steps ahead is ``256 - 8 * k``."""
MAX_ROUTE_HORIZON = 31
"""The longest ``route_horizon``: 31 steps ahead is the dimmest route pixel, 8."""

DISTANCE_PIXEL_MAX = 255
"""Distance channel (``distance_channel=True``, ours): ``d`` steps from the nearest pickup is ``max(255 - d, 1)``."""

TRAFFIC_RADIUS_FT = 4.0
"""A pass: the dispatching AMR closer than this to an active AMR (paper: 4 ft; Euclidean, cell centres)."""

VIEWS = ("global", "egocentric")
MODES = ("paper", "des")
OUTCOMES = ("success", "conflict", "timeout")

_RADIUS2 = TRAFFIC_RADIUS_FT**2

# Colours of rendered frames (the simulator's palette, warehouse_marl.render.rgb).
ACTIVE_COLOUR = AMR_COLOURS[AmrState.TO_PICKUP]
AGENT_COLOUR = (210, 0, 160)


def observation_channels(num_frames: int, route_horizon: int = 0, distance_channel: bool = False) -> int:
    """Channels of a :class:`DispatchEnv` observation: the frames, then the route and distance channels if on."""
    return num_frames + (1 if route_horizon else 0) + (1 if distance_channel else 0)


class _MapTables:
    """Per (map, view, frame shape) lookup tables, shared by every env on them.

    Python lists where the step loop reads single entries (faster than numpy
    scalar indexing); read-only arrays for the backgrounds.
    """

    def __init__(self, wmap: WarehouseMap, view: str, frame_shape: tuple[int, int]):
        height, width = wmap.shape
        fh, fw = frame_shape
        self.neighbours = [tuple(n) for n in wmap.neighbours.tolist()]  # per cell, N S W E, -1 = blocked
        self.rows = wmap.rows.tolist()
        self.cols = wmap.cols.tolist()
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
        self.background = background


_TABLES: dict[tuple[str, tuple[int, int], str, tuple[int, int]], _MapTables] = {}


def _tables(wmap: WarehouseMap, view: str, frame_shape: tuple[int, int]) -> _MapTables:
    key = (wmap.sha256, wmap.shape, view, frame_shape)
    tables = _TABLES.get(key)
    if tables is None:
        tables = _TABLES[key] = _MapTables(wmap, view, frame_shape)
    return tables


def _check_int(name: str, value, lo: int, hi: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ValueError(f"DispatchEnv {name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


class DispatchEnv(gym.Env):
    """The paper's virtual environment: one dispatching AMR walks to a task's pickup among moving AMRs.

    ## Description

    Li et al. (WSC 2019, section 3) dispatch an idle AMR by letting a DQN drive
    it, one cell at a time, through a picture of the warehouse until it reaches
    one of the unassigned tasks' pickup locations: that task is the choice and
    the path gives the waypoints. The other AMRs ("active" AMRs) follow their
    current routes meanwhile, and meeting one ends the episode. The map is a
    grid of 1 ft cells (110 x 110 for the paper's S1 and S2). The paper gives
    the rewards, the 100-step limit and the 4-frame 110 x 110 input; the pixel
    values and every rule marked "ours" below are this project's choices.

    ``env.unwrapped.expert_action()`` is the shortest-path expert (for
    demonstrations): the first move, in the order N, S, W, E, of a shortest
    route to the nearest candidate pickup, ignoring active AMRs
    (:func:`~warehouse_marl.envs.dispatch_state.expert_action`).

    ## Action Space

    ``Discrete(4)``: move the dispatching AMR one cell north (0, row - 1), south
    (1), west (2, col - 1) or east (3).

    ## Observation Space

    ``Box(0, 255, (num_frames, H, W), uint8)``, ``(4, 110, 110)`` for the
    registered ids: the last ``num_frames`` frames, oldest first. At reset every
    frame is the starting frame. Pixel values:

    | value (ours) | meaning |
    |---|---|
    | 0 (``PIXEL_EMPTY``) | empty space: floor, and shelf or dock locations that are not candidates |
    | 64 (``PIXEL_OBSTACLE``) | obstacle; also off the map (egocentric view, padding) |
    | 128 (``PIXEL_PICKUP``) | a candidate pickup location |
    | 192 (``PIXEL_ACTIVE_AMR``) | an active AMR |
    | 255 (``PIXEL_AGENT``) | the dispatching AMR |

    Where they overlap the later row of the table wins (an active AMR on a
    pickup shows as the AMR; the dispatching AMR shows on top of everything).

    ``route_horizon=L > 0`` (ours, not the paper's input; 0 by default) adds
    one channel after the frames, ``Box(0, 255, (num_frames + 1, H, W))``:
    the active AMRs' cells for the next ``L`` steps, drawn in the current
    frame's coordinates, cell ``k`` steps ahead at ``256 - 8 * k`` (248 one
    step ahead down to 8 at 31 steps), the soonest where they overlap, 0
    elsewhere. An AMR whose route has ended shows on its last cell, and past
    the episode's last step an AMR stays where it is then. It is what the
    planner expert knows and the frames do not: where the others will be.

    ``distance_channel=True`` (ours; off by default) adds one more channel,
    last: the grid steps ``d`` from each cell to the nearest candidate pickup
    (around obstacles, ignoring AMRs; the shortest-path expert's field) as
    ``max(255 - d, 1)``, so 255 on a pickup; 0 on obstacles, on cells that
    reach no pickup and off the map. It shows the way to pickups outside the
    egocentric window too.

    * ``view="global"`` (the paper's): the whole floor, cell ``(row, col)`` at
      pixel ``(row, col)``. The frame is the map's shape unless ``frame_shape``
      is larger, in which case the map sits at the top-left and the rest is
      obstacle padding (e.g. ``frame_shape=(110, 110)`` for a small custom map
      and the paper's network).
    * ``view="egocentric"`` (ours; a prototype learned far faster from it): the
      same window size, re-centred on the dispatching AMR: cell ``(row, col)``
      at pixel ``(row - r0 + H // 2, col - c0 + W // 2)`` for the AMR at
      ``(r0, c0)``, so the AMR is always at pixel ``(H // 2, W // 2)``; what
      falls off the map is obstacle. Each frame of the stack is centred where
      the AMR was when it was drawn.

    ## Rewards

    Per step (the paper's values), after the dispatching AMR and every active
    AMR have moved one cell:

    * -2.5 (``REWARD_CONFLICT``), conflict: the dispatching AMR and an active
      AMR are on the same cell, or they swapped cells (passed through each
      other). This includes an active AMR moving onto the dispatching AMR, and
      wins over every reward below.
    * +2.5 (``REWARD_PICKUP``), success: the dispatching AMR moved onto a
      candidate pickup location.
    * -0.5 (``REWARD_OBSTACLE``): the move was into an obstacle or off the map;
      the AMR stays where it was.
    * -0.05 (``REWARD_MOVE``): any other move (onto empty space, including a
      shelf or dock location that is not a candidate). Following an active AMR
      into the cell it just left is not a conflict.
    * ``-near_penalty`` (ours; 0 by default, the paper's rewards), added to any
      of the above when the step ends closer than 4 ft to an active AMR: a
      traffic penalty for training (the paper penalises only conflicts).

    ## Starting State

    ``mode="paper"`` (the paper's training episodes, section 3.2): the
    dispatching AMR and ``num_amrs - 1`` active AMRs on distinct random floor
    cells; each active AMR has one random task (drawn as the simulator draws
    tasks) and follows the shortest route to its pickup and on to its drop-off,
    without stopping to load (ours); 1 to ``max_pickups`` distinct random
    candidate pickups, each a shelf location or a dock location with the
    simulator's probabilities (half each by default; ours). Details:
    :func:`~warehouse_marl.envs.dispatch_state.sample_paper_state`.

    ``mode="des"``: the states of real dispatch requests of the simulator
    (``warehouse_marl.core.Simulation`` on this scenario) run by ``policy``
    (STD by default) on training seeds, one request an episode, in order
    (:class:`~warehouse_marl.envs.dispatch_state.DesRequestStream`); requests
    whose AMR already stands on a pickup are skipped.

    ``reset(options={"request": request})`` starts from a live
    ``DispatchRequest`` (:func:`~warehouse_marl.envs.dispatch_state.state_from_request`:
    the other AMRs at their cells with their remaining routes, ignoring
    traffic holds; an AMR without a route stays put), and
    ``reset(options={"state": state})`` from any
    :class:`~warehouse_marl.envs.dispatch_state.DispatchState`. A state whose
    dispatching AMR already stands on a pickup is refused (no rollout needed).

    Rules of motion (ours where the paper is silent): every AMR moves one cell a
    step; an active AMR follows its route and, when the route ends, stays on its
    last cell for the rest of the episode. AMRs sharing a cell at the start is
    not a conflict; only the positions after a step count.

    ## Episode End

    * Termination: success (a pickup reached) or conflict.
    * Truncation: ``max_steps`` (100) steps without either ("timeout").

    ``info`` is empty during an episode; at its end it holds ``outcome``
    (``"success"``, ``"conflict"`` or ``"timeout"``), ``is_success``,
    ``steps``, ``obstacle_hits`` (moves into an obstacle or off the map),
    ``traffic`` (passes, below), ``path`` (``(row, col)`` cells the dispatching
    AMR occupied, from its start, one entry per cell entered, so consecutive
    entries are 4-neighbours: waypoints for ``Decision``), ``pickup`` (the
    ``(row, col)`` reached, or ``None``), ``pickup_index`` (into
    ``state.pickups``) and ``task`` (the task id of that pickup when the state
    came from a live request, else ``None``).

    A pass (the paper's "traffic", Figure 3): after a step, the dispatching AMR
    is closer than 4 ft (Euclidean between cell centres: ``dr**2 + dc**2 <
    16``) to an active AMR it was not that close to after the previous step (or
    at the start); a pair counts again only after separating. The last step
    counts too, so a conflict is usually also a pass. ``reset`` info:
    ``num_pickups`` and ``num_active``.

    ## Arguments

    ```python
    import gymnasium as gym
    import warehouse_marl.envs.dispatch  # registers the ids
    env = gym.make("warehouse_marl/Dispatch-S2A3-v0", view="egocentric", mode="des")
    ```

    Args:
        scenario: A registered scenario id or name (``"S2A3-v0"``, ``"S1A2"``)
            or a ``Scenario`` (e.g. from ``custom_scenario``): its map and fleet.
            Give this or ``wmap``.
        wmap: A custom map: a ``WarehouseMap`` (e.g. from ``parse_map``) or a
            map file path. Needs ``num_amrs`` or ``sim_config``.
        num_amrs: Fleet size, dispatching AMR included (overrides the
            scenario's); ``num_amrs - 1`` active AMRs.
        sim_config: The simulator config for ``mode="des"`` (and the
            retrieval probability of sampled pickups); defaults to the
            scenario's, or the v0 rules for a custom map.
        view: ``"global"`` or ``"egocentric"``.
        mode: ``"paper"`` or ``"des"`` (how ``reset()`` without a state draws one).
        policy: ``mode="des"``: the dispatcher that runs the simulation (a
            registered name or a policy object).
        max_steps: Steps before truncation (the paper: 100).
        max_pickups: ``mode="paper"``: most candidate pickups (the paper: 15).
        num_frames: Frames stacked (the paper: 4).
        frame_shape: ``(H, W)`` of a frame; default the map's shape. The global
            view needs at least the map's shape.
        render_mode: ``None``; ``"rgb_array"``: ``render()`` returns the whole
            floor in colour, ``(H, W, 3) uint8`` (the map, candidate pickups as
            dark green dots, active AMRs in blue with their remaining routes,
            the dispatching AMR in magenta with the path it has taken, and a
            status line: step, passes, obstacle hits); ``"human"``: the same
            in a pygame window at ``metadata["render_fps"]``.
        render_scale: Pixels per cell of rendered frames.
        near_penalty: Subtracted from a step's reward when it ends within 4 ft
            of an active AMR (ours; >= 0; 0 keeps the paper's rewards).
        route_horizon: Steps of the active AMRs' routes in an extra
            observation channel (ours; 0 to 31; 0 = the paper's frames only).
        distance_channel: Add the distance-to-the-nearest-pickup channel (ours).

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(
        self,
        scenario: str | Scenario | None = None,
        *,
        wmap: WarehouseMap | str | os.PathLike | None = None,
        num_amrs: int | None = None,
        sim_config: SimConfig | None = None,
        view: str = "global",
        mode: str = "paper",
        policy: Any = "std",
        max_steps: int = 100,
        max_pickups: int = 15,
        num_frames: int = 4,
        frame_shape: tuple[int, int] | None = None,
        render_mode: str | None = None,
        render_scale: int = 4,
        near_penalty: float = 0.0,
        route_horizon: int = 0,
        distance_channel: bool = False,
    ):
        if (scenario is None) == (wmap is None):
            raise ValueError(
                "DispatchEnv needs exactly one of scenario (a registered id such as 'S2A3-v0', or a Scenario) "
                "and wmap (a WarehouseMap or a map file)"
            )
        if scenario is not None:
            if isinstance(scenario, str):
                try:
                    scenario = get_scenario(scenario)
                except KeyError as exc:
                    raise ValueError(f"DispatchEnv scenario: {exc.args[0]}") from None
            if not isinstance(scenario, Scenario):
                raise ValueError(f"DispatchEnv scenario must be a scenario id or a Scenario, got {scenario!r}")
            self.scenario_id: str | None = scenario.id
            self.map = scenario.load_map()
            config = sim_config or scenario.config
        else:
            self.scenario_id = None
            self.map = wmap if isinstance(wmap, WarehouseMap) else load_map(wmap)
            if sim_config is None:
                if num_amrs is None:
                    raise ValueError("DispatchEnv with a custom wmap needs num_amrs (fleet size) or sim_config")
                sim_config = SimConfig(num_amrs=_check_int("num_amrs", num_amrs, 1, 64), traffic=V0_TRAFFIC)
            config = sim_config
        if not isinstance(config, SimConfig):
            raise ValueError(f"DispatchEnv sim_config must be a SimConfig, got {type(config).__name__}")
        if num_amrs is not None and num_amrs != config.num_amrs:
            config = dataclasses.replace(config, num_amrs=_check_int("num_amrs", num_amrs, 1, 64))
        self.sim_config = config
        self.num_amrs = config.num_amrs
        if view not in VIEWS:
            raise ValueError(f"DispatchEnv view must be one of {VIEWS}, got {view!r}")
        if mode not in MODES:
            raise ValueError(f"DispatchEnv mode must be one of {MODES}, got {mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"DispatchEnv render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}")
        self.view, self.mode, self.render_mode = view, mode, render_mode
        self.render_scale = _check_int("render_scale", render_scale, 1, 32)
        self._canvas = self._viewer = None
        self.max_steps = _check_int("max_steps", max_steps, 1, 100_000)
        if isinstance(near_penalty, bool) or not isinstance(near_penalty, (int, float)) or not near_penalty >= 0:
            raise ValueError(f"DispatchEnv near_penalty must be a number >= 0, got {near_penalty!r}")
        self.near_penalty = float(near_penalty)
        self.route_horizon = _check_int("route_horizon", route_horizon, 0, MAX_ROUTE_HORIZON)
        if not isinstance(distance_channel, (bool, np.bool_)):
            raise ValueError(f"DispatchEnv distance_channel must be True or False, got {distance_channel!r}")
        self.distance_channel = bool(distance_channel)
        self.max_pickups = _check_int("max_pickups", max_pickups, 1, 100_000)
        self.num_frames = _check_int("num_frames", num_frames, 1, 64)
        height, width = self.map.shape
        if frame_shape is None:
            frame_shape = (height, width)
        try:
            fh, fw = (int(v) for v in frame_shape)
        except (TypeError, ValueError):
            raise ValueError(f"DispatchEnv frame_shape must be (height, width), got {frame_shape!r}") from None
        if not (1 <= fh <= 4096 and 1 <= fw <= 4096):
            raise ValueError(f"DispatchEnv frame_shape must be two integers in [1, 4096], got {frame_shape!r}")
        if view == "global" and (fh < height or fw < width):
            raise ValueError(
                f"DispatchEnv frame_shape {(fh, fw)} is smaller than the map {self.map.shape}; the global view "
                "shows the whole map (use view='egocentric' for a smaller window)"
            )
        self.frame_shape = (fh, fw)
        channels = observation_channels(self.num_frames, self.route_horizon, self.distance_channel)
        self.observation_space = spaces.Box(0, 255, (channels, fh, fw), dtype=np.uint8)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self._stream = DesRequestStream(self.map, config, policy) if mode == "des" else None

        self._tables = _tables(self.map, view, self.frame_shape)
        self._global = view == "global"
        self._centre = (fh // 2) * fw + fw // 2
        self._ring = np.zeros((self.num_frames, fh, fw), dtype=np.uint8)  # frame k of the stack lives in slot k
        self._slots = [self._ring[k].reshape(-1) for k in range(self.num_frames)]  # flat views of each slot
        k = self.num_frames
        self._orders = [np.array([(h + 1 + j) % k for j in range(k)]) for h in range(k)]  # oldest first
        self._head = 0
        self.state: DispatchState | None = None  # the current episode's start
        self._done = True
        self._agent, self._t, self._traj, self._field = -1, 0, [()], None

    # ----------------------------------------------------------------- construction helpers
    @classmethod
    def from_request(cls, request: DispatchRequest, **kwargs) -> DispatchEnv:
        """An env on a live request's map and fleet; start episodes with ``reset(options={"request": r})``.

        Build it once and reset it for every request (the per-map tables are
        cached, so building is cheap too)::

            env = DispatchEnv.from_request(sim.request, view="egocentric")
            obs, info = env.reset(options={"request": sim.request})

        Args:
            request: A dispatch request of ``warehouse_marl.core.Simulation``.
            **kwargs: Other :class:`DispatchEnv` arguments.
        """
        return cls(wmap=request.map, num_amrs=len(request.cells), **kwargs)

    # ----------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: from ``options["state"]`` / ``options["request"]``, else drawn by ``mode``.

        Args:
            seed: Seeds ``np_random``, the env's only generator (and, with
                ``mode="des"``, starts a fresh simulator replication).
            options: ``{"state": DispatchState}`` or ``{"request": DispatchRequest}``.

        Raises:
            ValueError: Unknown option, a state of another map, or a state
                whose dispatching AMR already stands on a pickup.
        """
        super().reset(seed=seed)
        state = None
        if options:
            unknown = set(options) - {"state", "request"}
            if unknown or len(options) > 1:
                raise ValueError(f"DispatchEnv.reset options takes one of 'state' or 'request', got {sorted(options)}")
            if "request" in options:
                state = state_from_request(options["request"])
            else:
                state = options["state"]
                if not isinstance(state, DispatchState):
                    raise ValueError(f"reset options['state'] must be a DispatchState, got {type(state).__name__}")
        if state is None:
            if self._stream is None:
                state = sample_paper_state(
                    self.map,
                    self.num_amrs - 1,
                    self.np_random,
                    max_pickups=self.max_pickups,
                    retrieval_prob=self.sim_config.retrieval_prob,
                    route_limit=self.max_steps,
                )
            else:
                if seed is not None:
                    self._stream.restart()
                state = self._stream.next_state(self.np_random)
        self._begin(state)
        return self._observation(), {"num_pickups": len(state.pickups), "num_active": state.num_active}

    def step(self, action):
        """Move the dispatching AMR (action 0..3: N, S, W, E) and every active AMR one cell."""
        a = int(action)
        if not 0 <= a < 4:
            raise ValueError(f"DispatchEnv action must be 0 (N), 1 (S), 2 (W) or 3 (E), got {action!r}")
        if self._done:
            raise RuntimeError("DispatchEnv.step: the episode has ended (or never started); call reset()")
        t = self._t = self._t + 1
        old = self._agent
        new = self._tables.neighbours[old][a]
        traj = self._traj
        amrs = traj[t]
        if new < 0:
            new = old
            self._obstacle_hits += 1
            reward = REWARD_OBSTACLE
        else:
            self._path.append(new)
            reward = REWARD_MOVE
        self._agent = new
        # Conflict: same cell after the step, or a swap (the active AMR came from `new` to `old`).
        conflict = new in amrs
        if not conflict and new != old and old in amrs:
            conflict = any(p == new and c == old for p, c in zip(traj[t - 1], amrs))
        # Passes: new contacts within the traffic radius.
        rows, cols = self._tables.rows, self._tables.cols
        ar, ac = rows[new], cols[new]
        contact = self._contact
        near = False
        for i, c in enumerate(amrs):
            dr, dc = rows[c] - ar, cols[c] - ac
            close = dr * dr + dc * dc < _RADIUS2
            if close and not contact[i]:
                self._traffic += 1
            contact[i] = close
            near = near or close
        terminated = False
        if conflict:
            reward, terminated, outcome = REWARD_CONFLICT, True, "conflict"
        elif new in self._pickup_index:
            reward, terminated, outcome = REWARD_PICKUP, True, "success"
        if near and self.near_penalty:
            reward -= self.near_penalty
        truncated = not terminated and t >= self.max_steps
        self._draw()
        if terminated or truncated:
            self._done = True
            return self._observation(), reward, terminated, truncated, self._final_info(
                outcome if terminated else "timeout"
            )
        return self._observation(), reward, False, False, {}

    def render(self):
        """The floor now, ``(H, W, 3) uint8`` for ``render_mode="rgb_array"``; shown in a window for ``"human"``."""
        if self.render_mode is None or self.state is None:
            return None
        if self._canvas is None:
            self._canvas = MapCanvas(self.map, self.render_scale)
        canvas = self._canvas
        image = canvas.blank()
        ahead = self._traj[self._t + 1 :]
        for i in range(self.state.num_active):
            canvas.fill(image, [row[i] for row in ahead], ACTIVE_COLOUR, alpha=0.45)
        canvas.fill(image, self.state.pickups, PICKUP_COLOUR)
        canvas.fill(image, self._path, AGENT_COLOUR, alpha=0.55)
        for cell in self.amr_cells:
            canvas.amr(image, cell, ACTIVE_COLOUR, loaded=False)
        canvas.amr(image, self._agent, AGENT_COLOUR, loaded=False)
        canvas.text(image, 0, f"STEP {self._t}/{self.max_steps}  PASSES {self._traffic}  OBSTACLE HITS {self._obstacle_hits}")
        if self.render_mode == "human":
            if self._viewer is None:
                from warehouse_marl.render.viewer import Viewer

                self._viewer = Viewer("warehouse_marl dispatching agent", self.metadata["render_fps"])
            self._viewer.show(image)
            return None
        return image

    def close(self):
        """Close the window of ``render_mode="human"``, if open."""
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    # ----------------------------------------------------------------- extras
    @property
    def agent_cell(self) -> int:
        """Flat cell of the dispatching AMR now (-1 before the first reset)."""
        return self._agent

    @property
    def amr_cells(self) -> tuple[int, ...]:
        """Flat cells of the active AMRs now."""
        return tuple(self._traj[self._t])

    @property
    def simulation(self):
        """``mode="des"``: the simulator replication the episodes come from (``None`` otherwise).

        Its pending ``request`` is the one the current episode was built from.
        """
        return None if self._stream is None else self._stream.simulation

    @property
    def steps(self) -> int:
        """Steps taken in this episode."""
        return self._t

    def active_cells_at(self, step: int) -> tuple[int, ...]:
        """Flat cells of the active AMRs at episode step ``step`` (their routes are known in advance)."""
        return self._traj[min(max(int(step), 0), len(self._traj) - 1)]

    def conflict_free_moves(self) -> np.ndarray:
        """Which of the 4 actions (N, S, W, E) would not end the next step in a conflict, as a bool array.

        A move conflicts when it ends on an active AMR's next cell or swaps
        cells with one (bumping into an obstacle counts as staying put): the
        test :meth:`step` applies, one step ahead. The active AMRs' routes are
        known, so this is exact.
        """
        here = self._agent
        now, nxt = self.active_cells_at(self._t), self.active_cells_at(self._t + 1)
        free = np.ones(4, dtype=bool)
        for action in range(4):
            target = int(self.map.neighbours[here, action])
            target = here if target < 0 else target
            free[action] = target not in nxt and not any(a == target and b == here for a, b in zip(now, nxt))
        return free

    def safe_expert_action(self) -> int:
        """The shortest-path expert, but never into a conflict (ours, for demonstrations).

        Among the moves that do not end on an active AMR's next cell or swap
        cells with one, the one leaving the agent closest to the nearest
        pickup (ties in the order N, S, W, E); bumping into an obstacle counts
        as staying put. If every move conflicts, the plain expert's move.
        """
        plain = self.expert_action()
        field, here = self._field, self._agent
        free = self.conflict_free_moves()
        best, best_dist = None, None
        for action in range(4):
            target = int(self.map.neighbours[here, action])
            target = here if target < 0 else target
            if not free[action] or field[target] < 0:
                continue
            if best is None or field[target] < best_dist:
                best, best_dist = action, field[target]
        return plain if best is None else best

    def planner_action(self, near_cost: float = 0.0) -> int:
        """The planner expert (ours, for demonstrations and labels): the best conflict-free move now.

        The env knows where every active AMR will be at every step, so
        :func:`~warehouse_marl.envs.dispatch_state.plan_episode` finds, by
        backward induction over (step, cell), the path to a pickup with the
        best paper return that meets no active AMR and fits in the steps left
        (plus ``near_cost`` per step ending within 4 ft of an active AMR). The
        plan is computed once per episode and ``near_cost``. When no such path
        is left, the safe expert's move.
        """
        if self.state is None:
            raise RuntimeError("DispatchEnv.planner_action: call reset() first")
        key = float(near_cost)
        plan = self._plans.get(key)
        if plan is None:
            traj = np.array(self._traj, dtype=np.int64).reshape(len(self._traj), self.state.num_active)
            plan = plan_episode(self.map, traj, self.state.pickups, near_cost=key, near_radius=TRAFFIC_RADIUS_FT)
            self._plans[key] = plan
        action = plan.action(self._t, self._agent)
        return self.safe_expert_action() if action is None else action

    def expert_action(self) -> int:
        """The shortest-path expert's action now (see :func:`~warehouse_marl.envs.dispatch_state.expert_action`).

        The first move, in the order N, S, W, E, one step closer to the nearest
        candidate pickup; it ignores active AMRs. The episode's distance field
        is computed on the first call.
        """
        if self.state is None:
            raise RuntimeError("DispatchEnv.expert_action: call reset() first")
        if self._field is None:
            self._field = nearest_pickup_field(self.map, self.state.pickups)
        return expert_action(self.map, self._agent, self._field)

    # ----------------------------------------------------------------- internals
    def _begin(self, state: DispatchState) -> None:
        """Set up an episode from ``state`` and draw its first frame into every slot."""
        if state.map is not self.map and (state.map.sha256 != self.map.sha256 or state.map.shape != self.map.shape):
            raise ValueError(f"the state is for map {state.map.name!r}, this env runs {self.map.name!r}")
        if state.start_pickup() is not None:
            raise ValueError(
                f"the dispatching AMR already stands on pickup {self.map.rc(state.agent).tolist()}; "
                "such a request needs no rollout (dispatch that task directly)"
            )
        steps = self.max_steps
        num_active = state.num_active
        traj = np.empty((steps + 1, num_active), dtype=np.int64)  # (steps + 1, num_active) cell at each step
        for i in range(num_active):
            route = state.amr_routes[i][:steps]
            traj[0, i] = state.amr_cells[i]
            traj[1 : 1 + len(route), i] = route
            traj[1 + len(route) :, i] = route[-1] if len(route) else state.amr_cells[i]
        self._traj = [tuple(row) for row in traj.tolist()]
        if self.route_horizon:  # the trajectory padded with its last row, so every step sees L steps ahead
            self._route_traj = np.concatenate([traj, np.repeat(traj[-1:], self.route_horizon, axis=0)])
            ahead = 256 - ROUTE_PIXEL_STEP * np.arange(1, self.route_horizon + 1)
            self._route_values = np.repeat(ahead, num_active).astype(np.uint8)  # row-major over (k, amr)
        self.state = state
        self._agent = state.agent
        self._t = 0
        self._obstacle_hits = 0
        self._traffic = 0
        self._path = [state.agent]
        self._field = None
        self._plans = {}
        if self.distance_channel:
            self._distance_image = self._distance_background(state)
        self._pickup_index = {cell: i for i, cell in enumerate(state.pickups.tolist())}
        tables = self._tables
        rows, cols = tables.rows, tables.cols
        ar, ac = rows[state.agent], cols[state.agent]
        self._contact = [
            (rows[c] - ar) ** 2 + (cols[c] - ac) ** 2 < _RADIUS2 for c in self._traj[0]
        ]  # start contacts are not passes
        background = tables.background.copy()
        if self._global:
            background.reshape(-1)[tables.pixel_array[state.pickups]] = PIXEL_PICKUP
        else:
            fh, fw = self.frame_shape
            background[self.map.rows[state.pickups] + fh // 2, self.map.cols[state.pickups] + fw // 2] = PIXEL_PICKUP
        self._background = background  # the episode's static pixels, pickups included
        self._background_flat = background.reshape(-1)
        self._done = False
        self._draw()
        self._ring[:] = self._ring[self._head]

    def _draw(self) -> None:
        """Draw the current positions into the next ring slot, which becomes the newest frame."""
        head = self._head = (self._head + 1) % self.num_frames
        frame = self._slots[head]
        agent = self._agent
        amrs = self._traj[self._t]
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

    def _observation(self) -> np.ndarray:
        """The stack, oldest frame first (then the route and distance channels, if any), as a fresh array."""
        if not (self.route_horizon or self.distance_channel):
            return self._ring.take(self._orders[self._head], axis=0)
        k = self.num_frames
        obs = np.empty(self.observation_space.shape, dtype=np.uint8)
        self._ring.take(self._orders[self._head], axis=0, out=obs[:k])
        if self.route_horizon:
            obs[k] = self._route_frame()
            k += 1
        if self.distance_channel:
            if self._global:
                obs[k] = self._distance_image
            else:
                fh, fw = self.frame_shape
                ar, ac = self._tables.rows[self._agent], self._tables.cols[self._agent]
                obs[k] = self._distance_image[ar : ar + fh, ac : ac + fw]
        return obs

    def _distance_background(self, state: DispatchState) -> np.ndarray:
        """The episode's distance image: the whole frame (global view) or the padded map (egocentric)."""
        if self._field is None:
            self._field = nearest_pickup_field(self.map, state.pickups)
        field = self._field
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

    def _route_frame(self) -> np.ndarray:
        """The route channel now: each active AMR's next ``route_horizon`` cells, the soonest brightest."""
        fh, fw = self.frame_shape
        cells = self._route_traj[self._t + 1 : self._t + 1 + self.route_horizon].reshape(-1)
        ys, xs, values = self.map.rows[cells], self.map.cols[cells], self._route_values
        if not self._global:
            ys = ys + (fh // 2 - self.map.rows[self._agent])
            xs = xs + (fw // 2 - self.map.cols[self._agent])
            inside = (ys >= 0) & (ys < fh) & (xs >= 0) & (xs < fw)
            ys, xs, values = ys[inside], xs[inside], values[inside]
        frame = np.zeros(fh * fw, dtype=np.uint8)
        np.maximum.at(frame, ys * fw + xs, values)
        return frame.reshape(fh, fw)

    def _final_info(self, outcome: str) -> dict[str, Any]:
        rows, cols = self._tables.rows, self._tables.cols
        index = self._pickup_index.get(self._agent) if outcome == "success" else None
        tasks = self.state.pickup_tasks
        return {
            "outcome": outcome,
            "is_success": outcome == "success",
            "steps": self._t,
            "obstacle_hits": self._obstacle_hits,
            "traffic": self._traffic,
            "path": [(rows[c], cols[c]) for c in self._path],
            "pickup": None if index is None else (rows[self._agent], cols[self._agent]),
            "pickup_index": index,
            "task": None if index is None or tasks is None else int(tasks[index]),
        }


DISPATCH_ENV_IDS = {
    "warehouse_marl/Dispatch-S1A2-v0": "S1A2-v0",
    "warehouse_marl/Dispatch-S2A3-v0": "S2A3-v0",
    "warehouse_marl/Dispatch-S2A4-v0": "S2A4-v0",
}
"""The registered env ids and the scenario each runs (global view, paper mode by default)."""


def register_dispatch_envs() -> list[str]:
    """Register the ``warehouse_marl/Dispatch-<scenario>-v0`` ids with Gymnasium (idempotent).

    Returns:
        The ids.
    """
    for env_id, scenario_id in DISPATCH_ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="warehouse_marl.envs.dispatch:DispatchEnv",
                kwargs={"scenario": scenario_id},
            )
    return list(DISPATCH_ENV_IDS)


__all__ = [
    "ACTIONS", "DISPATCH_ENV_IDS", "DISTANCE_PIXEL_MAX", "MAX_ROUTE_HORIZON", "MODES", "OUTCOMES",
    "PIXEL_ACTIVE_AMR", "PIXEL_AGENT", "PIXEL_EMPTY", "PIXEL_OBSTACLE", "PIXEL_PICKUP", "REWARD_CONFLICT",
    "REWARD_MOVE", "REWARD_OBSTACLE", "REWARD_PICKUP", "ROUTE_PIXEL_STEP", "TRAFFIC_RADIUS_FT", "VIEWS",
    "DesRequestStream", "DispatchEnv", "DispatchState", "expert_action", "nearest_pickup_field",
    "observation_channels", "register_dispatch_envs", "sample_paper_state", "state_from_request",
]

register_dispatch_envs()
