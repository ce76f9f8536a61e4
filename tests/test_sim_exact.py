"""Exact behaviour of the fast simulator on tiny hand-made maps, with hand-computed numbers.

Each scenario fixes tasks and starts, dispatches with a fixed AMR -> task
mapping, and checks times, distances, traffic events and holds worked out by
hand from the rules (see ``warehouse_marl/core/sim.py`` and
``tests/reference/sim.py``). Every scenario is also run through the reference
simulator, which must agree.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.helpers import grid
from tests.reference.sim import ReferenceSim
from warehouse_marl.core import (
    SHELF,
    AmrState,
    Decision,
    InvalidDecision,
    SimConfig,
    Simulation,
    TaskKind,
    TaskSet,
    TrafficRules,
)

P = AmrState


def make_tasks(wmap, pairs) -> TaskSet:
    """Tasks from ``[(pickup_rc, dropoff_rc), ...]``; kind from the pickup glyph."""
    pick = np.array([wmap.cell(*p) for p, _ in pairs], np.int32)
    drop = np.array([wmap.cell(*d) for _, d in pairs], np.int32)
    kinds = np.array(
        [TaskKind.RETRIEVAL if wmap.kinds[p] == SHELF else TaskKind.STORAGE for p, _ in pairs], np.int8
    )
    return TaskSet(np.arange(len(pairs), dtype=np.int32), kinds, pick, drop, wmap.rc(pick), wmap.rc(drop))


def fixed(mapping: dict[int, int | Decision]):
    """A policy giving AMR ``a`` the decision ``mapping[a]``."""
    return lambda request: mapping[request.amr]


def build(wmap, starts, pairs, **config):
    """A ``Simulation`` with fixed tasks and starts (``starts`` as ``(row, col)``)."""
    cfg = SimConfig(num_amrs=len(starts), num_tasks=len(pairs), **config)
    return Simulation(wmap, cfg, tasks=make_tasks(wmap, pairs), starts=[wmap.cell(*s) for s in starts])


def step_to(sim: Simulation, policy, t: int) -> None:
    """Advance to boundary ``t`` (or the end), serving every request up to and at ``t``."""
    while not sim.done:
        if sim.request is not None:
            sim.dispatch(policy(sim.request), until=t)
        elif sim.time < t:
            sim.advance(until=t)
        else:
            break


def finish(sim: Simulation, policy) -> None:
    """Run a sim paused by ``until`` to the end (``Simulation.run`` alone does not resume it)."""
    sim.advance()
    while sim.request is not None:
        sim.dispatch(policy(sim.request))


def trace(sim: Simulation, policy, end: int):
    """``[(row, col) per AMR]`` and states at each boundary ``0 .. end``."""
    out = []
    for t in range(end + 1):
        step_to(sim, policy, t)
        out.append(([tuple(int(v) for v in rc) for rc in sim.map.rc(sim.cells)], list(sim.state)))
    return out


def run_both(sim: Simulation, policy):
    """Run the fast sim to the end and the reference on the same inputs; check they agree."""
    ref = ReferenceSim(sim.map, sim.config, sim.seed, tasks=sim.tasks, starts=sim.cells.copy()).run(policy)
    m = sim.run(policy)
    assert (m.makespan, m.delivery_times.tolist(), m.traffic, sim.events) == (
        ref.makespan,
        ref.delivery_times,
        ref.traffic,
        ref.events,
    )
    assert m.contacts == ref.contacts
    assert m.amr_hold_steps.tolist() == ref.amr_hold_steps
    assert m.amr_distance.tolist() == ref.amr_distance
    assert m.amr_idle_steps.tolist() == ref.amr_idle_steps
    return m


# --------------------------------------------------------------------------- motion and handling
CORRIDOR = grid(
    "######################",
    "#S..................D#",
    "######################",
)  # shelf (1,1), dock (1,20); floor (1,2)..(1,19)


def test_moves_four_cells_a_step():
    """8 cells to the pickup in 2 steps, 15 loading, 19 cells in 5 steps, 15 unloading."""
    sim = build(CORRIDOR, [(1, 9)], [((1, 1), (1, 20))])
    policy = fixed({0: 0})
    frames = trace(sim, policy, 22)
    cols = [pos[0][1] for pos, _ in frames]
    assert cols[:3] == [9, 5, 1]
    assert cols[2:18] == [1] * 16  # loading during steps 2..16
    assert cols[17:] == [1, 5, 9, 13, 17, 20]
    states = [s[0] for _, s in frames]
    assert states[:2] == [P.TO_PICKUP] * 2
    assert states[2:17] == [P.LOADING] * 15
    # Reached the dock during step 21 (sub-step 3): still CARRYING at boundary 21.
    assert states[17:22] == [P.CARRYING] * 5 and states[22] == P.UNLOADING
    m = run_both(build(CORRIDOR, [(1, 9)], [((1, 1), (1, 20))]), policy)
    assert m.delivery_times.tolist() == [2 + 15 + 5 + 15]
    assert (m.makespan, m.mft, m.distance, m.traffic) == (37, 37.0, 27, 0)
    assert m.amr_distance.tolist() == [27] and m.amr_hold_steps.tolist() == [0]
    assert not m.truncated and m.delivered == 1


@pytest.mark.parametrize("speed", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("load, unload", [(15, 15), (0, 0), (3, 7), (0, 20)])
@pytest.mark.parametrize("start_col", [8, 9, 10])
def test_delivery_time_arithmetic(speed, load, unload, start_col):
    """Delivery = ceil(d1 / speed) + load + ceil(d2 / speed) + unload; distance d1 + d2."""
    d1, d2 = start_col - 1, 19
    sim = build(CORRIDOR, [(1, start_col)], [((1, 1), (1, 20))], speed_cells=speed, load_steps=load,
                unload_steps=unload)
    m = run_both(sim, fixed({0: 0}))
    assert m.makespan == math.ceil(d1 / speed) + load + math.ceil(d2 / speed) + unload
    assert m.distance == d1 + d2


def test_dispatch_at_the_pickup_loads_at_once():
    """An AMR dispatched on its pickup cell loads from the request time."""
    sim = build(CORRIDOR, [(1, 1)], [((1, 1), (1, 20))])
    policy = fixed({0: 0})
    step_to(sim, policy, 0)
    assert sim.state == [P.LOADING]
    m = run_both(build(CORRIDOR, [(1, 1)], [((1, 1), (1, 20))]), policy)
    assert m.makespan == 15 + 5 + 15


# --------------------------------------------------------------------------- traffic
HEAD_ON = grid(
    "#######################",
    "#.....................#",
    "#SD#################DS#",
    "#######################",
)  # AMR 0 from (1,2) to the shelf (2,21); AMR 1 from (1,19) to the shelf (2,1)
HEAD_ON_TASKS = [((2, 21), (2, 20)), ((2, 1), (2, 2))]


def head_on(**config):
    return build(HEAD_ON, [(1, 2), (1, 19)], HEAD_ON_TASKS, **config)


@pytest.mark.parametrize("holders", ["all", "moving"])
def test_head_on_meeting_holds_both_once(holders):
    """Gap 17 closes by 2 a sub-step: 3 < 4 ft at sub-step 7 (step 1), hold until 17, one event."""
    policy = fixed({0: 0, 1: 1})
    rules = TrafficRules(holders=holders)
    frames = trace(head_on(traffic=rules), policy, 18)
    cols = [tuple(c for _, c in pos) for pos, _ in frames]
    assert cols[0] == (2, 19) and cols[1] == (6, 15)
    assert cols[2:18] == [(9, 12)] * 16  # frozen from the contact to boundary 17
    assert cols[18] == (13, 8)  # passed through each other in step 17 without a new contact
    m = run_both(head_on(traffic=rules), policy)
    sim = head_on(traffic=rules)
    sim.run(policy)
    assert sim.events == [(7, 0, 1, "hold")]
    assert m.traffic == 1 and m.amr_hold_steps.tolist() == [15, 15]
    # AMR 1: 12 cells (3 steps) -> load 20..35, 1 cell -> unload 36..51; AMR 0: 13 cells -> 21, 37, 52.
    assert m.delivery_times.tolist() == [52, 51]
    assert (m.makespan, m.mft) == (52, 51.5)
    assert m.amr_distance.tolist() == [7 + 13 + 1, 7 + 12 + 1]
    assert m.amr_idle_steps.tolist() == [0, 1]  # AMR 1 parks at 51


@pytest.mark.parametrize("hold_steps", [1, 7, 20])
def test_hold_steps(hold_steps):
    """The hold lasts the rest of step 1 and ``hold_steps`` more steps; every time shifts with it."""
    m = run_both(head_on(traffic=TrafficRules(hold_steps=hold_steps)), fixed({0: 0, 1: 1}))
    assert m.amr_hold_steps.tolist() == [hold_steps] * 2
    assert m.delivery_times.tolist() == [52 - 15 + hold_steps, 51 - 15 + hold_steps]


def test_radius():
    """Radius 2: the gap must drop to 1 (sub-step 8, the last of step 1); hold until 17."""
    policy = fixed({0: 0, 1: 1})
    sim = head_on(traffic=TrafficRules(radius_ft=2.0))
    frames = trace(sim, policy, 2)
    assert [c for _, c in frames[2][0]] == [10, 11]
    assert sim.events == [(8, 0, 1, "hold")]
    run_both(head_on(traffic=TrafficRules(radius_ft=2.0)), policy)


def test_start_contacts_are_not_events():
    """AMRs that start in contact and move apart count nothing."""
    sim = build(HEAD_ON, [(1, 10), (1, 11)], [((2, 1), (2, 2)), ((2, 21), (2, 20))])
    m = run_both(sim, fixed({0: 0, 1: 1}))
    assert m.traffic == 0 and sim.events == []


PARK = grid(
    "########################",
    "#....................SD#",
    "########################",
)  # AMR 0 from (1,2) to the shelf (1,21), past AMR 1 parked at (1,10)


def parked(**rules):
    return build(PARK, [(1, 2), (1, 10)], [((1, 21), (1, 22))], traffic=TrafficRules(**rules))


@pytest.mark.parametrize("holders, held", [("all", [15, 15]), ("moving", [15, 0])])
def test_parked_amr_holds_an_approaching_one(holders, held):
    """AMR 1 parks at t = 0; AMR 0 comes within 3 ft at sub-step 5 (step 1) and holds until 17."""
    policy = fixed({0: 0})
    sim = parked(holders=holders)
    frames = trace(sim, policy, 18)
    assert frames[0][1] == [P.TO_PICKUP, P.PARKED]
    assert [pos[0][1] for pos, _ in frames[1:19]] == [6] + [7] * 16 + [11]
    m = run_both(parked(holders=holders), policy)
    assert sim.events == [(5, 0, 1, "hold")]
    assert m.amr_hold_steps.tolist() == held
    # 14 more cells: arrive in step 20 -> load 21..36, 1 cell -> unload 37..52.
    assert m.delivery_times.tolist() == [52] and m.amr_distance.tolist() == [20, 0]
    assert m.amr_idle_steps.tolist() == [0, 52]


@pytest.mark.parametrize("mode, traffic", [("count", 1), ("ignore", 0)])
def test_parked_contacts_count_and_ignore(mode, traffic):
    """No hold: 19 cells in 5 steps -> load 5..20 -> unload 21..36."""
    sim = parked(parked_contacts=mode)
    m = run_both(sim, fixed({0: 0}))
    assert m.traffic == traffic and sim.events == [(5, 0, 1, "count")] * traffic
    assert m.amr_hold_steps.tolist() == [0, 0]
    assert m.makespan == 36 and m.amr_idle_steps.tolist() == [0, 36]


ROOM3 = grid(
    "##############",
    "#............#",
    "#S..........D#",
    "#............#",
    "##############",
)  # AMR 0 from (2,2) to the dock (2,12) and back to the shelf (2,1), between AMRs 1, 2 parked at (1,8), (3,8)


@pytest.mark.parametrize("unit, traffic", [("pair", 4), ("amr", 6)])
def test_event_unit(unit, traffic):
    """Both parked AMRs come within 4 ft at once (column 5, sub-step 3; column 11 on the way back,
    sub-step 133 = step 33, sub-step 1): 2 pair contacts each time, 3 AMRs each time."""
    sim = build(ROOM3, [(2, 2), (1, 8), (3, 8)], [((2, 12), (2, 1))], traffic=TrafficRules(event_unit=unit))
    m = run_both(sim, fixed({0: 0}))
    assert sim.events == [(3, 0, 1, "hold"), (3, 0, 2, "hold"), (133, 0, 1, "hold"), (133, 0, 2, "hold")]
    assert (m.traffic, m.contacts) == (traffic, 4)
    # Holds until 16 and 49: arrive in step 17 -> load 18..33, 10 cells from step 49 -> unload 52..67.
    assert m.amr_hold_steps.tolist() == [30, 30, 30]
    assert m.delivery_times.tolist() == [67] and m.amr_distance.tolist() == [21, 0, 0]
    assert m.amr_idle_steps.tolist() == [0, 67, 67]


HANDLING = grid(
    "########################",
    "#D....................S#",
    "#########S###########D##",
    "########################",
)  # AMR 1 loads at the shelf (2,9) from t = 0; AMR 0 passes above it from (1,3) to (1,22)
HANDLING_TASKS = [((1, 22), (2, 21)), ((2, 9), (1, 1))]


def handling(**rules):
    return build(HANDLING, [(1, 3), (2, 9)], HANDLING_TASKS, traffic=TrafficRules(**rules))


@pytest.mark.parametrize(
    "rules, events, held, deliveries",
    [
        # (1,6)-(2,9): 10 < 16 at sub-step 3 of step 0: hold until 16. AMR 1 loads on (0..15) but waits
        # for its hold: 9 cells in steps 16..18 -> unload 19..34.
        ({}, [(3, 0, 1, "hold")], [15, 15], [51, 34]),
        # Only the travelling AMR holds: AMR 1 leaves at 15 -> unload 18..33.
        ({"holders": "moving"}, [(3, 0, 1, "hold")], [15, 0], [51, 33]),
        # No holds: AMR 0 loads 5..20, unloads 21..36.
        ({"handling_contacts": "count"}, [(3, 0, 1, "count")], [0, 0], [36, 33]),
        ({"handling_contacts": "ignore"}, [], [0, 0], [36, 33]),
        # Parked rules do not apply to a contact with a handling AMR.
        ({"parked_contacts": "ignore"}, [(3, 0, 1, "hold")], [15, 15], [51, 34]),
    ],
)
def test_handling_contacts(rules, events, held, deliveries):
    policy = fixed({0: 0, 1: 1})
    sim = handling(**rules)
    step_to(sim, policy, 0)
    assert sim.state == [P.TO_PICKUP, P.LOADING]
    m = run_both(handling(**rules), policy)
    finish(sim, policy)
    assert sim.events == events and m.traffic == len(events)
    assert m.amr_hold_steps.tolist() == held
    assert m.delivery_times.tolist() == deliveries
    assert m.amr_idle_steps.tolist() == [0, deliveries[0] - deliveries[1]]


def test_held_amr_keeps_loading_and_waits_to_leave():
    """Holders "all": AMR 1 finishes loading at 15 but is still held at boundary 15."""
    policy = fixed({0: 0, 1: 1})
    sim = handling()
    step_to(sim, policy, 15)
    assert sim.state[1] == P.CARRYING and sim.held().tolist() == [True, True]
    step_to(sim, policy, 16)
    assert sim.held().tolist() == [False, False]
    assert sim.map.rc(sim.cells).tolist() == [[1, 6], [2, 9]]


# --------------------------------------------------------------------------- waypoints and decisions
ROOM = grid(
    "#######",
    "#....S#",
    "#.....#",
    "#.....#",
    "#D....#",
    "#######",
)  # AMR 0 at (1,1), pickup the shelf (1,5), drop-off the dock (4,1)


def room(num_amrs=1):
    """AMR 0 at (1,1) (and AMR 1 at (3,5)), one task each from the shelf to the dock."""
    return build(ROOM, [(1, 1), (3, 5)][:num_amrs], [((1, 5), (4, 1))] * num_amrs)


@pytest.mark.parametrize(
    "waypoints, route",
    [
        (None, [(1, 2), (1, 3), (1, 4), (1, 5)]),
        # Shortest legs, N S W E first: down to row 3, east to (3,3), then north and east.
        ([(3, 3)], [(2, 1), (3, 1), (3, 2), (3, 3), (2, 3), (1, 3), (1, 4), (1, 5)]),
        # 4-neighbours are stepped onto directly.
        ([(2, 1), (2, 2), (2, 3)], [(2, 1), (2, 2), (2, 3), (1, 3), (1, 4), (1, 5)]),
        ([(1, 1)], [(1, 2), (1, 3), (1, 4), (1, 5)]),  # the current cell is skipped
        ([(4, 4), (4, 2)], [(2, 1), (3, 1), (4, 1), (4, 2), (4, 3), (4, 4), (4, 3), (4, 2),
                            (3, 2), (2, 2), (1, 2), (1, 3), (1, 4), (1, 5)]),
    ],
)
def test_waypoints_are_followed(waypoints, route):
    decision = Decision(0, waypoints)
    sim = room()
    sim.dispatch(decision, until=0)
    assert sim.map.rc(sim.remaining_route(0)).tolist() == [list(c) for c in route]
    frames = trace(sim, fixed({0: decision}), math.ceil(len(route) / 4))
    for t, (pos, _) in enumerate(frames):
        assert pos[0] == ((1, 1) if t == 0 else route[min(4 * t, len(route)) - 1])
    m = run_both(room(), fixed({0: decision}))
    assert m.distance == len(route) + 7  # then (1,5) -> (4,1) is 7 cells


def snapshot(sim: Simulation):
    """What a rejected decision must leave as it was (the request by identity)."""
    return (
        id(sim.request),
        sim.time,
        sim.cells.tolist(),
        list(sim.state),
        sim.unassigned().tolist(),
        [sim.remaining_route(i).tolist() for i in range(sim.config.num_amrs)],
        (sim.traffic, int(sim.metrics().distance), sim.metrics().delivery_times.tolist()),
        list(sim.events),
    )


BAD_DECISIONS = [
    -1, 2, True, np.bool_(False), "0", 0.0, None, (0,), Decision(2), Decision(-1), Decision(True),
    Decision(0, [(0, 0)]), Decision(0, [(1, 1), (5, 3)]),  # obstacles
    Decision(0, [(-1, 1)]), Decision(0, [(1, 7)]), Decision(0, [(6, 1)]), Decision(0, [(1, -1)]),  # outside
    Decision(0, [(1,)]), Decision(0, [(1, 2, 3)]), Decision(0, [(1.0, 2.0)]), Decision(0, [(True, 1)]),
    Decision(0, 5), Decision(0, [5]),  # not (row, col) sequences
]


@pytest.mark.parametrize("bad", BAD_DECISIONS, ids=repr)
def test_invalid_decision_changes_nothing(bad):
    policy = fixed({0: 0, 1: 1})
    sim = room(2)
    before = snapshot(sim)
    with pytest.raises(InvalidDecision):
        sim.dispatch(bad)
    assert snapshot(sim) == before
    sim.dispatch(0)
    # Task 0 is now assigned: AMR 1 may not take it.
    before = snapshot(sim)
    with pytest.raises(InvalidDecision):
        sim.dispatch(0)
    assert snapshot(sim) == before
    sim.dispatch(1)
    while sim.request is not None:
        sim.dispatch(policy(sim.request))
    expected = room(2).run(policy)
    assert sim.metrics().summary() == expected.summary()
    assert sim.metrics().delivery_times.tolist() == expected.delivery_times.tolist()


def test_dispatch_without_request_raises():
    sim = room()
    sim.run(fixed({0: 0}))
    with pytest.raises(RuntimeError):
        sim.dispatch(0)


# --------------------------------------------------------------------------- regressions
# Bugs these tests found in the fast simulator (fixed in bc3fb70).
def test_unreachable_waypoint_is_invalid():
    """A passable waypoint in a floor pocket cut off from the AMR is invalid and changes nothing
    (it used to raise a plain ValueError after the AMR was popped and the task assigned)."""
    wmap = grid(
        "########",
        "#S....D#",
        "########",
        "#.######",
        "########",
    )
    sim = build(wmap, [(1, 3), (1, 4)], [((1, 1), (1, 6)), ((1, 1), (1, 6))])
    before = snapshot(sim)
    assigned = sim.assigned.tolist()
    with pytest.raises(InvalidDecision):
        sim.dispatch(Decision(0, [(3, 1)]))
    assert snapshot(sim) == before and sim.assigned.tolist() == assigned


def test_zero_hold_freezes_for_the_rest_of_the_step():
    """With hold_steps=0 a held AMR still stays still for the rest of the contact's step.

    Head-on: contact at sub-step 7 (step 1, sub-step 3) at columns 9 and 12; both stay there for
    sub-step 8 and move on in step 2. (``hold_until`` used to be set only when the hold added whole
    steps, so both kept moving: columns 10 and 11 at boundary 2.)
    """
    policy = fixed({0: 0, 1: 1})
    frames = trace(head_on(traffic=TrafficRules(hold_steps=0)), policy, 2)
    assert [c for _, c in frames[2][0]] == [9, 12]
    m = run_both(head_on(traffic=TrafficRules(hold_steps=0)), policy)
    assert m.amr_hold_steps.tolist() == [0, 0]


ARRIVE = grid(
    "#############",
    "#....S.D....#",
    "#############",
)  # AMR 0 from (1,2) reaches the shelf (1,5) at sub-step 3 of step 0, 3 ft from AMR 1 parked at (1,8)


def test_arrival_with_mid_step_count_contact_starts_loading_next_boundary():
    """AMR 0 arrives at sub-step 3 and meets parked AMR 1 ("count") at that sub-step: it loads at
    boundary 1 (15 steps), carries 2 cells in step 16 and unloads 17..32. (A travelling AMR whose
    route ended mid-step used to put no horizon on ``_move``: it jumped to ``max_steps``.)"""
    sim = build(ARRIVE, [(1, 2), (1, 8)], [((1, 5), (1, 7))], traffic=TrafficRules(parked_contacts="count"))
    m = sim.run(fixed({0: 0}))
    assert sim.events == [(3, 0, 1, "count")]
    assert (m.truncated, m.makespan, m.delivery_times.tolist()) == (False, 32, [32])


def test_held_arrival_starts_loading_next_boundary():
    """As above with a "hold" contact (holders="moving": AMR 0 held until 16). Loading does not move,
    so it starts at boundary 1, as when the contact falls on a step's last sub-step (the next test).
    (The held AMR's horizon used to be its hold's end: loading at 16, delivery 47.)"""
    sim = build(ARRIVE, [(1, 2), (1, 8)], [((1, 5), (1, 7))], traffic=TrafficRules(holders="moving"))
    m = sim.run(fixed({0: 0}))
    assert sim.events == [(3, 0, 1, "hold")] and m.amr_hold_steps.tolist() == [15, 0]
    assert m.delivery_times.tolist() == [32]


def test_held_arrival_on_last_substep_loads_next_boundary():
    """The consistent case: arrival and hold at the step's last sub-step (AMR 0 from (1,1))."""
    sim = build(ARRIVE, [(1, 1), (1, 8)], [((1, 5), (1, 7))], traffic=TrafficRules(holders="moving"))
    policy = fixed({0: 0})
    step_to(sim, policy, 1)
    assert sim.state[0] == P.LOADING and sim.held()[0]
    m = run_both(build(ARRIVE, [(1, 1), (1, 8)], [((1, 5), (1, 7))], traffic=TrafficRules(holders="moving")),
                 policy)
    assert sim.events == [(4, 0, 1, "hold")]
    assert m.delivery_times.tolist() == [32]
