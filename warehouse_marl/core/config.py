"""Simulation configuration: frozen, validated dataclasses."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from numbers import Real
from typing import Literal

import numpy as np

ContactMode = Literal["hold", "count", "ignore"]
CONTACT_MODES: tuple[ContactMode, ...] = ("hold", "count", "ignore")
"""What a new contact does, by kind of pair (:class:`TrafficRules`); both engines use this one definition (the
compiled kernel codes each mode by its index here)."""


def is_integral(value) -> bool:
    """An ``int`` or a numpy integer, not a ``bool`` (arguments that numpy code may hand over: env options,
    waypoints)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_int(value) -> bool:
    """A plain ``int``, not a ``bool`` (``True`` is an ``int`` to Python, never a count here); the package's one
    such check (configs, leaderboard entries)."""
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value) -> bool:
    """A finite real number (an ``int``, ``float`` or numpy scalar), not a ``bool``."""
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class TrafficRules:
    """How close encounters between AMRs are counted and what they cost.

    The paper: "when multiple agents get closer than 4 ft., all agents will stay
    at the current location for 15 time steps". Its other details are ours,
    exposed here and set by calibration (docs/calibration.md).

    A *contact* starts when two AMRs come closer than ``radius_ft`` (Euclidean,
    between cell centres) at a 1 ft motion sub-step, having been at least
    ``radius_ft`` apart at the previous sub-step. A pair in contact is not
    counted again until it has separated. What a new contact does depends on the
    two AMRs' states, through a *mode*: ``"hold"`` counts one traffic event and
    holds the AMRs named by ``holders``; ``"count"`` counts the event and holds
    nobody; ``"ignore"`` neither counts nor holds.

    Attributes:
        radius_ft: Contact distance; closer than this is a contact.
        hold_steps: Full time steps a held AMR stays still, after the rest of the
            step in which the contact started. Loading and unloading go on.
        holders: ``"all"``: both AMRs of the pair hold (a parked or handling AMR
            then cannot leave before the hold ends); ``"moving"``: only those
            travelling to a pickup or drop-off.
        handling_contacts: Mode of a contact in which an AMR is loading or unloading.
        parked_contacts: Mode of a contact with a parked AMR (and no handling one).
        event_unit: What one traffic event is: ``"pair"``, each pair of AMRs
            that comes into contact; ``"amr"``, each AMR that comes into a new
            contact at a sub-step (a pair then counts 2, three AMRs meeting
            at once count 3). Pair contacts are always reported too
            (``Metrics.contacts``).
    """

    radius_ft: float = 4.0
    hold_steps: int = 15
    holders: Literal["all", "moving"] = "all"
    handling_contacts: ContactMode = "hold"
    parked_contacts: ContactMode = "hold"
    event_unit: Literal["pair", "amr"] = "pair"

    def __post_init__(self) -> None:
        if not _is_real(self.radius_ft) or not 0 < self.radius_ft <= 100:
            raise ValueError(f"TrafficRules.radius_ft must be a number in (0, 100], got {self.radius_ft!r}")
        if not is_int(self.hold_steps) or not 0 <= self.hold_steps <= 10_000:
            raise ValueError(f"TrafficRules.hold_steps must be an integer in [0, 10000], got {self.hold_steps!r}")
        if self.holders not in ("all", "moving"):
            raise ValueError(f"TrafficRules.holders must be 'all' or 'moving', got {self.holders!r}")
        if self.event_unit not in ("pair", "amr"):
            raise ValueError(f"TrafficRules.event_unit must be 'pair' or 'amr', got {self.event_unit!r}")
        for name in ("handling_contacts", "parked_contacts"):
            if getattr(self, name) not in CONTACT_MODES:
                raise ValueError(f"TrafficRules.{name} must be one of {CONTACT_MODES}, got {getattr(self, name)!r}")


TASK_STREAMS = ("batch", "poisson", "pool", "trace")
"""How a replication's tasks arrive (:class:`TaskStream`)."""


@dataclass(frozen=True)
class TaskStream:
    """How tasks arrive over a replication.

    - ``"batch"`` (the paper's): ``SimConfig.num_tasks`` tasks, all known at t = 0; the replication ends at the
      last delivery.
    - ``"poisson"``: at each boundary ``t = 1, 2, ...`` below the horizon, a Poisson number of new tasks with
      mean ``rate`` (tasks per step), or with the piecewise-constant rate ``rates``.
    - ``"pool"``: ``pool_size`` tasks visible from t = 0; each delivery reveals a new task at once (the closed
      loop of the League of Robot Runners).
    - ``"trace"``: a user's order log, a CSV file (``arrival,pickup_row,pickup_col,dropoff_row,dropoff_col``,
      one task a row, arrival steps non-decreasing; :func:`warehouse_marl.core.trace.load_trace`).

    Task locations are drawn as the batch draws them (kind, shelf, dock) from the replication's ``tasks`` stream;
    arrival times from its ``arrivals`` stream. So two rates on a seed give the same task locations in the same
    order.

    Attributes:
        kind: One of :data:`TASK_STREAMS`.
        rate: ``"poisson"``: tasks per step (> 0).
        rates: ``"poisson"``: a piecewise-constant rate instead, ``((start_step, rate), ...)``; the first piece
            starts at step 0, starts increase.
        pool_size: ``"pool"``: tasks visible at once (at most the map's shelf locations).
        trace: ``"trace"``: the CSV file.
        trace_sha256: ``"trace"``: the file's sha256, checked on load (``None``: unchecked).
    """

    kind: str = "batch"
    rate: float | None = None
    rates: tuple[tuple[int, float], ...] | None = None
    pool_size: int | None = None
    trace: str | None = None
    trace_sha256: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in TASK_STREAMS:
            raise ValueError(f"TaskStream.kind must be one of {TASK_STREAMS}, got {self.kind!r}")
        given = {name for name in ("rate", "rates", "pool_size", "trace") if getattr(self, name) is not None}
        wanted = {"batch": set(), "poisson": {"rate", "rates"}, "pool": {"pool_size"}, "trace": {"trace"}}[self.kind]
        extra = given - wanted
        if extra:
            raise ValueError(f"TaskStream.{min(extra)} does not apply to a {self.kind!r} stream")
        if self.kind == "poisson":
            if (self.rate is None) == (self.rates is None):
                raise ValueError("TaskStream: a 'poisson' stream needs exactly one of rate and rates")
            if self.rate is not None and (not _is_real(self.rate) or self.rate <= 0):
                raise ValueError(f"TaskStream.rate must be a number > 0 (tasks per step), got {self.rate!r}")
            if self.rates is not None:
                pieces = tuple(tuple(piece) for piece in self.rates)
                object.__setattr__(self, "rates", pieces)
                if not pieces or any(len(piece) != 2 for piece in pieces):
                    raise ValueError(f"TaskStream.rates must be ((start_step, rate), ...), got {self.rates!r}")
                starts = [start for start, _ in pieces]
                if starts[0] != 0 or any(not is_int(s) for s in starts) or starts != sorted(set(starts)):
                    raise ValueError(f"TaskStream.rates: start steps must be integers from 0, increasing, got {starts}")
                for start, rate in pieces:
                    if not _is_real(rate) or rate <= 0:
                        raise ValueError(f"TaskStream.rates: the rate from step {start} must be > 0, got {rate!r}")
        if self.kind == "pool" and (not is_int(self.pool_size) or self.pool_size < 1):
            raise ValueError(f"TaskStream.pool_size must be an integer >= 1, got {self.pool_size!r}")
        if self.kind == "trace" and not isinstance(self.trace, str):
            raise ValueError(f"TaskStream.trace must be a CSV file's path, got {self.trace!r}")
        if self.trace_sha256 is not None and self.kind != "trace":
            raise ValueError("TaskStream.trace_sha256 applies to a 'trace' stream only")

    def rate_at(self, steps: np.ndarray) -> np.ndarray:
        """The Poisson rate (tasks per step) at each step of ``steps``."""
        if self.rate is not None:
            return np.full(len(steps), float(self.rate))
        starts = np.array([start for start, _ in self.rates])
        values = np.array([rate for _, rate in self.rates], dtype=float)
        return values[np.searchsorted(starts, steps, side="right") - 1]


@dataclass(frozen=True)
class Disruption:
    """Incidents that stop an AMR where it is for a while: breakdowns, or short delays.

    While up, an AMR meets one with probability ``prob`` at each boundary ``t >= 1`` (a geometric time between
    incidents); it then stops for a whole number of steps drawn uniformly from ``[min_steps, max_steps]``.

    Attributes:
        prob: Probability per AMR and step, in [0, 1].
        min_steps: Shortest duration (steps, >= 1).
        max_steps: Longest duration (steps, >= ``min_steps``).
    """

    prob: float
    min_steps: int = 15
    max_steps: int = 50

    def __post_init__(self) -> None:
        if not _is_real(self.prob) or not 0.0 <= self.prob <= 1.0:
            raise ValueError(f"Disruption.prob must be a probability in [0, 1], got {self.prob!r}")
        if not is_int(self.min_steps) or not 1 <= self.min_steps <= 1_000_000:
            raise ValueError(f"Disruption.min_steps must be an integer in [1, 1000000], got {self.min_steps!r}")
        if not is_int(self.max_steps) or not self.min_steps <= self.max_steps <= 1_000_000:
            raise ValueError(
                f"Disruption.max_steps must be an integer in [min_steps={self.min_steps}, 1000000], "
                f"got {self.max_steps!r}"
            )


ON_BREAKDOWN = ("resume", "release")
"""What happens to a broken-down AMR's task (``SimConfig.on_breakdown``)."""

LIFELONG_DEFAULTS = {"stream": TaskStream(), "horizon": None, "warmup": 0, "max_visible": None, "breakdowns": None,
                     "delays": None, "on_breakdown": "resume"}
"""The :class:`SimConfig` fields of lifelong scenarios, at the values that make a batch replication (the paper's).
:func:`~warehouse_marl.core.scenarios.config_sha256` leaves fields at these values out, so the paper's configs
keep their sha256."""


@dataclass(frozen=True)
class SimConfig:
    """Everything about a replication except the map and the seed.

    Attributes:
        num_amrs: Fleet size.
        num_tasks: Tasks generated at t = 0 (the paper: 20).
        speed_cells: Cells (ft) an AMR moves per time step (the paper: 4).
        load_steps: Time steps to load at a pickup (the paper: 15).
        unload_steps: Time steps to unload at a drop-off (the paper: 15).
        retrieval_prob: Probability that a task is a retrieval (shelf to dock)
            rather than a storage (dock to shelf); the paper: 1/2.
        max_steps: Safety cap; a replication still running then is truncated.
        traffic: The traffic rules.
        stream: How tasks arrive (:class:`TaskStream`; the paper's batch by default).
        horizon: Lifelong scenarios: the boundary at which a replication ends (``None``: a batch replication
            ends at its last delivery). Needed by every stream but ``"batch"``.
        warmup: Steps at the start left out of the lifelong measures (below ``horizon``).
        max_visible: Most unassigned tasks a dispatcher sees at once, the oldest first (the rest wait in arrival
            order); ``None``: all of them.
        breakdowns: AMR breakdowns (:class:`Disruption`), or ``None``.
        delays: Short delays (:class:`Disruption`; the task always resumes), or ``None``.
        on_breakdown: A broken-down AMR's task: ``"resume"`` (the default: it carries on after the repair), or
            ``"release"`` (a task not yet picked up goes back to the unassigned tasks; a loaded one resumes).
    """

    num_amrs: int
    num_tasks: int = 20
    speed_cells: int = 4
    load_steps: int = 15
    unload_steps: int = 15
    retrieval_prob: float = 0.5
    max_steps: int = 20_000
    traffic: TrafficRules = field(default_factory=TrafficRules)
    stream: TaskStream = field(default_factory=TaskStream)
    horizon: int | None = None
    warmup: int = 0
    max_visible: int | None = None
    breakdowns: Disruption | None = None
    delays: Disruption | None = None
    on_breakdown: str = "resume"

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("num_amrs", 1, 64),
            ("num_tasks", 1, 10_000),
            ("speed_cells", 1, 100),
            ("load_steps", 0, 10_000),
            ("unload_steps", 0, 10_000),
            ("max_steps", 1, 10_000_000),
        ):
            value = getattr(self, name)
            if not is_int(value) or not lo <= value <= hi:
                raise ValueError(f"SimConfig.{name} must be an integer in [{lo}, {hi}], got {value!r}")
        if not _is_real(self.retrieval_prob) or not 0.0 <= self.retrieval_prob <= 1.0:
            raise ValueError(f"SimConfig.retrieval_prob must be a number in [0, 1], got {self.retrieval_prob!r}")
        if not isinstance(self.traffic, TrafficRules):
            raise ValueError(f"SimConfig.traffic must be a TrafficRules, got {type(self.traffic).__name__}")
        if not isinstance(self.stream, TaskStream):
            raise ValueError(f"SimConfig.stream must be a TaskStream, got {type(self.stream).__name__}")
        if self.horizon is not None and (not is_int(self.horizon) or not 1 <= self.horizon <= self.max_steps):
            raise ValueError(f"SimConfig.horizon must be an integer in [1, max_steps={self.max_steps}], "
                             f"got {self.horizon!r}")
        if self.stream.kind != "batch" and self.horizon is None:
            raise ValueError(f"SimConfig.horizon is needed by a {self.stream.kind!r} stream")
        if not is_int(self.warmup) or self.warmup < 0:
            raise ValueError(f"SimConfig.warmup must be an integer >= 0, got {self.warmup!r}")
        if self.warmup and (self.horizon is None or self.warmup >= self.horizon):
            raise ValueError(f"SimConfig.warmup must be below the horizon ({self.horizon}), got {self.warmup!r}")
        if self.max_visible is not None and (not is_int(self.max_visible) or self.max_visible < 1):
            raise ValueError(f"SimConfig.max_visible must be an integer >= 1, got {self.max_visible!r}")
        for name in ("breakdowns", "delays"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, Disruption):
                raise ValueError(f"SimConfig.{name} must be a Disruption or None, got {type(value).__name__}")
            if value is not None and self.horizon is None:
                raise ValueError(f"SimConfig.{name} needs a horizon")
        if self.on_breakdown not in ON_BREAKDOWN:
            raise ValueError(f"SimConfig.on_breakdown must be one of {ON_BREAKDOWN}, got {self.on_breakdown!r}")

    @property
    def lifelong(self) -> bool:
        """A lifelong replication (it ends at the horizon), not the paper's batch."""
        return self.horizon is not None

    def replace(self, **changes) -> SimConfig:
        """A copy with ``changes`` (validated)."""
        return dataclasses.replace(self, **changes)

    def for_dispatcher(self) -> SimConfig:
        """The config as a dispatcher sees it in a request: a trace stream's file and sha256 left out (the file
        holds the future orders); every other field as it is (``self`` itself when nothing is left out)."""
        if self.stream.kind != "trace":
            return self
        return self.replace(stream=TaskStream("trace", trace=HIDDEN_TRACE))


HIDDEN_TRACE = "(not shown to dispatchers: the order log holds future arrivals)"
"""A dispatcher's view of a trace stream's file (:meth:`SimConfig.for_dispatcher`)."""


@dataclass(frozen=True)
class DispatchRules:
    """The rules of the paper's dispatching-agent view (its virtual environment), in one place.

    One episode walks the dispatching AMR, one cell a step, to a candidate pickup among the other ("active")
    AMRs following their routes (:class:`~warehouse_marl.core.dispatch_episode.DispatchEpisode`). Every other
    number of that view derives from these fields: the planner expert's costs (:meth:`in_moves`), the penalty in
    moves of ``planner-traffic``, the action count.

    | rule | field | value | source |
    |---|---|---|---|
    | a move onto a free cell | ``reward_move`` | -0.05 | paper, section 3.2 |
    | reaching a candidate pickup (ends the episode) | ``reward_pickup`` | +2.5 | paper, section 3.2 |
    | meeting an active AMR (ends the episode) | ``reward_conflict`` | -2.5 | paper, section 3.2 |
    | a move into an obstacle (the AMR stays put) | ``reward_obstacle`` | -0.5 | paper, section 3.2 |
    | steps before the episode is cut off | ``max_steps`` | 100 | paper, section 3.2 |
    | most candidate pickups of a sampled episode | ``max_pickups`` | 15 | paper, section 3.2 |
    | frames stacked in an observation | ``num_frames`` | 4 | paper, Table 1 |
    | "traffic": closer than this to an active AMR | ``traffic_radius_ft`` | 4.0 ft | paper, section 4 |
    | the moves, action ``k`` = ``actions[k]`` | ``actions`` | N, S, W, E | paper (4 moves); order ours |
    | subtracted per step ending within the radius | ``near_penalty`` | 0 | ours (a training aid) |

    Attributes:
        reward_move: Reward of a move onto a free cell.
        reward_pickup: Reward of reaching a candidate pickup.
        reward_conflict: Reward of a conflict (same cell as an active AMR, or a swap).
        reward_obstacle: Reward of a move into an obstacle or off the map.
        max_steps: Steps before truncation.
        max_pickups: Most candidate pickups of a paper-mode episode.
        num_frames: Frames in an observation's stack.
        traffic_radius_ft: A pass is coming closer than this (Euclidean, cell centres) to an active AMR.
        actions: Names of the moves: north (row - 1), south, west (col - 1), east.
        near_penalty: Reward subtracted when a step ends within ``traffic_radius_ft`` of an active AMR (>= 0).
    """

    reward_move: float = -0.05
    reward_pickup: float = 2.5
    reward_conflict: float = -2.5
    reward_obstacle: float = -0.5
    max_steps: int = 100
    max_pickups: int = 15
    num_frames: int = 4
    traffic_radius_ft: float = 4.0
    actions: tuple[str, ...] = ("N", "S", "W", "E")
    near_penalty: float = 0.0

    def __post_init__(self) -> None:
        for name in ("reward_move", "reward_pickup", "reward_conflict", "reward_obstacle"):
            if not _is_real(getattr(self, name)):
                raise ValueError(f"DispatchRules.{name} must be a finite number, got {getattr(self, name)!r}")
        if not self.reward_move < 0:
            raise ValueError(f"DispatchRules.reward_move must be < 0 (it is the unit of cost), got {self.reward_move!r}")
        for name, lo, hi in (("max_steps", 1, 100_000), ("max_pickups", 1, 100_000), ("num_frames", 1, 64)):
            value = getattr(self, name)
            if not is_int(value) or not lo <= value <= hi:
                raise ValueError(f"DispatchRules.{name} must be an integer in [{lo}, {hi}], got {value!r}")
        if not _is_real(self.traffic_radius_ft) or not 0 < self.traffic_radius_ft <= 100:
            raise ValueError(
                f"DispatchRules.traffic_radius_ft must be a number in (0, 100], got {self.traffic_radius_ft!r}"
            )
        if tuple(self.actions) != ("N", "S", "W", "E"):
            raise ValueError(f"DispatchRules.actions are the grid's moves ('N', 'S', 'W', 'E'), got {self.actions!r}")
        if not _is_real(self.near_penalty) or self.near_penalty < 0:
            raise ValueError(f"DispatchRules.near_penalty must be a number >= 0, got {self.near_penalty!r}")

    @property
    def num_actions(self) -> int:
        """How many actions there are (4)."""
        return len(self.actions)

    def in_moves(self, reward: float) -> float:
        """A (negative) reward as a cost in moves: ``reward / reward_move`` (-0.5 is 10 moves), to 9 decimals."""
        return round(reward / self.reward_move, 9)

    def penalty_in_moves(self, penalty: float) -> float:
        """A penalty (subtracted from the reward) in moves: ``penalty / -reward_move`` (0.15 is 3), to 9 decimals."""
        return round(penalty / -self.reward_move, 9)

    def replace(self, **changes) -> DispatchRules:
        """A copy with ``changes`` (validated)."""
        return dataclasses.replace(self, **changes)


PAPER_DISPATCH = DispatchRules()
"""The paper's dispatching-agent rules (every default of :class:`DispatchRules`)."""

TRAINING_NEAR_PENALTY = 0.15
"""Ours: the traffic penalty of the shipped DQN models' ``cpu`` recipe, and of ``planner-traffic`` (3 moves)."""
