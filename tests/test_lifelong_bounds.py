"""The lifelong bounds: exact on hand-made cases, and never beaten by any dispatcher on any seed tried."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import TINY_ROWS, grid
from tests.strategies import examples
from warehouse_marl.core.config import Disruption, SimConfig, TaskStream
from warehouse_marl.core.lifelong_bounds import (
    flow_bound,
    flow_bound_of,
    lifelong_bound,
    nearest_distance,
    pool_deliveries_bound,
    scenario_bounds,
    service_steps,
    srpt_completions,
    throughput_bound,
)
from warehouse_marl.core.scenarios import V0_TRAFFIC, get_scenario
from warehouse_marl.core.sim import Simulation
from warehouse_marl.core.streams import draw_arrivals
from warehouse_marl.policies.registry import make_policy, policy_names

TINY = grid(*TINY_ROWS)
POLICIES = [name for name in ("std", "random", "fcfs", "std-age") if name in policy_names()]
BREAKDOWNS = Disruption(0.01, 5, 30)
DELAYS = Disruption(0.02, 1, 8)


def _run(wmap, config, seed, policy, starts=None):
    sim = Simulation(wmap, config, seed=seed, starts=starts)
    return sim.run_std() if policy == "std" else sim.run(make_policy(policy))


def _check(wmap, config, seed, policy):
    """The policy's primary measure on the seed does not beat the bound (flow: nor its p95)."""
    m = _run(wmap, config, seed, policy).lifelong
    if config.stream.kind == "pool":
        assert m.throughput <= throughput_bound(config, wmap, seed) + 1e-9, (policy, seed)
    elif m.arrivals:
        bound = flow_bound(config, wmap, seed)
        assert m.flow_mean >= bound.mean - 1e-9, (policy, seed, m.flow_mean, bound.mean)
        assert m.flow_p95 >= bound.p95 - 1e-9, (policy, seed, m.flow_p95, bound.p95)


# --------------------------------------------------------------------------- by hand
def _trace(tmp_path, rows):
    path = tmp_path / "trace.csv"
    path.write_text("arrival,pickup_row,pickup_col,dropoff_row,dropoff_col\n"
                    + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return str(path)


def test_flow_bound_attained_by_hand(tmp_path):
    # One AMR standing on dock (5, 1). At t = 1 a storage (5, 1) -> shelf (1, 1), 4 cells (one step at 4 cells a
    # step), and a retrieval (1, 1) -> (5, 1); at t = 90 a storage (5, 8) -> (1, 7), 10 steps before the horizon.
    # STD takes the storage first (the AMR is on its pickup): loads 1..16, travels in step 16, unloads 17..32:
    # flow 31. The retrieval's pickup is where that left the AMR: loads 32..47, delivered at 63: flow 62. The
    # last is open at the horizon: flow 100 - 90 = 10. The bound: service 15 + 1 + 15 = 31 steps each (no
    # empty travel: the AMR starts on the first pickup, and the first drop-off is the second pickup), so the
    # second cannot finish before 1 + 31 + 31 = 63 with one AMR (the fleet argument), the third not before the
    # horizon: (31 + 62 + 10) / 3, exactly what STD does.
    trace = _trace(tmp_path, [(1, 5, 1, 1, 1), (1, 1, 1, 5, 1), (90, 5, 8, 1, 7)])
    config = SimConfig(num_amrs=1, traffic=V0_TRAFFIC, stream=TaskStream("trace", trace=trace), horizon=100)
    starts = [TINY.cell(5, 1)]
    arrivals = draw_arrivals(TINY, config, 0)
    service = service_steps(config, TINY, arrivals.tasks, np.array(starts))
    assert service[:2].tolist() == [31, 31]
    bound = flow_bound_of(config, arrivals.release, service)
    assert bound.per_task.tolist() == [31, 31, 10]
    assert bound.queueing
    assert bound.mean == pytest.approx(103 / 3)
    m = _run(TINY, config, 0, "std", starts=starts).lifelong
    assert m.flow_mean == pytest.approx(103 / 3)
    # Without the start override the AMR starts on a floor cell, never on the dock: the seed's bound is still met.
    for seed in range(5):
        assert _run(TINY, config, seed, "std").lifelong.flow_mean >= lifelong_bound(config, TINY, seed)


def test_service_steps_by_hand():
    # A storage from dock (5, 8) to shelf (1, 7): 5 cells (4 up, 1 left), 2 steps at 4 cells a step; the nearest
    # place an AMR can be dispatched from is its own drop-off or the start (4, 8), one cell from the dock.
    config = SimConfig(num_amrs=1, stream=TaskStream("poisson", rate=0.01), horizon=100)
    tasks = draw_arrivals(TINY, config, 0).tasks
    pick, drop = np.array([TINY.cell(5, 8)]), np.array([TINY.cell(1, 7)])
    one = type(tasks)(np.array([0]), np.array([1], np.int8), pick, drop, TINY.rc(pick), TINY.rc(drop))
    assert service_steps(config, TINY, one, np.array([TINY.cell(4, 8)])).tolist() == [1 + 15 + 2 + 15]
    assert service_steps(config.replace(speed_cells=1), TINY, one, np.array([TINY.cell(2, 5)])).tolist() == [
        min(5, 6) + 15 + 5 + 15]  # from (2, 5): 6 cells; from the drop-off (1, 7): 5
    released = config.replace(breakdowns=BREAKDOWNS, on_breakdown="release")
    assert service_steps(released, TINY, one, np.array([TINY.cell(2, 5)])).tolist() == [15 + 2 + 15]


def test_nearest_distance():
    dist = nearest_distance(TINY, np.array([TINY.cell(1, 1), TINY.cell(5, 8)]))
    assert dist[TINY.cell(1, 1)] == 0 and dist[TINY.cell(2, 1)] == 1 and dist[TINY.cell(4, 8)] == 1
    assert dist[TINY.cell(0, 0)] < 0  # a wall
    assert dist[TINY.cell(2, 4)] == 4  # 3 right and 1 down from (1, 1); 7 from (5, 8)


# --------------------------------------------------------------------------- the fleet argument, exhaustively
def _best_schedule(release, work, machines, horizon):
    """The least sum of censored flow times over every non-preemptive schedule (each machine serves its jobs in
    a given order, each as early as it can: such schedules include an optimal one)."""
    jobs = range(len(release))
    best = None
    for order in itertools.permutations(jobs):
        for assign in itertools.product(range(machines), repeat=len(release)):
            free = [0] * machines
            total = 0
            for j in order:
                m = assign[j]
                free[m] = max(free[m], release[j]) + work[j]
                total += min(free[m], horizon) - release[j]
            best = total if best is None else min(best, total)
    return best


@settings(max_examples=examples(60), deadline=None)
@given(st.lists(st.tuples(st.integers(0, 12), st.integers(1, 9)), min_size=1, max_size=5),
       st.integers(1, 2), st.integers(5, 30))
def test_fleet_bound_never_beats_an_exhaustive_optimum(jobs, machines, horizon):
    jobs.sort()
    release = np.array([r for r, _ in jobs])
    work = np.array([w for _, w in jobs])
    if release.max() >= horizon:
        return
    config = SimConfig(num_amrs=machines, stream=TaskStream("poisson", rate=0.1), horizon=horizon)
    bound = flow_bound_of(config, release, work)
    assert bound.mean * len(jobs) <= _best_schedule(release.tolist(), work.tolist(), machines, horizon) + 1e-9
    assert bound.mean * len(jobs) >= bound.per_task.sum() - 1e-9


def test_srpt_by_hand():
    # Speed 1: A (0, 10) runs 0..1, B (1, 1) preempts it 1..2, A finishes at 11. Speed 2: work halves.
    assert srpt_completions(np.array([0, 1]), np.array([10, 1]), 1).tolist() == [2, 11]
    assert srpt_completions(np.array([0, 1]), np.array([10, 1]), 2).tolist() == [2, 6]  # 1.5 and 5.5 rounded up


def test_pool_count_by_hand():
    # Pool 1, 1 AMR, H = 100, W = 0: tasks of 30 steps each; 3 fit in 100 steps (the fourth would end at 120).
    config = SimConfig(num_amrs=1, stream=TaskStream("pool", pool_size=1), horizon=100)
    assert pool_deliveries_bound(config, np.full(50, 30)) == 3
    # Cheap tasks far down the ids cannot be reached: with pool 1 the first D deliveries use ids < D.
    assert pool_deliveries_bound(config, np.array([40, 40, 40] + [1] * 50)) == 2
    # With W = 50 the first window delivery may have begun before W; two more fit in the 49 steps after it.
    assert pool_deliveries_bound(config.replace(warmup=50), np.full(50, 20)) == 1 + 2


# --------------------------------------------------------------------------- no dispatcher beats them
TINY_CONFIGS = {
    "poisson-1": SimConfig(num_amrs=1, stream=TaskStream("poisson", rate=0.02), horizon=400, warmup=40),
    "poisson-2": SimConfig(num_amrs=2, traffic=V0_TRAFFIC, stream=TaskStream("poisson", rate=0.05), horizon=300,
                           warmup=30, max_visible=2),
    "overload": SimConfig(num_amrs=2, stream=TaskStream("poisson", rate=0.2), horizon=200, warmup=20),
    "visible-1": SimConfig(num_amrs=2, stream=TaskStream("poisson", rate=0.06), horizon=300, max_visible=1),
    "release": SimConfig(num_amrs=2, traffic=V0_TRAFFIC, stream=TaskStream("poisson", rate=0.05), horizon=300,
                         warmup=30, breakdowns=BREAKDOWNS, delays=DELAYS, on_breakdown="release"),
    "resume": SimConfig(num_amrs=2, stream=TaskStream("poisson", rate=0.05), horizon=300, breakdowns=BREAKDOWNS,
                        delays=DELAYS),
    "pool-1": SimConfig(num_amrs=1, stream=TaskStream("pool", pool_size=1), horizon=300, warmup=30),
    "pool-3": SimConfig(num_amrs=2, traffic=V0_TRAFFIC, stream=TaskStream("pool", pool_size=3), horizon=300,
                        warmup=30, max_visible=2),
    "pool-release": SimConfig(num_amrs=2, stream=TaskStream("pool", pool_size=2), horizon=300, warmup=30,
                              breakdowns=BREAKDOWNS, delays=DELAYS, on_breakdown="release"),
}


@settings(max_examples=examples(40), deadline=None)
@given(st.sampled_from(sorted(TINY_CONFIGS)), st.integers(0, 10_000), st.sampled_from(POLICIES),
       st.integers(1, 4))
def test_no_policy_beats_the_bound_on_the_tiny_map(name, seed, policy, speed):
    _check(TINY, TINY_CONFIGS[name].replace(speed_cells=speed), seed, policy)


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("sid", ["S2A4-P95-v0", "S2A8-P85B-v0", "S2A8-K12-v0"])
def test_no_policy_beats_the_bound_on_s2(sid, policy):
    scenario = get_scenario(sid)
    wmap = scenario.load_map()
    short = scenario.config.replace(horizon=1200, warmup=200)
    for seed in (3, 11):
        _check(wmap, short, seed, policy)
    for config in (short.replace(num_amrs=4, max_visible=4), short.replace(num_amrs=8, horizon=600, warmup=100)):
        _check(wmap, config, 5, policy)


def test_scenario_helper_and_errors():
    scenario = get_scenario("S2A4-P85-v0")
    bounds = scenario_bounds(scenario, [1, 2])
    wmap = scenario.load_map()
    assert bounds.tolist() == [lifelong_bound(scenario.config, wmap, 1), lifelong_bound(scenario, None, 2)]
    assert 40 < bounds.min()  # at least the load and unload and a trip, and well above zero
    with pytest.raises(ValueError, match="lifelong"):
        lifelong_bound(SimConfig(num_amrs=2), wmap, 0)
    with pytest.raises(ValueError, match="pool"):
        throughput_bound(scenario.config, wmap, 0)
    with pytest.raises(ValueError, match="needs its map"):
        lifelong_bound(scenario.config, None, 0)
