"""Property tests: the fast simulator against the naive reference, and its invariants.

Random small maps (6..16 x 6..16, some obstacles, floor pockets cut off from
the shelves and docks), fleets of 1..16 (the larger ones also through the
sweep that finds the pairs that can meet), 1..8 tasks, every ``TrafficRules``
option, speeds 1..5, handling 0..20 steps, STD and a seeded random policy that
sometimes routes through 1..3 random waypoints.
"""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tests.reference.sim import ReferenceSim, reference_std
from tests.strategies import SETTINGS, configs, examples, fits, seeds, warehouse_maps
from warehouse_marl.core import Decision, Simulation
from warehouse_marl.core import contacts as contacts_module
from warehouse_marl.policies import ShortestTravelDistance

policy_names = st.sampled_from(["std", "random"])


# --------------------------------------------------------------------------- policies
class RandomWaypoints:
    """A random unassigned task; with probability 1/3 via 1..3 random reachable waypoints."""

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, request):
        task = request.tasks.ids[self.rng.integers(len(request.tasks))]  # np.int32 on purpose
        if self.rng.random() < 1 / 3:
            wmap = request.map
            cells = np.sort(np.concatenate([wmap.start_cells, wmap.shelf_cells, wmap.dock_cells]))
            picks = cells[self.rng.integers(len(cells), size=int(self.rng.integers(1, 4)))]
            return Decision(int(task), [tuple(int(v) for v in wmap.rc(c)) for c in picks])
        return task


def fast_policy(name):
    return ShortestTravelDistance() if name == "std" else RandomWaypoints()


def reference_policy(name):
    return reference_std if name == "std" else RandomWaypoints()


def assert_same(sim: Simulation, m, ref) -> None:
    """Every metric and the event list agree."""
    assert sim.events == ref.events
    fast = (m.makespan, m.mft, m.distance, m.traffic, m.contacts, m.truncated, m.delivered)
    slow = (ref.makespan, ref.mft, ref.distance, ref.traffic, ref.contacts, ref.truncated, ref.delivered)
    assert fast == slow or (np.isnan(m.mft) and np.isnan(ref.mft) and fast[2:] == slow[2:])
    assert m.amr_distance.tolist() == ref.amr_distance
    assert m.amr_hold_steps.tolist() == ref.amr_hold_steps
    assert m.amr_idle_steps.tolist() == ref.amr_idle_steps
    assert m.delivery_times.tolist() == ref.delivery_times


# --------------------------------------------------------------------------- fast == reference
@settings(max_examples=examples(1000), **SETTINGS)
@given(warehouse_maps(), configs(st.one_of(st.just(20_000), st.integers(1, 80))), seeds, policy_names)
def test_fast_matches_reference(wmap, config, seed, policy):
    """Identical metrics and traffic events, truncated replications included."""
    assume(fits(wmap, config))
    sim = Simulation(wmap, config, seed)
    m = sim.run(fast_policy(policy))
    ref = ReferenceSim(wmap, config, seed).run(reference_policy(policy))
    assert_same(sim, m, ref)


@settings(max_examples=examples(300), **SETTINGS)
@given(warehouse_maps(), configs(st.integers(1, 300)), seeds, policy_names)
def test_boundary_by_boundary_matches_reference(wmap, config, seed, policy):
    """Stepping with ``until`` one boundary at a time: the reference's positions and states at every
    boundary, never an obstacle, time never going back, and the same end as an uninterrupted run."""
    assume(fits(wmap, config))
    ref = ReferenceSim(wmap, config, seed).run(reference_policy(policy))
    assert all(wmap.passable[c] for c in ref.visited)  # every sub-step of the reference
    sim, pol = Simulation(wmap, config, seed), fast_policy(policy)
    if hasattr(pol, "reset"):
        pol.reset(np.random.default_rng(sim.policy_seed))
    last = 0
    for t in range(ref.makespan + 1):
        while not sim.done:
            if sim.request is not None:
                assert sim.request.time >= last
                last = sim.request.time
                sim.dispatch(pol(sim.request), until=t)
            elif sim.time < t:
                sim.advance(until=t)
            else:
                break
        assert sim.time == t and sim.time >= last
        assert wmap.passable[sim.cells].all()
        assert tuple(sim.cells.tolist()) == ref.boundary_positions[t]
        assert tuple(int(s) for s in sim.state) == ref.boundary_states[t]
    assert sim.done
    assert_same(sim, sim.metrics(), ref)


@settings(max_examples=examples(200), **SETTINGS)
@given(warehouse_maps(), configs(st.one_of(st.just(20_000), st.integers(1, 80))), seeds, policy_names)
def test_sweep_matches_reference(wmap, config, seed, policy):
    """The sweep over AMR squares (used for large fleets) gives the reference's events on every fleet size."""
    assume(fits(wmap, config) and config.num_amrs >= 2)
    saved = contacts_module.SWEEP_FROM
    contacts_module.SWEEP_FROM = 0
    try:
        sim = Simulation(wmap, config, seed)
        m = sim.run(fast_policy(policy))
    finally:
        contacts_module.SWEEP_FROM = saved
    ref = ReferenceSim(wmap, config, seed).run(reference_policy(policy))
    assert_same(sim, m, ref)


# --------------------------------------------------------------------------- invariants of the fast sim
class Recorder:
    """Wraps a policy; records the task each decision picks and each request's time."""

    def __init__(self, policy):
        self.policy, self.tasks, self.times = policy, [], []

    def reset(self, rng):
        if hasattr(self.policy, "reset"):
            self.policy.reset(rng)

    def __call__(self, request):
        decision = self.policy(request)
        self.tasks.append(int(decision.task if isinstance(decision, Decision) else decision))
        self.times.append(request.time)
        return decision


@settings(max_examples=examples(300), **SETTINGS)
@given(warehouse_maps(), configs(), seeds, policy_names)
def test_invariants(wmap, config, seed, policy):
    """Each task dispatched and delivered once, times monotone, makespan/MFT from deliveries, sums."""
    assume(fits(wmap, config))
    rec = Recorder(fast_policy(policy))
    sim = Simulation(wmap, config, seed)
    m = sim.run(rec)
    assert not m.truncated and sim.done
    assert sorted(rec.tasks) == list(range(config.num_tasks))
    assert rec.times == sorted(rec.times)
    assert m.delivered == config.num_tasks and (m.delivery_times >= 0).all()
    assert m.makespan == m.delivery_times.max()
    assert m.mft == m.delivery_times.mean()
    assert m.distance == m.amr_distance.sum()
    assert m.contacts == len(sim.events)
    assert m.traffic == (m.contacts if config.traffic.event_unit == "pair" else
                         sum(len({a for s, i, j, _ in sim.events if s == u for a in (i, j)})
                             for u in sorted({e[0] for e in sim.events})))
    assert all(mode != "ignore" for *_, mode in sim.events)
    assert ((m.amr_hold_steps >= 0) & (m.amr_idle_steps >= 0) & (m.amr_idle_steps <= m.makespan)).all()
    # Lower bound: every task needs its handling time after the first delivery's travel.
    assert m.delivery_times.min() >= config.load_steps + config.unload_steps
    assert wmap.passable[sim.cells].all()
    # Determinism: the same seed gives the same replication.
    again = Simulation(wmap, config, seed)
    m2 = again.run(fast_policy(policy))
    assert again.events == sim.events
    assert m2.summary() == m.summary() and m2.delivery_times.tolist() == m.delivery_times.tolist()
    assert m2.amr_hold_steps.tolist() == m.amr_hold_steps.tolist()


@settings(max_examples=examples(60), **SETTINGS)
@given(warehouse_maps(), configs(), seeds)
def test_policies_face_the_same_replication(wmap, config, seed):
    """STD and random see identical tasks and starts for the same seed (and the reference too)."""
    assume(fits(wmap, config))
    a, b = Simulation(wmap, config, seed), Simulation(wmap, config, seed)
    starts = a.cells.copy()
    for name in ("ids", "kinds", "pickup_cells", "dropoff_cells", "pickups", "dropoffs"):
        assert getattr(a.tasks, name).tolist() == getattr(b.tasks, name).tolist()
    a.run(ShortestTravelDistance())
    b.run(RandomWaypoints())
    assert a.request is None and b.request is None
    ref = ReferenceSim(wmap, config, seed)
    assert ref.pos == starts.tolist() and ref.tasks.pickup_cells.tolist() == b.tasks.pickup_cells.tolist()
    assert wmap.kinds.ravel()[starts].tolist() == [1] * config.num_amrs  # floor cells
    assert len(set(starts.tolist())) == config.num_amrs
