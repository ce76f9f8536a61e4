"""When and where each AMR is next free (``warehouse_marl.core.free_times``), and the two timings built on it.

``mission_at``'s ``avail`` is :attr:`FreeTimes.boundary`, which is the simulation's own delivery time when no new
hold comes first; the candidate features' free times are :attr:`FreeTimes.steps`; the two differ by the legs'
rounding alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from warehouse_marl.core import AmrState, DispatchRequest, mission_at, std_task
from warehouse_marl.core.free_times import free_times
from warehouse_marl.core.scenarios import custom_scenario, get_scenario
from warehouse_marl.envs.candidates import CANDIDATE_FEATURES, CONTEXT_FEATURES, TIME_UNIT, CandidateEncoder

MAPS = Path(__file__).resolve().parent.parent / "maps"


def scenarios():
    """The paper's maps and fleets, and two custom ones whose speeds and handling times differ from the paper's."""
    return [get_scenario("S1A2"), get_scenario("S2A3"), get_scenario("S2A4"),
            custom_scenario(MAPS / "S1.txt", 3, speed_cells=3),
            custom_scenario(MAPS / "S2.txt", 5, speed_cells=5, load_steps=3, unload_steps=0)]


def mixed_requests(scenario, seed, every=1):
    """Every ``every``-th request of a replication dispatched by STD or, at random, another task."""
    rng = np.random.default_rng(seed)
    sim = scenario.simulation(seed)
    count = 0
    while sim.request is not None:
        if count % every == 0:
            yield sim.request
        count += 1
        sim.dispatch(std_task(sim.request) if rng.random() < 0.6 else int(rng.choice(sim.request.tasks.ids)))


REQUESTS = [(scenario, seed) for scenario in scenarios() for seed in (1, 2, 3)]


@pytest.mark.parametrize(("scenario", "seed"), REQUESTS, ids=[f"{s.id}-{seed}" for s, seed in REQUESTS])
def test_mission_at_and_the_features_time_the_same_phases(scenario, seed):
    encoder = CandidateEncoder()
    reach, first = CANDIDATE_FEATURES.index("other_reach"), CONTEXT_FEATURES.index("others_free_min")
    busy_seen = 0
    for request in mixed_requests(scenario, seed):
        free = free_times(request)
        speed = request.config.speed_cells
        # mission_at: its AMRs (all but the parked) are free at the boundary times, where free_times says.
        mission, amrs, ids = mission_at(request)
        assert amrs.tolist() == np.flatnonzero(request.states != AmrState.PARKED).tolist()
        np.testing.assert_array_equal(mission.avail, free.boundary[amrs])
        assert mission.floor >= free.boundary[free.busy].max(initial=0)
        near = request.route_table.distances(request.all_tasks.pickup_cells[ids][None, :], free.cells[amrs][:, None])
        held = np.maximum(request.hold_until[amrs] - request.time, 0) * ~free.busy[amrs]
        np.testing.assert_array_equal(mission.lead, np.where(near > 0, -(-near // speed) + held[:, None], 0))
        # The features: the other AMRs' free times, and how soon they reach each pickup from their free cells.
        _, rows, context = encoder.encode(request)
        others = np.arange(len(request.cells)) != request.amr
        if others.any():
            steps = free.steps[others]
            np.testing.assert_array_equal(context[first: first + 3], np.float32(
                [steps.min() / TIME_UNIT, steps.mean() / TIME_UNIT, steps.max() / TIME_UNIT]))
            cells = request.route_table.distances(request.tasks.pickup_cells[None, :], free.cells[others][:, None])
            expected = (steps[:, None] + cells / float(speed)).min(axis=0).astype(np.float32) / np.float32(TIME_UNIT)
            np.testing.assert_array_equal(rows[:, reach], expected)
        # The two timings differ by the rounding of the (at most two) legs, each up to its step boundary.
        rounding = sum(-(-legs // speed) - legs / speed for legs in (free.route, free.carry))
        np.testing.assert_allclose(free.boundary - request.time - free.steps, rounding, atol=1e-9)
        assert ((rounding >= 0) & (rounding < 2)).all()
        whole = (free.route % speed == 0) & (free.carry % speed == 0)
        np.testing.assert_array_equal((free.boundary - request.time)[whole], free.steps[whole])
        busy_seen += int(free.busy.sum())
    assert busy_seen > 0


def test_idle_amrs_are_free_now_where_they_stand():
    seen = set()
    for scenario in scenarios()[:3]:
        for request in mixed_requests(scenario, 4):
            free = free_times(request)
            idle = np.isin(request.states, (AmrState.IDLE, AmrState.PARKED))
            np.testing.assert_array_equal(free.busy, ~idle)
            np.testing.assert_array_equal(free.cells[idle], request.cells[idle])
            np.testing.assert_array_equal(free.steps[idle], 0.0)
            np.testing.assert_array_equal(free.boundary[idle], request.time)
            tasks = request.task_of[~idle]
            np.testing.assert_array_equal(free.cells[~idle], request.all_tasks.dropoff_cells[tasks])
            assert (free.steps[~idle] > 0).all()
            seen.update(int(s) for s in request.states)
    # An AMR parks when no task is left (no request follows), and a batch has no breakdowns.
    assert seen == set(AmrState) - {AmrState.PARKED, AmrState.BROKEN}


def test_the_boundary_is_the_simulations_delivery_when_no_new_hold_comes_first():
    """Fork each request, dispatch by STD, and compare each busy AMR's delivery of its task with its boundary
    time, for every AMR that no new traffic hold involves before then (the others may deliver later, never
    sooner)."""
    checked = 0
    for scenario in scenarios():
        for request in mixed_requests(scenario, 5, every=2):
            free = free_times(request)
            sim = request.fork()
            start = len(sim.events)
            sim.dispatch(std_task(sim.request))
            while sim.request is not None:
                sim.dispatch(std_task(sim.request))
            speed = request.config.speed_cells
            for k in np.flatnonzero(free.busy):
                delivered = int(sim.delivery_time[int(request.task_of[k])])
                held = [e for e in sim.events[start:] if e[3] == "hold" and k in (e[1], e[2])
                        and e[0] <= delivered * speed]
                assert delivered >= free.boundary[k]
                if not held:
                    assert delivered == free.boundary[k], (scenario.id, request.time, k)
                    checked += 1
    assert checked > 50


def test_a_hand_made_request_is_refused():
    r = get_scenario("S1A2").simulation(1).request
    bare = DispatchRequest(r.time, r.amr, r.positions, r.cells, r.states, r.held, r.routes, r.tasks, r.map,
                           r.route_table)
    with pytest.raises(ValueError, match="does not carry the simulation state"):
        free_times(bare)
    with pytest.raises(ValueError, match="does not carry the simulation state"):
        mission_at(bare)


def test_free_times_are_read_only():
    request = list(mixed_requests(get_scenario("S2A4"), 3, every=5))[1]
    free = free_times(request)
    for name in ("busy", "cells", "wait", "route", "load", "carry", "unload"):
        assert not getattr(free, name).flags.writeable, name
