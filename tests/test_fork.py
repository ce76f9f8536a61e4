"""Look-ahead support: ``Simulation.fork``, ``DispatchRequest.fork`` and the read-only request.

A fork taken anywhere in a replication, and one rebuilt from a request alone,
must have the live simulation's future exactly (metrics and event log), and
nothing a request exposes may be writable.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tests.helpers import Deterministic
from tests.strategies import SETTINGS, configs, examples, fits, seeds, warehouse_maps
from warehouse_marl.core import DispatchRequest, RouteTable, SimConfig, Simulation, TaskSet, WarehouseMap
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.policies import ShortestTravelDistance


def policy_for(name: str):
    return ShortestTravelDistance() if name == "std" else Deterministic()


def future(sim: Simulation, policy) -> tuple:
    """Run ``sim`` to its end; everything that must agree, events from the fork point on."""
    start = len(sim.events)
    m = sim.run(policy)
    return (m.makespan, m.mft, m.distance, m.traffic, m.contacts, m.truncated, m.delivered,
            m.amr_distance.tolist(), m.amr_hold_steps.tolist(), m.amr_idle_steps.tolist(),
            m.delivery_times.tolist(), sim.events[start:])


def same(a: tuple, b: tuple) -> bool:
    """Equal futures (an undefined MFT, NaN, equals itself)."""
    return a[0] == b[0] and (a[1] == b[1] or (np.isnan(a[1]) and np.isnan(b[1]))) and a[2:] == b[2:]


@settings(max_examples=examples(300), **SETTINGS)
@given(warehouse_maps(), configs(st.one_of(st.just(20_000), st.integers(1, 80))), seeds,
       st.sampled_from(["std", "other"]), st.integers(0, 30))
def test_request_fork_has_the_live_future(wmap, config, seed, policy_name, at):
    """At the ``at``-th request: the live run, ``sim.fork()`` and ``request.fork()`` end identically."""
    assume(fits(wmap, config))
    sim = Simulation(wmap, config, seed)
    policy = policy_for(policy_name)
    for _ in range(at):
        if sim.request is None:
            break
        sim.dispatch(policy(sim.request))
    assume(sim.request is not None)
    twin, rebuilt = sim.fork(), sim.request.fork()
    live = future(sim, policy)
    assert same(future(twin, policy), live)
    assert same(future(rebuilt, policy), live)


@settings(max_examples=examples(200), **SETTINGS)
@given(warehouse_maps(), configs(), seeds, st.sampled_from(["std", "other"]), st.integers(0, 200))
def test_fork_mid_step_has_the_live_future(wmap, config, seed, policy_name, until):
    """A fork taken at any boundary (paused with ``until``, requests or not) has the live future."""
    assume(fits(wmap, config))
    sim = Simulation(wmap, config, seed)
    policy = policy_for(policy_name)
    while sim.request is not None and sim.time < until:
        sim.dispatch(policy(sim.request), until=until)
    twin = sim.fork()
    assert same(future(twin, policy), future(sim, policy))


@settings(max_examples=examples(100), **SETTINGS)
@given(warehouse_maps(), configs(), seeds, st.integers(0, 10))
def test_fork_is_independent(wmap, config, seed, at):
    """Running a fork to its end leaves the original where it was."""
    assume(fits(wmap, config))
    sim = Simulation(wmap, config, seed)
    for _ in range(at):
        if sim.request is None:
            break
        sim.dispatch(ShortestTravelDistance()(sim.request))
    assume(sim.request is not None)
    before = (sim.time, list(sim.state), sim.assigned.tolist(), sim.delivery_time.tolist(), sim.cells.tolist(),
              sim.amr_distance.tolist(), sim.traffic, list(sim.hold_until), len(sim.events))
    sim.fork().run(Deterministic())
    sim.request.fork().run(Deterministic())
    after = (sim.time, list(sim.state), sim.assigned.tolist(), sim.delivery_time.tolist(), sim.cells.tolist(),
             sim.amr_distance.tolist(), sim.traffic, list(sim.hold_until), len(sim.events))
    assert after == before


@settings(max_examples=examples(200), **SETTINGS)
@given(warehouse_maps(), configs(st.one_of(st.just(20_000), st.integers(1, 80))), seeds)
def test_run_std_matches_std(wmap, config, seed):
    """The request-free STD fast path makes STD's choices exactly."""
    assume(fits(wmap, config))
    fast = Simulation(wmap, config, seed)
    m = fast.run_std()
    slow = Simulation(wmap, config, seed)
    ref = slow.run(ShortestTravelDistance())
    assert fast.events == slow.events
    assert (m.makespan, m.distance, m.traffic, m.delivery_times.tolist()) == (
        ref.makespan, ref.distance, ref.traffic, ref.delivery_times.tolist())
    assert fast.request is None and fast.done


def _arrays(obj, seen: set, path: str = "request"):
    """Every numpy array reachable from ``obj`` (dataclass fields, tuples, dicts, the route table), with its path."""
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        yield path, obj
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            yield from _arrays(getattr(obj, f.name), seen, f"{path}.{f.name}")
    elif isinstance(obj, (tuple, list)):
        for i, v in enumerate(obj):
            yield from _arrays(v, seen, f"{path}[{i}]")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _arrays(v, seen, f"{path}[{k!r}]")
    elif isinstance(obj, RouteTable):
        for name, value in vars(obj).items():
            yield from _arrays(value, seen, f"{path}.{name}")


def test_every_array_a_request_exposes_is_read_only():
    """Writing into any array reachable from a request (or handed out by its route table) raises."""
    sim = get_scenario("S2A4").simulation(3)
    for _ in range(5):
        sim.dispatch(ShortestTravelDistance()(sim.request))
    request = sim.request
    goal = int(request.tasks.pickup_cells[0])
    handed_out = {
        "route_table.field(pickup)": request.route_table.field(goal),
        "route_table.field(floor cell)": request.route_table.field(int(request.map.start_cells[0])),
    }
    found = list(_arrays(request, set()))
    assert len(found) > 30  # the walk reaches the state, the tasks, the map and the route table
    names = {p.split("[")[0] for p, _ in found}
    for name in ("request.positions", "request.all_tasks.ids", "request.in_contact", "request.map.kinds",
                 "request.hold_until", "request.route_table._dist", "request.route_table.target_dist"):
        assert name in names
    for path, array in found + list(handed_out.items()):
        assert not array.flags.writeable, path
        if array.size:
            with pytest.raises(ValueError, match="read-only"):
                array.flat[0] = array.flat[0]


def test_fork_shares_only_read_only_state():
    """A fork shares the map, table, config and tasks (read-only) and copies every mutable field."""
    sim = get_scenario("S1A2").simulation(11)
    sim.dispatch(ShortestTravelDistance()(sim.request))
    twin = sim.fork()
    assert twin.map is sim.map and twin.route_table is sim.route_table and twin.config is sim.config
    assert isinstance(twin.tasks, TaskSet) and not twin.tasks.ids.flags.writeable
    for name in Simulation._COPIED_LISTS + Simulation._COPIED_ARRAYS:
        assert getattr(twin, name) is not getattr(sim, name), name
    assert all(not r.flags.writeable for r in sim.route)


def test_request_fork_refuses_a_hand_made_request():
    """A request without the simulation state (built by hand) cannot be forked: one clear error."""
    sim = get_scenario("S1A2").simulation(1)
    r = sim.request
    bare = DispatchRequest(r.time, r.amr, r.positions, r.cells, r.states, r.held, r.routes, r.tasks, r.map,
                           r.route_table)
    with pytest.raises(ValueError, match="does not carry the simulation state"):
        bare.fork()


def test_request_carries_timers():
    """A held AMR's hold end, a handling AMR's end and its task are in the request."""
    scenario = get_scenario("S2A4")
    for seed in range(1, 40):
        sim = scenario.simulation(seed)
        policy = ShortestTravelDistance()
        while sim.request is not None:
            r = sim.request
            held = np.flatnonzero(r.held)
            handling = np.flatnonzero(np.isin(r.states, (2, 4)))  # LOADING, UNLOADING
            if len(held) and len(handling):
                assert (r.hold_until[held] > r.time).all()
                assert (r.handling_until[handling] > r.time).all()
                assert (r.task_of[handling] >= 0).all()
                assert (r.assigned[r.task_of[handling]] == handling).all()
                return
            sim.dispatch(policy(r))
    pytest.fail("no request with both a held and a handling AMR in 40 seeds")


def test_map_and_config_types():
    """The request names the map and config objects of the simulation itself (shared, not copied)."""
    sim = get_scenario("S2A3").simulation(5)
    assert isinstance(sim.request.map, WarehouseMap) and isinstance(sim.request.config, SimConfig)
    assert sim.request.fork().map is sim.map
