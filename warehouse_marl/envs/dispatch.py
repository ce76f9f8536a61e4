"""The paper's dispatching-agent view as a Gymnasium env (paper section 3.1-3.2).

``gymnasium.make("warehouse_marl/Dispatch-S2A3-v0")`` (also ``-S1A2-v0`` and ``-S2A4-v0``: one per paper
scenario) after ``import warehouse_marl``; :class:`DispatchEnv` for custom maps, fleets and options. The
rules are in the class docstring.

A thin adapter: the rules of a step are :class:`~warehouse_marl.core.dispatch_episode.DispatchEpisode` (numpy,
in the core, with the experts), the rewards and limits :class:`~warehouse_marl.core.config.DispatchRules`,
episode states :mod:`warehouse_marl.core.dispatch_state`, and the frames
:class:`~warehouse_marl.envs.frames.FrameEncoder`. This module adds Gymnasium's spaces, seeding and rendering.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from warehouse_marl.core import AmrState, DispatchRequest, SimConfig, WarehouseMap, load_map
from warehouse_marl.core.config import PAPER_DISPATCH, DispatchRules, is_integral
from warehouse_marl.core.dispatch_episode import OUTCOMES, DispatchEpisode
from warehouse_marl.core.dispatch_state import (
    DesRequestStream,
    DispatchState,
    sample_paper_state,
    state_from_request,
)
from warehouse_marl.core.scenarios import V0_TRAFFIC, Scenario, get_scenario
from warehouse_marl.envs.frames import (
    DISTANCE_PIXEL_MAX,
    MAX_ROUTE_HORIZON,
    PIXEL_ACTIVE_AMR,
    PIXEL_AGENT,
    PIXEL_EMPTY,
    PIXEL_OBSTACLE,
    PIXEL_PICKUP,
    ROUTE_PIXEL_STEP,
    VIEWS,
    FrameEncoder,
    observation_channels,
)
from warehouse_marl.render.rgb import AMR_COLOURS, PICKUP_COLOUR, MapCanvas

ACTIONS = PAPER_DISPATCH.actions
"""Action ``k`` moves the dispatching AMR one cell: 0 north (row - 1), 1 south, 2 west (col - 1), 3 east."""

REWARD_MOVE = PAPER_DISPATCH.reward_move
"""A move onto a free cell (paper): ``DispatchRules.reward_move``."""
REWARD_PICKUP = PAPER_DISPATCH.reward_pickup
"""Reaching a candidate pickup location (paper); ends the episode."""
REWARD_CONFLICT = PAPER_DISPATCH.reward_conflict
"""Meeting an active AMR on a cell (paper); ends the episode."""
REWARD_OBSTACLE = PAPER_DISPATCH.reward_obstacle
"""A move into an obstacle or off the map; the AMR stays put (paper)."""
TRAFFIC_RADIUS_FT = PAPER_DISPATCH.traffic_radius_ft
"""A pass: the dispatching AMR closer than this to an active AMR (paper: 4 ft; Euclidean, cell centres)."""

MODES = ("paper", "des")
"""How ``reset()`` without a state draws one: the paper's sampled episodes, or real requests of the simulator."""

# Colours of rendered frames (the simulator's palette, warehouse_marl.render.rgb).
ACTIVE_COLOUR = AMR_COLOURS[AmrState.TO_PICKUP]
AGENT_COLOUR = (210, 0, 160)


def _check_int(name: str, value, lo: int, hi: int) -> int:
    if not is_integral(value) or not lo <= value <= hi:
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
    (:meth:`~warehouse_marl.core.dispatch_episode.DispatchEpisode.expert_action`).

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
    :func:`~warehouse_marl.core.dispatch_state.sample_paper_state`.

    ``mode="des"``: the states of real dispatch requests of the simulator
    (``warehouse_marl.core.Simulation`` on this scenario) run by ``policy``
    (STD by default) on training seeds, one request an episode, in order
    (:class:`~warehouse_marl.core.dispatch_state.DesRequestStream`); requests
    whose AMR already stands on a pickup are skipped.

    ``reset(options={"request": request})`` starts from a live
    ``DispatchRequest`` (:func:`~warehouse_marl.core.dispatch_state.state_from_request`:
    the other AMRs at their cells with their remaining routes, ignoring
    traffic holds; an AMR without a route stays put), and
    ``reset(options={"state": state})`` from any
    :class:`~warehouse_marl.core.dispatch_state.DispatchState`. A state whose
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
    import warehouse_marl  # registers the ids
    env = gym.make("warehouse_marl/Dispatch-S2A3-v0", view="egocentric", mode="des")
    ```

    Args:
        scenario: A registered scenario id or name (``"S2A3-v0"``, ``"S1A2"``)
            or a ``Scenario`` (e.g. from ``custom_scenario``): its map and fleet.
            Give this or ``wmap``. A lifelong scenario (``SimConfig.horizon``
            set) is refused with a ``ValueError``: this view is the paper's,
            built on a batch of tasks.
        wmap: A custom map: a ``WarehouseMap`` (e.g. from ``parse_map``) or a
            map file path. Needs ``num_amrs`` or ``sim_config``.
        num_amrs: Fleet size, dispatching AMR included (overrides the
            scenario's); ``num_amrs - 1`` active AMRs.
        sim_config: The simulator config for ``mode="des"`` (and the
            retrieval probability of sampled pickups); defaults to the
            scenario's, or the v0 rules for a custom map.
        view: ``"global"`` or ``"egocentric"``.
        mode: ``"paper"`` or ``"des"`` (how ``reset()`` without a state draws one).
        policy: ``mode="des"``: the dispatcher that runs the simulation:
            ``"std"`` or a policy object (``warehouse_marl.make_policy(name)``).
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
        if config.lifelong:
            name = self.scenario_id or f"map {self.map.name!r}"
            raise ValueError(
                f"DispatchEnv: {name} is a lifelong scenario ({config.stream.kind} stream, horizon "
                f"{config.horizon}); the paper's dispatching-agent view needs a batch scenario (use the AEC or "
                "Parallel env)"
            )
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
        self.rules: DispatchRules = PAPER_DISPATCH.replace(
            max_steps=self.max_steps, max_pickups=self.max_pickups, num_frames=self.num_frames,
            near_penalty=self.near_penalty,
        )
        self._frames = FrameEncoder(self.map, view, self.frame_shape, self.num_frames, self.route_horizon,
                                    self.distance_channel)
        self.observation_space = spaces.Box(0, 255, self._frames.shape, dtype=np.uint8)
        self.action_space = spaces.Discrete(self.rules.num_actions)
        self._stream = DesRequestStream(self.map, config, policy) if mode == "des" else None
        self.episode: DispatchEpisode | None = None  # the current episode (its rules and experts)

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
        return self._frames.observation(self.episode), {"num_pickups": len(state.pickups), "num_active": state.num_active}

    def step(self, action):
        """Move the dispatching AMR (action 0..3: N, S, W, E) and every active AMR one cell."""
        a = int(action)
        if not 0 <= a < self.rules.num_actions:
            raise ValueError(f"DispatchEnv action must be 0 (N), 1 (S), 2 (W) or 3 (E), got {action!r}")
        episode = self.episode
        if episode is None or episode.done:
            raise RuntimeError("DispatchEnv.step: the episode has ended (or never started); call reset()")
        reward, terminated, truncated, _ = episode.step(a)
        self._frames.draw(episode)
        info = episode.final_info() if terminated or truncated else {}
        return self._frames.observation(episode), reward, terminated, truncated, info

    def render(self):
        """The floor now, ``(H, W, 3) uint8`` for ``render_mode="rgb_array"``; shown in a window for ``"human"``."""
        episode = self.episode
        if self.render_mode is None or episode is None:
            return None
        if self._canvas is None:
            self._canvas = MapCanvas(self.map, self.render_scale)
        canvas = self._canvas
        image = canvas.blank()
        ahead = episode.trajectories[episode.t + 1 :]
        for i in range(episode.state.num_active):
            canvas.fill(image, ahead[:, i].tolist(), ACTIVE_COLOUR, alpha=0.45)
        canvas.fill(image, episode.state.pickups, PICKUP_COLOUR)
        canvas.fill(image, episode.path, AGENT_COLOUR, alpha=0.55)
        for cell in episode.amr_cells:
            canvas.amr(image, cell, ACTIVE_COLOUR, loaded=False)
        canvas.amr(image, episode.agent, AGENT_COLOUR, loaded=False)
        canvas.text(image, 0, f"STEP {episode.t}/{self.max_steps}  PASSES {episode.traffic}  "
                              f"OBSTACLE HITS {episode.obstacle_hits}")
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

    def get_keys_to_action(self) -> dict[tuple, int]:
        """Keys for ``gymnasium.utils.play.play(env)``: the arrow keys (and W, S, A, D) move N, S, W, E.

        Play it with ``render_mode="rgb_array"``; the arrow keys need pygame (the render extra).
        """
        keys: dict[tuple, int] = {("w",): 0, ("s",): 1, ("a",): 2, ("d",): 3}
        try:
            import pygame  # the render extra; only its key codes are needed here
        except ImportError:
            return keys
        keys.update({(pygame.K_UP,): 0, (pygame.K_DOWN,): 1, (pygame.K_LEFT,): 2, (pygame.K_RIGHT,): 3})
        return keys

    # ----------------------------------------------------------------- extras
    @property
    def state(self) -> DispatchState | None:
        """The current episode's start (``None`` before the first reset)."""
        return None if self.episode is None else self.episode.state

    @property
    def agent_cell(self) -> int:
        """Flat cell of the dispatching AMR now (-1 before the first reset)."""
        return -1 if self.episode is None else self.episode.agent

    @property
    def amr_cells(self) -> tuple[int, ...]:
        """Flat cells of the active AMRs now."""
        return () if self.episode is None else self.episode.amr_cells

    @property
    def simulation(self):
        """``mode="des"``: the simulator replication the episodes come from (``None`` otherwise).

        Its pending ``request`` is the one the current episode was built from.
        """
        return None if self._stream is None else self._stream.simulation

    @property
    def steps(self) -> int:
        """Steps taken in this episode."""
        return 0 if self.episode is None else self.episode.t

    def active_cells_at(self, step: int) -> tuple[int, ...]:
        """Flat cells of the active AMRs at episode step ``step`` (their routes are known in advance)."""
        return self._started("active_cells_at").active_cells_at(step)

    def conflict_free_moves(self) -> np.ndarray:
        """Which of the 4 actions would not end the next step in a conflict, as a bool array
        (:meth:`DispatchEpisode.conflict_free_moves <warehouse_marl.core.dispatch_episode.DispatchEpisode.conflict_free_moves>`)."""
        return self._started("conflict_free_moves").conflict_free_moves()

    def safe_expert_action(self) -> int:
        """The shortest-path expert, but never into a conflict (ours, for demonstrations; see
        :meth:`DispatchEpisode.safe_expert_action <warehouse_marl.core.dispatch_episode.DispatchEpisode.safe_expert_action>`)."""
        return self._started("safe_expert_action").safe_expert_action()

    def planner_action(self, near_penalty: float = 0.0) -> int:
        """The planner expert (ours, for demonstrations and labels): the best conflict-free move now.

        The env knows where every active AMR will be at every step, so the planner
        (:meth:`DispatchEpisode.planner_action <warehouse_marl.core.dispatch_episode.DispatchEpisode.planner_action>`)
        finds the path to a pickup with the best paper return that meets no active AMR and fits in the steps
        left, paying ``near_penalty`` (reward units, as the env's own ``near_penalty``) per step ending within
        4 ft of an active AMR. When no such path is left, the safe expert's move.
        """
        return self._started("planner_action").planner_action(near_penalty)

    def expert_action(self) -> int:
        """The shortest-path expert's action now: the first move, in the order N, S, W, E, one step closer to
        the nearest candidate pickup; it ignores active AMRs."""
        return self._started("expert_action").expert_action()

    # ----------------------------------------------------------------- internals
    def _started(self, name: str) -> DispatchEpisode:
        if self.episode is None:
            raise RuntimeError(f"DispatchEnv.{name}: call reset() first")
        return self.episode

    def _begin(self, state: DispatchState) -> None:
        """Set up an episode from ``state`` and draw its first frame into every slot."""
        if state.map is not self.map and (state.map.sha256 != self.map.sha256 or state.map.shape != self.map.shape):
            raise ValueError(f"the state is for map {state.map.name!r}, this env runs {self.map.name!r}")
        self.episode = DispatchEpisode(state, self.rules)
        self._frames.begin(self.episode)


class EnvCache:
    """Dispatching-agent envs for live requests, one per (map, fleet size), built on first use.

    Args:
        **env_kwargs: :class:`DispatchEnv` keyword arguments (``view``, ``max_steps``...).
    """

    def __init__(self, **env_kwargs):
        self.env_kwargs = env_kwargs
        self._envs: dict[str, DispatchEnv] = {}

    def __call__(self, request: DispatchRequest) -> DispatchEnv:
        """The env for ``request``'s map and fleet (reset it with ``options={"request": request}``)."""
        key = request.map.sha256 + f":{len(request.cells)}"
        env = self._envs.get(key)
        if env is None:
            env = self._envs[key] = DispatchEnv.from_request(request, **self.env_kwargs)
        return env


__all__ = [
    "ACTIONS", "EnvCache", "DISTANCE_PIXEL_MAX", "MAX_ROUTE_HORIZON", "MODES", "OUTCOMES", "PIXEL_ACTIVE_AMR", "PIXEL_AGENT",
    "PIXEL_EMPTY", "PIXEL_OBSTACLE", "PIXEL_PICKUP", "REWARD_CONFLICT", "REWARD_MOVE", "REWARD_OBSTACLE",
    "REWARD_PICKUP", "ROUTE_PIXEL_STEP", "TRAFFIC_RADIUS_FT", "VIEWS", "DispatchEnv", "observation_channels",
]
