"""Scenarios: a map, a fleet and the rules, under a versioned id.

``S1A2-v0``, ``S2A3-v0`` and ``S2A4-v0`` are the paper's three (``scenario_ids()``; each marked
``paper=True``, :func:`paper_scenario_ids`: the leaderboard's scenarios and the dispatching-agent Gymnasium ids
are derived from that mark).
The lifelong scenarios (``lifelong_scenario_ids()``, track ``"lifelong"``: tasks keep arriving until a horizon
of 5,000 steps, measured after a warm-up of 500; docs/scenarios.md) are benchmark scenarios too, on their own
track: ``S2A4-P70-v0``, ``S2A4-P85-v0``, ``S2A4-P95-v0`` (S2, 4 AMRs, Poisson arrivals at which STD keeps the fleet
about 70 / 85 / 95 % busy), ``S1A3-P85-v0``, ``S2A8-P85B-v0`` (breakdowns and delays), ``S2A8-K12-v0`` (a pool
of 12 tasks), ``W500A50-P85-v0``, ``W500A50-P85B-v0``, ``W500A50-K75-v0``. Whatever means "the benchmark's
scenarios" without naming a track (``scenario_ids()``, ``--scenario all``, the env ids, the leaderboard) means
the paper's track.
``W500A50-v0`` is an example scenario, not from the paper, for scaling studies
(``example_scenario_ids()``): a 500 x 500 ft map and 50 AMRs; ``get_scenario``
finds it too, but the benchmark's seed sets, leaderboard and env tests are the
paper's three. Each carries
its map file's sha256, so every number reported for it is tied to exact map
bytes; any change to a map or a rule gets a new version.
"""

from __future__ import annotations

import functools
import hashlib
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from warehouse_marl.core.config import LIFELONG_DEFAULTS, Disruption, SimConfig, TaskStream, TrafficRules
from warehouse_marl.core.grid import MapError, WarehouseMap, load_map, map_sha256
from warehouse_marl.core.measures import primary_measure
from warehouse_marl.core.replication import run_policy
from warehouse_marl.core.sim import Simulation
from warehouse_marl.core.types import Metrics

# The v0 traffic rules, ours, chosen by calibration against the paper's Tables 2-5 (docs/calibration.md):
# a contact between two travelling AMRs holds both 15 steps; a contact with an AMR that is loading, unloading
# or parked counts but holds nobody; each AMR in a new contact counts one event.
V0_TRAFFIC = TrafficRules(
    radius_ft=4.0,
    hold_steps=15,
    holders="all",
    handling_contacts="count",
    parked_contacts="count",
    event_unit="amr",
)


def config_sha256(config: SimConfig) -> str:
    """The sha256 of a :class:`SimConfig` as canonical JSON (sorted keys): changes with any rule or fleet field.

    Lifelong fields at their batch values (:data:`~warehouse_marl.core.config.LIFELONG_DEFAULTS`) are left out,
    so a batch config hashes as it did before those fields existed.
    """
    import dataclasses
    import json

    data = dataclasses.asdict(config)
    for name, default in LIFELONG_DEFAULTS.items():
        if getattr(config, name) == default:
            del data[name]
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def maps_dir() -> Path:
    """The folder of the shipped maps (inside the installed package, or the checkout's ``maps/``)."""
    packaged = Path(str(resources.files("warehouse_marl"))) / "maps"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent.parent / "maps"


_MAPS: dict[tuple[str, str | None, str], WarehouseMap] = {}  # (map_path, sha256, cwd): a scenario's map, loaded


@functools.lru_cache(maxsize=32)
def _load_cached(path: str, sha256: str | None) -> WarehouseMap:
    wmap = load_map(path)
    if sha256 is not None and wmap.sha256 != sha256:
        raise MapError(
            f"{path}:0:0: sha256 {wmap.sha256[:12]}... does not match the scenario's {sha256[:12]}...; "
            "a changed map needs a new scenario version"
        )
    return wmap


@dataclass(frozen=True)
class Scenario:
    """A map, a fleet and the rules, under a versioned id.

    Attributes:
        id: Versioned id, e.g. ``"S2A4-v0"``.
        map_path: The map file: a name in the shipped ``maps/`` folder or a path.
        map_sha256: The map file's sha256; loading checks it (``None``: unchecked).
        config: Fleet size, task count and rules.
        description: One line for listings.
        paper: One of the paper's scenarios (section 4): on the leaderboard, with published seed sets and a
            dispatching-agent Gymnasium id.

    ``track`` (``"paper"`` or ``"lifelong"``) and ``primary`` (the measure a scenario is ranked by) follow from
    the config.
    """

    id: str
    map_path: str
    map_sha256: str | None
    config: SimConfig
    description: str = ""
    paper: bool = False

    def __post_init__(self) -> None:
        name, sep, version = self.id.rpartition("-v")
        if not sep or not name or not version.isdigit():
            raise ValueError(f"Scenario.id must look like 'NAME-vN', got {self.id!r}")
        if not isinstance(self.config, SimConfig):
            raise TypeError(f"Scenario.config must be a SimConfig, got {type(self.config).__name__}")

    @property
    def track(self) -> str:
        """``"lifelong"`` for a lifelong config (a horizon), else ``"paper"`` (the paper's batch of tasks)."""
        return "lifelong" if self.config.lifelong else "paper"

    @property
    def primary(self) -> str:
        """The measure the scenario is ranked by (:func:`~warehouse_marl.core.measures.primary_measure`):
        ``"makespan"`` (batch), ``"flow_mean"`` (Poisson or trace arrivals) or ``"throughput"`` (a pool)."""
        return primary_measure(self.config)

    @property
    def name(self) -> str:
        """The id without its version, e.g. ``"S2A4"``."""
        return self.id.rpartition("-v")[0]

    def resolved_map_path(self) -> Path:
        """The map file: ``map_path`` if it exists as given, else that name in :func:`maps_dir`."""
        path = Path(self.map_path)
        return path if path.is_absolute() or path.exists() else maps_dir() / self.map_path

    @property
    def config_sha256(self) -> str:
        """The sha256 of the rules and fleet (:func:`config_sha256`): an entry is tied to them as to the map."""
        return config_sha256(self.config)

    def load_map(self) -> WarehouseMap:
        """The scenario's map (cached per process), checked against ``map_sha256`` and against the config
        (:func:`check_config_fits_map`)."""
        key = (self.map_path, self.map_sha256, os.getcwd())  # a relative map path depends on the folder
        wmap = _MAPS.get(key)
        if wmap is None:
            wmap = _load_cached(str(self.resolved_map_path()), self.map_sha256)
            check_config_fits_map(self.config, wmap, self.id)
            _MAPS[key] = wmap
        return wmap

    def simulation(self, seed: int) -> Simulation:
        """A fresh replication with this seed."""
        return Simulation(self.load_map(), self.config, seed)

    def run(self, policy, seed: int) -> Metrics:
        """Run one replication under ``policy``; a pure function of (scenario, seed, policy)."""
        return run_policy(self.simulation(seed), policy)


def check_config_fits_map(config: SimConfig, wmap: WarehouseMap, scenario_id: str = "") -> None:
    """Refuse a config the map cannot hold, before any replication starts.

    Raises:
        ValueError: A task pool larger than the map's shelf locations (a pool's tasks are distinct work
            at once; the message names both numbers and the map).
    """
    stream = config.stream
    shelves = len(wmap.shelf_cells)
    if stream.kind == "pool" and stream.pool_size > shelves:
        where = f"{scenario_id}: " if scenario_id else ""
        raise ValueError(f"{where}pool_size {stream.pool_size} exceeds the {shelves} shelf locations of {wmap.name}")


TRACKS = ("paper", "lifelong")
"""The benchmark's tracks: the paper's batch scenarios, and the lifelong ones (:attr:`Scenario.track`)."""

_SCENARIOS: dict[str, Scenario] = {}
_EXAMPLES: dict[str, Scenario] = {}  # not from the paper: found by get_scenario, not listed by scenario_ids


def register_scenario(scenario: Scenario, *, example: bool = False) -> Scenario:
    """Add a scenario to the registry (an id may be registered once); ``example``: not a benchmark scenario."""
    registry = _EXAMPLES if example else _SCENARIOS
    if scenario.id in {**_SCENARIOS, **_EXAMPLES} and registry.get(scenario.id) != scenario:
        raise ValueError(f"scenario {scenario.id!r} is already registered differently")
    registry[scenario.id] = scenario
    return scenario


def scenario_ids(track: str | None = "paper") -> list[str]:
    """Registered benchmark scenario ids of a track, sorted.

    Args:
        track: ``"paper"`` (the default: what "the benchmark's scenarios" means), ``"lifelong"``, or ``None``
            for both tracks.

    Raises:
        ValueError: Unknown track.
    """
    if track is not None and track not in TRACKS:
        raise ValueError(f"unknown track {track!r}; valid: {', '.join(TRACKS)}")
    return sorted(sid for sid, s in _SCENARIOS.items() if track is None or s.track == track)


def lifelong_scenario_ids() -> list[str]:
    """Registered lifelong benchmark scenario ids (track ``"lifelong"``), sorted."""
    return scenario_ids("lifelong")


def paper_scenario_ids() -> list[str]:
    """The paper's scenario ids (marked ``paper=True``), sorted: the leaderboard's scenarios."""
    return sorted(sid for sid, s in _SCENARIOS.items() if s.paper)


def example_scenario_ids() -> list[str]:
    """Registered example scenario ids (not from the paper), sorted."""
    return sorted(_EXAMPLES)


def get_scenario(name: str) -> Scenario:
    """A registered scenario by id (``"S2A4-v0"``) or bare name (``"S2A4"``: latest version), any case.

    Raises:
        KeyError: Unknown name; the message lists the registered ids.
    """
    every = {**_SCENARIOS, **_EXAMPLES}
    by_id = {sid.lower(): s for sid, s in every.items()}
    if name.lower() in by_id:
        return by_id[name.lower()]
    versions = [s for s in every.values() if s.name.lower() == name.lower()]
    if not versions:
        registered = scenario_ids() + lifelong_scenario_ids() + example_scenario_ids()
        raise KeyError(f"unknown scenario {name!r}; registered: {', '.join(registered)}")
    return max(versions, key=lambda s: int(s.id.rpartition("-v")[2]))


def custom_scenario(map_path: str | Path, num_amrs: int, scenario_id: str | None = None, **config) -> Scenario:
    """A scenario from a user's map file and fleet size (not registered).

    Args:
        map_path: The map file (format: ``maps/README.md``); validated now.
        num_amrs: Fleet size.
        scenario_id: Defaults to ``"<map name>A<num_amrs>-v0"``.
        **config: Other :class:`SimConfig` fields (``traffic`` defaults to the v0 rules), lifelong ones
            included (``stream``, ``horizon``, ``warmup``, ...).

    Raises:
        MapError: The map file is missing or malformed.
        ValueError: A bad config field, or a config the map cannot hold (:func:`check_config_fits_map`); one
            line naming the field and value.
    """
    path = Path(map_path).resolve()
    sha = map_sha256(path.read_bytes()) if path.is_file() else None
    wmap = _load_cached(str(path), sha)
    config.setdefault("traffic", V0_TRAFFIC)
    try:
        sim_config = SimConfig(num_amrs=num_amrs, **config)
    except TypeError as exc:  # an unknown keyword: say which, in one line
        raise ValueError(f"custom_scenario: {exc}".replace("SimConfig.__init__() ", "SimConfig ")) from None
    scenario = Scenario(
        id=scenario_id or f"{wmap.name}A{num_amrs}-v0",
        map_path=str(path),
        map_sha256=wmap.sha256,
        config=sim_config,
        description=f"custom: {path.name} with {num_amrs} AMRs",
    )
    check_config_fits_map(sim_config, wmap, scenario.id)
    return scenario


S1_SHA256 = "a67ecf5135cb043c3c1b7f3d20dff1732e4ff2b2f8e209640410a6585a8d1241"
S2_SHA256 = "67f77be12abd027da01c210ff9851098b7eba92faf0206251cb06b02557fb1b1"

S1A2 = register_scenario(Scenario("S1A2-v0", "S1.txt", S1_SHA256, SimConfig(num_amrs=2, traffic=V0_TRAFFIC),
                                  "S1 (LiDAR-mapped building), 2 AMRs", paper=True))
S2A3 = register_scenario(Scenario("S2A3-v0", "S2.txt", S2_SHA256, SimConfig(num_amrs=3, traffic=V0_TRAFFIC),
                                  "S2 (regular virtual layout), 3 AMRs", paper=True))
S2A4 = register_scenario(Scenario("S2A4-v0", "S2.txt", S2_SHA256, SimConfig(num_amrs=4, traffic=V0_TRAFFIC),
                                  "S2 (regular virtual layout), 4 AMRs", paper=True))

W500_SHA256 = "0649a841af158204193abf4d7a90156cb2eb314fafc46695ae72d0f9da5938cf"

W500A50 = register_scenario(
    Scenario("W500A50-v0", "W500.txt", W500_SHA256, SimConfig(num_amrs=50, num_tasks=200, traffic=V0_TRAFFIC),
             "example, not from the paper: W500 (500 x 500 ft, 2,000 shelf locations, 40 docks), 50 AMRs, 200 tasks"),
    example=True,
)

# The lifelong track. Every scenario: a horizon of 5,000 steps, the first 500 left out of the measures, the v0
# traffic rules, and a dispatcher that sees the oldest 32 unassigned tasks (100 on W500).
LIFELONG_HORIZON = 5000
LIFELONG_WARMUP = 500
LIFELONG_BREAKDOWNS = Disruption(0.001, 15, 50)
LIFELONG_DELAYS = Disruption(0.002, 1, 10)

# Poisson rates (tasks per step) at which STD's mean utilisation on the dev seeds is about the target in the
# scenario's name (P70: 0.70, P85: 0.85, P95: 0.95), found once by bisection: benchmarks/calibrate_lifelong.py.
# W500A50-P85B: the bisection's bracket 0.1347 -> 0.8447, 0.1411 -> 0.8709 interpolated to 0.136, which the
# script then measured at 0.8505 (``--only W500A50-P85B --start 0.136``, 2 dev seeds).
LIFELONG_RATES = {
    "S2A4-P70": 0.0385,
    "S2A4-P85": 0.04876,
    "S2A4-P95": 0.05665,
    "S1A3-P85": 0.03586,
    "S2A8-P85B": 0.0744,
    "W500A50-P85": 0.1225,
    "W500A50-P85B": 0.136,
}


def lifelong_config(num_amrs: int, stream: TaskStream, *, max_visible: int = 32, disrupted: bool = False) -> SimConfig:
    """A lifelong scenario's config: the track's horizon, warm-up and rules, with ``stream``; ``disrupted``:
    with the track's breakdowns and delays, and a broken-down AMR's unpicked task released."""
    extra = {"breakdowns": LIFELONG_BREAKDOWNS, "delays": LIFELONG_DELAYS, "on_breakdown": "release"}
    extra = extra if disrupted else {}
    return SimConfig(num_amrs=num_amrs, traffic=V0_TRAFFIC, stream=stream, horizon=LIFELONG_HORIZON,
                     warmup=LIFELONG_WARMUP, max_visible=max_visible, **extra)


def _poisson(name: str) -> TaskStream:
    return TaskStream("poisson", rate=LIFELONG_RATES[name])


_DISRUPTED = "breakdowns (0.001 per AMR-step, 15-50 steps) and delays (0.002, 1-10 steps), unpicked tasks released"
for _sid, _map, _sha, _config, _text in (
    ("S2A4-P70-v0", "S2.txt", S2_SHA256, lifelong_config(4, _poisson("S2A4-P70")), "S2, 4 AMRs, Poisson, STD ~70% busy"),
    ("S2A4-P85-v0", "S2.txt", S2_SHA256, lifelong_config(4, _poisson("S2A4-P85")), "S2, 4 AMRs, Poisson, STD ~85% busy"),
    ("S2A4-P95-v0", "S2.txt", S2_SHA256, lifelong_config(4, _poisson("S2A4-P95")), "S2, 4 AMRs, Poisson, STD ~95% busy"),
    ("S1A3-P85-v0", "S1.txt", S1_SHA256, lifelong_config(3, _poisson("S1A3-P85")), "S1, 3 AMRs, Poisson, STD ~85% busy"),
    ("S2A8-P85B-v0", "S2.txt", S2_SHA256, lifelong_config(8, _poisson("S2A8-P85B"), disrupted=True),
     f"S2, 8 AMRs, Poisson, STD ~85% busy; {_DISRUPTED}"),
    ("S2A8-K12-v0", "S2.txt", S2_SHA256, lifelong_config(8, TaskStream("pool", pool_size=12)),
     "S2, 8 AMRs, a pool of 12 tasks (each delivery reveals the next)"),
    ("W500A50-P85-v0", "W500.txt", W500_SHA256, lifelong_config(50, _poisson("W500A50-P85"), max_visible=100),
     "W500, 50 AMRs, Poisson, STD ~85% busy"),
    ("W500A50-P85B-v0", "W500.txt", W500_SHA256,
     lifelong_config(50, _poisson("W500A50-P85B"), max_visible=100, disrupted=True),
     f"W500, 50 AMRs, Poisson, STD ~85% busy; {_DISRUPTED}"),
    ("W500A50-K75-v0", "W500.txt", W500_SHA256,
     lifelong_config(50, TaskStream("pool", pool_size=75), max_visible=100),
     "W500, 50 AMRs, a pool of 75 tasks (each delivery reveals the next)"),
):
    register_scenario(Scenario(_sid, _map, _sha, _config, _text))

__all__ = [
    "LIFELONG_RATES", "S1_SHA256", "S2_SHA256", "TRACKS", "V0_TRAFFIC", "W500_SHA256", "Scenario",
    "check_config_fits_map", "config_sha256", "custom_scenario", "example_scenario_ids", "get_scenario",
    "lifelong_config", "lifelong_scenario_ids", "maps_dir", "paper_scenario_ids", "register_scenario",
    "scenario_ids",
]
