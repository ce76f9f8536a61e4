"""Lifelong replications on the compiled engine against the Python engine (``core/sim.py``, the reference).

For every task stream (Poisson at one rate and at piecewise rates, a pool, a trace from a CSV), with and without
breakdowns and delays under both ``on_breakdown`` rules, with ``max_visible`` small and unset, on S2 with 4 and 8
AMRs and on a tiny map: ``run_std`` leaves the same metrics (the lifelong measures included), per-task times,
events and end state on both engines; a :class:`CompiledRun` driven by random valid choices poses the same
requests, field by field, as the Python engine driven by the same choices; and :class:`StdContinuations` equal a
fork's dispatch then ``run_std`` (knowing no future arrival or incident). Without numba these skip.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from tests.helpers import REPO_ROOT, TINY_ROWS, KernelSpy, grid, map_text
from tests.test_compiled import assert_same_request
from tests.test_jit import end_state
from tests.test_reference import RandomWaypoints
from warehouse_marl.core import kernel as kernel_module
from warehouse_marl.core import routing
from warehouse_marl.core.compiled import CompiledRun, StdContinuations
from warehouse_marl.core.config import Disruption, SimConfig, TaskStream
from warehouse_marl.core.grid import WarehouseMap, parse_map
from warehouse_marl.core.replication import open_replication, run_policy
from warehouse_marl.core.scenarios import V0_TRAFFIC, get_scenario
from warehouse_marl.core.sim import Simulation
from warehouse_marl.core.types import InvalidDecision, TaskSet
from warehouse_marl.policies import ShortestTravelDistance

numba = pytest.importorskip("numba", reason="the compiled engine needs numba")

S2 = get_scenario("S2A4").load_map()
TINY = grid(*TINY_ROWS)
# TINY: shelves at (1, 1), (1, 4), (1, 7); docks at (5, 1), (5, 8).
TRACE_ROWS = ["0,1,1,5,1", "0,5,8,1,4", "3,1,7,5,8", "40,5,1,1,7", "41,1,4,5,1", "90,1,1,5,8", "200,5,8,1,1",
              "201,1,7,5,1", "202,1,4,5,8", "350,5,1,1,4", "500,1,1,5,1", "501,5,8,1,7", "700,1,4,5,8"]

STREAMS = {  # name: (map, AMRs, stream, horizon)
    "poisson-S2A4": (S2, 4, lambda trace: TaskStream("poisson", rate=0.05), 1200),
    "rates-S2A8": (S2, 8, lambda trace: TaskStream("poisson", rates=((0, 0.03), (300, 0.12), (700, 0.06))), 1000),
    "pool-S2A8": (S2, 8, lambda trace: TaskStream("pool", pool_size=12), 900),
    "trace-tiny": (TINY, 2, lambda trace: TaskStream("trace", trace=str(trace)), 900),
    "poisson-tiny": (TINY, 3, lambda trace: TaskStream("poisson", rate=0.03), 800),
}
INCIDENTS = {  # name: the config fields
    "none": {},
    "resume": {"breakdowns": Disruption(0.006, 15, 60), "delays": Disruption(0.01, 1, 8), "on_breakdown": "resume"},
    "release": {"breakdowns": Disruption(0.008, 15, 60), "delays": Disruption(0.008, 1, 8),
                "on_breakdown": "release"},
}
CASES = [(s, i, v) for s in STREAMS for i in INCIDENTS for v in (None, 3)]
CASE_IDS = [f"{s}-{i}-visible{v}" for s, i, v in CASES]


@pytest.fixture(scope="module")
def trace(tmp_path_factory):
    """A small trace CSV on the tiny map."""
    path = tmp_path_factory.mktemp("trace") / "orders.csv"
    path.write_text("\n".join(["arrival,pickup_row,pickup_col,dropoff_row,dropoff_col", *TRACE_ROWS]) + "\n")
    return path


def case(stream: str, incidents: str, visible: int | None, trace) -> tuple:
    """The map and config of one case."""
    wmap, amrs, make_stream, horizon = STREAMS[stream]
    config = SimConfig(num_amrs=amrs, traffic=V0_TRAFFIC, stream=make_stream(trace), horizon=horizon,
                       warmup=100, max_visible=visible, **INCIDENTS[incidents])
    return wmap, config


def lifelong_state(sim: Simulation, metrics) -> str:
    """:func:`end_state` and the lifelong state (per-task times, reveals, incidents, idle spells, the measures),
    as its ``repr`` (so that a measure without tasks in its window, NaN, equals itself)."""
    return repr((*end_state(sim, metrics), metrics.lifelong, sim.release.tolist(), sim.dispatch_time.tolist(),
                 sim.revealed, sim._next_incident, sim._idle_before, sim.broken_until, [int(s) for s in sim._resume]))


def same_metrics(ours, theirs) -> bool:
    """Equal metrics, the lifelong measures and per-AMR and per-task arrays included (NaN equal to NaN)."""
    return repr(ours.summary()) == repr(theirs.summary()) and all(
        np.array_equal(getattr(ours, f), getattr(theirs, f))
        for f in ("amr_distance", "amr_hold_steps", "amr_idle_steps", "delivery_times"))


def run_std_on(make, jit: bool, monkeypatch) -> tuple:
    """``make().run_std()`` on the compiled (``jit``) or the Python engine: its lifelong end state."""
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1" if jit else "0")
    sim = make()
    return lifelong_state(sim, sim.run_std())


@pytest.mark.parametrize("stream, incidents, visible", CASES, ids=CASE_IDS)
def test_run_std_is_the_python_engines(stream, incidents, visible, trace, monkeypatch):
    wmap, config = case(stream, incidents, visible, trace)
    spy = KernelSpy(kernel_module.compiled_kernel())
    monkeypatch.setattr(kernel_module, "_kernel", spy)
    for seed in (1, 2):
        ours = run_std_on(lambda seed=seed: Simulation(wmap, config, seed), True, monkeypatch)
        theirs = run_std_on(lambda seed=seed: Simulation(wmap, config, seed), False, monkeypatch)
        assert ours == theirs
    assert spy.calls == 2  # the compiled engine ran (it did not fall back)


def test_the_cases_exercise_the_lifelong_rules(trace, monkeypatch):
    """The cases above meet what they are meant to test: parking and waking, releases, broken handling, reveals
    by delivery, an early end, and STD choosing among the visible tasks only."""
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
    seen = set()
    for stream, incidents, visible in CASES:
        wmap, config = case(stream, incidents, visible, trace)
        sim = Simulation(wmap, config, 1)
        metrics = sim.run_std()
        if (metrics.amr_idle_steps > 0).any() and sum(sim._idle_before) > 0:
            seen.add("woke from parking")
        if metrics.lifelong.lost_steps > 0:
            seen.add("incidents")
        if config.stream.kind == "pool" and sim.revealed > config.stream.pool_size:
            seen.add("pool reveals")
        if sim.time < config.horizon:
            seen.add("early end")
        if visible is not None and metrics.lifelong.backlog > visible:
            seen.add("hidden tasks")
    assert seen == {"woke from parking", "incidents", "pool reveals", "early end", "hidden tasks"}


@pytest.mark.parametrize("stream, incidents, visible", CASES, ids=CASE_IDS)
def test_request_by_request(stream, incidents, visible, trace):
    """A compiled run and the Python engine driven by the same random choices (a third with waypoints)."""
    wmap, config = case(stream, incidents, visible, trace)
    seed = 3
    sim, run = Simulation(wmap, config, seed), CompiledRun(Simulation(wmap, config, seed))
    policy = RandomWaypoints()
    policy.reset(np.random.default_rng(seed))
    requests = 0
    while sim.request is not None:
        request = sim.request
        requests += 1
        assert (run.requesting_amr, run.queue, run.time, run.revealed) == (request.amr, request.queue,
                                                                           request.time, sim.revealed)
        assert run.std_choice() == sim.std_choice()
        assert run.assigned.tolist() == sim.assigned.tolist() and run.num_delivered == sim.num_delivered
        assert run.dispatch_time.tolist() == sim.dispatch_time.tolist()
        assert run.release.tolist() == sim.release.tolist()
        assert_same_request(run.request, request)
        choice = policy(request)
        try:
            sim.dispatch(choice)
        except InvalidDecision as exc:  # an unreachable waypoint: both engines refuse it alike, and go on
            with pytest.raises(InvalidDecision) as raised:
                run.dispatch(choice)
            assert str(raised.value) == str(exc)
            choice = int(choice.task)
            sim.dispatch(choice)
        run.dispatch(choice)
    assert requests > 10 and run.done and run.requesting_amr is None
    built = run.simulation()
    assert lifelong_state(built, run.metrics()) == lifelong_state(sim, sim.metrics())


def test_a_hidden_or_unrevealed_task_is_refused_alike(monkeypatch):
    """Beyond ``max_visible``, or not yet arrived: both engines refuse the task with the same message."""
    config = SimConfig(num_amrs=4, traffic=V0_TRAFFIC, stream=TaskStream("poisson", rate=0.08), horizon=1000,
                       max_visible=2)
    sim, run = Simulation(S2, config, 4), CompiledRun(Simulation(S2, config, 4))
    refused = 0
    while sim.request is not None:
        visible = sim.request.tasks.ids.tolist()
        hidden = [k for k in np.flatnonzero(sim.assigned < 0).tolist() if k not in visible][:2]
        for bad in hidden:
            with pytest.raises(InvalidDecision) as python:
                sim.dispatch(bad)
            with pytest.raises(InvalidDecision) as compiled:
                run.dispatch(bad)
            assert str(compiled.value) == str(python.value)
            refused += 1
        sim.dispatch(visible[-1])
        run.dispatch(visible[-1])
    assert refused > 20
    assert lifelong_state(run.simulation(), run.metrics()) == lifelong_state(sim, sim.metrics())


@pytest.mark.parametrize("stream, incidents", [("poisson-S2A4", "release"), ("rates-S2A8", "resume"),
                                               ("pool-S2A8", "release"), ("trace-tiny", "resume")])
@pytest.mark.parametrize("visible", [None, 3])
def test_std_continuations_are_a_forks_dispatch_then_run_std(stream, incidents, visible, trace, monkeypatch):
    """From a full simulation (which knows the future) and from a request's fork: each visible candidate's
    continuation equals the Python engine's fork, dispatch and ``run_std`` (no future arrival or incident)."""
    wmap, config = case(stream, incidents, visible, trace)
    sim, checked = Simulation(wmap, config, 5), 0
    while sim.request is not None:
        if sim.time % 3 == 0 or len(sim.queue) > 1:
            for source in (sim, sim.request.fork()):
                monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
                continuations = StdContinuations.of(source)
                assert continuations is not None
                for task in source.request.tasks.ids.tolist():
                    ours = continuations(task)
                    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
                    fork = source.fork()
                    fork.dispatch(task)
                    theirs = fork.run_std()
                    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
                    assert same_metrics(ours, theirs)
                    checked += 1
        monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
        sim.dispatch(sim.std_choice())
    assert checked > 10


def test_a_compiled_requests_fork_knows_no_future(monkeypatch):
    """A fork of a compiled run's request knows the revealed tasks only and no incident to come."""
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
    config = SimConfig(num_amrs=4, traffic=V0_TRAFFIC, stream=TaskStream("poisson", rate=0.05), horizon=1500,
                       **INCIDENTS["release"])
    run = CompiledRun(Simulation(S2, config, 6))
    std = ShortestTravelDistance()
    for _ in range(30):
        run.dispatch(std(run.request))
    fork = run.request.fork()
    assert len(fork.tasks) == fork.revealed == run.revealed < len(run.tasks)
    assert len(fork.disruptions) == 0 and len(run.disruptions) > 0
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
    python = run.simulation().request.fork().run_std()
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
    compiled = fork.run_std()
    assert same_metrics(compiled, python) and compiled.lifelong.lost_steps == 0


def test_scenario_runs_take_the_compiled_engine_for_lifelong_configs(monkeypatch):
    """``open_replication`` picks the compiled engine for a lifelong config, without a notice; ``run_policy``
    gives the Python engine's metrics."""
    config = SimConfig(num_amrs=8, traffic=V0_TRAFFIC, stream=TaskStream("pool", pool_size=12), horizon=800,
                       max_visible=5, **INCIDENTS["release"])
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert type(open_replication(Simulation(S2, config, 7))) is CompiledRun
        ours = run_policy(Simulation(S2, config, 7), ShortestTravelDistance())
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
    theirs = run_policy(Simulation(S2, config, 7), ShortestTravelDistance())
    assert same_metrics(ours, theirs)


class FinishingSpy(KernelSpy):
    """A :class:`KernelSpy` that also records how each kernel run ended (``STATUS_*``)."""

    def __init__(self, kernel) -> None:
        super().__init__(kernel)
        self.statuses: list[int] = []

    def run(self, *args):
        out = super().run(*args)
        self.statuses.append(int(args[0][self.kernel.P_STATUS]))
        return out


def _renamed(text: str, name: str) -> WarehouseMap:
    """A map file's text under another name (a new sha256: its own route table in the process-wide cache)."""
    lines = text.splitlines()
    return parse_map("\n".join([f"name: {name}", *lines[1:]]) + "\n")


@pytest.mark.parametrize("which", ["S2", "tiny"])
def test_without_a_dense_route_table_run_std_searches_routes_alike(which, trace, monkeypatch):
    """A route table over its memory budget (as W500's is): the kernel's own searches give the Python engine's
    routes and STD choices, event for event, batch and lifelong, and it ran to the end (no fallback)."""
    text = (REPO_ROOT / "maps" / "S2.txt").read_text() if which == "S2" else map_text(*TINY_ROWS)
    wmap = _renamed(text, f"{which} without a dense table")
    monkeypatch.setenv("WAREHOUSE_MARL_ROUTE_MEMORY",
                       str(routing.MIN_CACHED_FIELDS * wmap.num_cells * routing.FIELD_BYTES_PER_CELL))
    assert not routing.route_table(wmap).dense
    spy = FinishingSpy(kernel_module.compiled_kernel())
    monkeypatch.setattr(kernel_module, "_kernel", spy)
    amrs = 8 if which == "S2" else 3
    configs = [SimConfig(num_amrs=amrs, num_tasks=30, traffic=V0_TRAFFIC)]
    for stream, incidents, visible in CASES:
        if STREAMS[stream][0] is (S2 if which == "S2" else TINY) and visible == 3 and incidents != "none":
            configs.append(case(stream, incidents, visible, trace)[1].replace(num_amrs=amrs))
    for config in configs:
        for seed in (1, 2):
            ours = run_std_on(lambda config=config, seed=seed: Simulation(wmap, config, seed), True, monkeypatch)
            theirs = run_std_on(lambda config=config, seed=seed: Simulation(wmap, config, seed), False, monkeypatch)
            assert ours == theirs
    assert len(configs) >= 3 and spy.statuses == [spy.kernel.STATUS_DONE] * (2 * len(configs))


def test_without_a_dense_table_a_pickup_off_the_floor_area_falls_back(monkeypatch):
    """A custom task in a pocket no AMR reaches: the kernel's search finds no route and the Python engine runs
    instead, raising its own error."""
    rows = ["###########", "#S..S..S#.#", "#.......#.#", "#.##..##..#", "#.......###", "#D......D##",
            "###########"]  # the floor right of the wall is a pocket
    wmap = parse_map(map_text(*rows, name="pocket without a dense table"))
    monkeypatch.setenv("WAREHOUSE_MARL_ROUTE_MEMORY",
                       str(routing.MIN_CACHED_FIELDS * wmap.num_cells * routing.FIELD_BYTES_PER_CELL))
    assert not routing.route_table(wmap).dense
    pocket = 1 * wmap.shape[1] + 9  # (1, 9), in the pocket
    config = SimConfig(num_amrs=2, num_tasks=3, traffic=V0_TRAFFIC)
    base = Simulation(wmap, config, 1).tasks
    tasks = TaskSet(base.ids, base.kinds, base.pickup_cells.copy(), base.dropoff_cells, base.pickups,
                    base.dropoffs)
    tasks.pickup_cells[2] = pocket
    outcomes = []
    for jit in ("1", "0"):
        monkeypatch.setenv("WAREHOUSE_MARL_JIT", jit)
        with pytest.raises(ValueError) as raised:
            Simulation(wmap, config, 1, tasks=tasks).run_std()
        outcomes.append(str(raised.value))
    assert outcomes[0] == outcomes[1] and "has no route" in outcomes[0]
