"""Lifelong replications in the core (the Python engine): task streams, incidents, measures, bad input.

The compiled engine's equality with these rules is tested in ``tests/test_lifelong_engines.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import TINY_ROWS, grid
from warehouse_marl.core.config import Disruption, SimConfig, TaskStream
from warehouse_marl.core.measures import lifelong_measures, measure_of, primary_measure
from warehouse_marl.core.scenarios import V0_TRAFFIC, config_sha256, get_scenario
from warehouse_marl.core.sim import Simulation
from warehouse_marl.core.streams import draw_arrivals, draw_disruptions
from warehouse_marl.core.trace import TraceError, load_trace
from warehouse_marl.core.types import AmrState, InvalidDecision

S2 = get_scenario("S2A4").load_map()
TINY = grid(*TINY_ROWS)


def poisson(rate=0.04, horizon=1500, **changes) -> SimConfig:
    """S2 with 4 AMRs under Poisson arrivals (V0 traffic)."""
    fields = dict(num_amrs=4, traffic=V0_TRAFFIC, stream=TaskStream("poisson", rate=rate), horizon=horizon,
                  warmup=200)
    fields.update(changes)
    return SimConfig(**fields)


BREAKDOWNS = dict(breakdowns=Disruption(0.004, 15, 50), delays=Disruption(0.004, 1, 10))


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("make, message", [
    (lambda: TaskStream("poisson", rate=0), "TaskStream.rate must be a number > 0"),
    (lambda: TaskStream("poisson", rate=-0.5), "TaskStream.rate must be a number > 0"),
    (lambda: TaskStream("poisson"), "exactly one of rate and rates"),
    (lambda: TaskStream("poisson", rates=((10, 0.1),)), "start steps must be integers from 0"),
    (lambda: TaskStream("poisson", rates=((0, 0.1), (50, 0.0))), "the rate from step 50 must be > 0"),
    (lambda: TaskStream("pool", pool_size=0), "TaskStream.pool_size must be an integer >= 1"),
    (lambda: TaskStream("pool", pool_size=4, rate=0.1), "TaskStream.rate does not apply to a 'pool' stream"),
    (lambda: TaskStream("fifo"), "TaskStream.kind must be one of"),
    (lambda: Disruption(1.5), "Disruption.prob must be a probability in [0, 1], got 1.5"),
    (lambda: Disruption(-0.1), "Disruption.prob must be a probability in [0, 1]"),
    (lambda: Disruption(0.1, 20, 10), "Disruption.max_steps must be an integer in [min_steps=20"),
    (lambda: poisson(horizon=300, warmup=300), "SimConfig.warmup must be below the horizon (300), got 300"),
    (lambda: poisson(horizon=None), "SimConfig.horizon is needed by a 'poisson' stream"),
    (lambda: SimConfig(num_amrs=2, breakdowns=Disruption(0.1)), "SimConfig.breakdowns needs a horizon"),
    (lambda: poisson(on_breakdown="drop"), "SimConfig.on_breakdown must be one of"),
    (lambda: poisson(max_visible=0), "SimConfig.max_visible must be an integer >= 1, got 0"),
])
def test_bad_config_is_one_line_naming_the_field(make, message):
    with pytest.raises(ValueError) as info:
        make()
    assert message in str(info.value) and "\n" not in str(info.value)


def _trace(tmp_path, *rows, header="arrival,pickup_row,pickup_col,dropoff_row,dropoff_col"):
    path = tmp_path / "orders.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


# TINY: shelves at (1, 1), (1, 4), (1, 7); docks at (5, 1), (5, 8); (2, 2) is floor, (3, 2) a wall.
@pytest.mark.parametrize("rows, where, message", [
    (["0,1,1,5,1", "5,2,2,5,8"], ":3:", "pickup (2, 2) is not a shelf location or a dock"),
    (["0,1,1,5,1", "5,1,4,9,9"], ":3:", "dropoff (9, 9) is outside the 7 x 10 map"),
    (["4,1,1,5,1", "3,1,4,5,8"], ":3:", "arrival 3 is before the previous row's 4"),
    (["0,1,1,1,1"], ":2:", "pickup equals drop-off (1, 1)"),
    (["0,1,1,1,4"], ":2:", "must be a shelf location and a dock"),
    (["0,1,x,5,1"], ":2:", "pickup_col 'x' is not an integer"),
    (["-1,1,1,5,1"], ":2:", "arrival -1 is below 0"),
    (["0,1,1,5"], ":2:", "4 fields, expected 5"),
])
def test_a_bad_trace_row_names_file_row_and_field(tmp_path, rows, where, message):
    path = _trace(tmp_path, *rows)
    with pytest.raises(TraceError) as info:
        load_trace(path, TINY)
    text = str(info.value)
    assert text.startswith(f"{path}{where}") and message in text and "\n" not in text


def test_a_trace_with_a_wrong_header_or_no_rows_is_refused(tmp_path):
    with pytest.raises(TraceError, match=r":1: header 'arrival,pickup,dropoff', expected arrival,pickup_row"):
        load_trace(_trace(tmp_path, "0,1,1", header="arrival,pickup,dropoff"), TINY)
    with pytest.raises(TraceError, match="no tasks after the header"):
        load_trace(_trace(tmp_path), TINY)
    with pytest.raises(TraceError, match="cannot read the trace"):
        load_trace(tmp_path / "missing.csv", TINY)


def test_a_bad_trace_fails_before_the_replication_starts(tmp_path):
    path = _trace(tmp_path, "0,1,1,5,1", "2,2,2,5,8")
    config = SimConfig(num_amrs=2, stream=TaskStream("trace", trace=str(path)), horizon=300)
    with pytest.raises(TraceError, match=":3: pickup"):
        Simulation(TINY, config, seed=1)


def test_a_trace_replays_its_orders_at_their_arrival_times(tmp_path):
    path = _trace(tmp_path, "0,1,1,5,1", "40,5,8,1,7", "40,1,4,5,8", "90,5,1,1,1")
    tasks, arrivals = load_trace(path, TINY)
    assert arrivals.tolist() == [0, 40, 40, 90]
    assert tasks.pickups.tolist() == [[1, 1], [5, 8], [1, 4], [5, 1]]
    assert tasks.kinds.tolist() == [0, 1, 0, 1]  # retrieval, storage, retrieval, storage
    sim = Simulation(TINY, SimConfig(num_amrs=2, stream=TaskStream("trace", trace=str(path)), horizon=400), seed=3)
    seen = set()
    while sim.request is not None:
        request = sim.request
        assert all(arrivals[i] <= request.time for i in request.tasks.ids)
        assert len(request.all_tasks) == int((arrivals <= request.time).sum())
        assert str(path) not in repr(request.config) and request.config.stream.trace_sha256 is None  # no peeking
        seen.update(request.tasks.ids.tolist())
        sim.dispatch(sim.std_choice())
    metrics = sim.metrics()
    assert seen == {0, 1, 2, 3} and metrics.delivered == 4
    assert (sim.dispatch_time >= arrivals).all()


# --------------------------------------------------------------------------- the paper's world is unchanged
def test_batch_configs_hash_as_before_the_lifelong_fields():
    # The values the committed leaderboard entries record.
    assert get_scenario("S1A2").config_sha256.startswith("9e3f7ba40c37")
    assert get_scenario("S2A3").config_sha256.startswith("1111b8d9473891")
    assert get_scenario("S2A4").config_sha256.startswith("88d105f6b1c098")
    assert config_sha256(poisson()) != config_sha256(poisson(rate=0.05))


def test_a_batch_replication_draws_its_tasks_as_before():
    config = get_scenario("S2A4").config
    arrivals = draw_arrivals(S2, config, 11)
    sim = Simulation(S2, config, 11)
    assert (arrivals.release == 0).all() and arrivals.initial == 0 and len(sim.disruptions) == 0
    assert primary_measure(config) == "makespan" and sim.run_std().lifelong is None


# --------------------------------------------------------------------------- streams and incidents
def test_poisson_locations_do_not_depend_on_the_rate_and_arrivals_follow_it():
    low, high = draw_arrivals(S2, poisson(0.02, 3000), 5), draw_arrivals(S2, poisson(0.06, 3000), 5)
    n = len(low.release)
    assert (low.tasks.pickup_cells == high.tasks.pickup_cells[:n]).all()
    assert (np.diff(high.release) >= 0).all() and high.release.min() >= 1 and high.release.max() < 3000
    assert 0.045 < len(high.release) / 3000 < 0.075 and 0.012 < n / 3000 < 0.028
    pieces = TaskStream("poisson", rates=((0, 0.01), (1000, 0.1)))
    arrivals = draw_arrivals(S2, poisson(horizon=2000, stream=pieces), 5).release
    assert (arrivals < 1000).sum() < (arrivals >= 1000).sum() / 4


def test_incidents_are_drawn_up_front_the_same_for_every_policy():
    config = poisson(**BREAKDOWNS)
    first = Simulation(S2, config, seed=8)
    second = Simulation(S2, config, seed=8)
    for sim, choose in ((first, lambda s: s.std_choice()), (second, lambda s: int(s.request.tasks.ids[-1]))):
        while sim.request is not None:
            sim.dispatch(choose(sim))
    a, b = first.disruptions, second.disruptions
    assert len(a) > 10 and all((getattr(a, f) == getattr(b, f)).all() for f in ("start", "amr", "end", "breakdown"))
    assert a.breakdown.any() and not a.breakdown.all()
    assert (first.release[: first.revealed] == second.release[: second.revealed]).all()
    assert (first.tasks.pickup_cells == second.tasks.pickup_cells).all()
    assert first.metrics().lifelong.lost_steps == second.metrics().lifelong.lost_steps > 0
    assert draw_disruptions(config, 8).start.tolist() == a.start.tolist()
    assert draw_disruptions(config, 9).start.tolist() != a.start.tolist()


def _step_to(sim, t):
    """Dispatch by STD until boundary ``t`` (or the end)."""
    while not sim.done and sim.time < t:
        if sim.request is not None:
            sim.dispatch(sim.std_choice(), until=t)
        else:
            sim.advance(until=t)


@pytest.mark.parametrize("on_breakdown", ["resume", "release"])
def test_a_broken_amr_stops_where_it_is_until_the_repair(on_breakdown):
    config = poisson(0.05, 2000, breakdowns=Disruption(0.003, 20, 40), on_breakdown=on_breakdown)
    sim = Simulation(S2, config, seed=4)
    schedule = sim.disruptions
    travelling = None
    for k in range(len(schedule)):
        start, amr, end = (int(schedule.start[k]), int(schedule.amr[k]), int(schedule.end[k]))
        probe = sim._copy()  # the same future (a fork would know none of it)
        _step_to(probe, start - 1)
        if probe.state[amr] == AmrState.TO_PICKUP and probe.time == start - 1 and probe.hold_until[amr] < start:
            travelling = (start, amr, end, probe.task_of[amr])
            break
    assert travelling is not None, "no breakdown of an AMR on its way to a pickup in this schedule"
    start, amr, end, task = travelling
    _step_to(sim, start)
    cell = sim.cells[amr]
    assert sim.state[amr] == AmrState.BROKEN and sim.broken_until[amr] == end
    if on_breakdown == "release":
        assert sim.assigned[task] == -1 and sim.task_of[amr] == -1 and sim.dispatch_time[task] == -1
    else:
        assert sim.assigned[task] == amr
    for t in range(start + 1, end):
        _step_to(sim, t)
        assert sim.state[amr] == AmrState.BROKEN and sim.cells[amr] == cell
    _step_to(sim, end)
    assert sim.state[amr] != AmrState.BROKEN


def test_a_pool_reveals_one_task_per_delivery_and_ends_at_the_horizon():
    config = SimConfig(num_amrs=4, traffic=V0_TRAFFIC, stream=TaskStream("pool", pool_size=6), horizon=1200,
                       max_visible=4)
    sim = Simulation(S2, config, seed=2)
    while sim.request is not None:
        request = sim.request
        assert sim.revealed == 6 + sim.num_delivered
        assert len(request.tasks) <= 4
        assert request.tasks.ids.tolist() == sim.unassigned()[:4].tolist()  # the oldest visible
        hidden = sim.unassigned()[4:]
        if len(hidden):
            with pytest.raises(InvalidDecision, match="is not a visible unassigned task"):
                sim.dispatch(int(hidden[0]))
        with pytest.raises(InvalidDecision):
            sim.dispatch(sim.revealed)  # not revealed yet
        sim.dispatch(int(request.tasks.ids[0]))
    metrics = sim.metrics()
    assert sim.done and not sim.truncated and sim.time == 1200 and metrics.makespan == 1200
    assert primary_measure(config) == "throughput" and measure_of(metrics, "throughput") > 0
    assert metrics.lifelong.backlog == sim.revealed - sim.num_delivered == 6 - sum(
        1 for i in range(4) if sim.task_of[i] >= 0 and sim.delivery_time[sim.task_of[i]] >= 0)


def test_a_fork_knows_no_future_arrivals_or_incidents():
    config = poisson(0.05, 2000, **BREAKDOWNS)
    sim = Simulation(S2, config, seed=6)
    _step_to(sim, 700)
    while sim.request is None:
        sim.advance()
    fork = sim.fork()
    known = sim.revealed
    assert len(fork.disruptions) == 0 and len(sim.disruptions) > 0
    fork.run_std()
    assert fork.revealed == known and fork.num_delivered == known and fork.time < config.horizon
    for twin in (sim.request.fork(),):
        assert len(twin.tasks) == known and twin.revealed == known
        twin.run_std()
        assert twin.metrics().summary() == fork.metrics().summary()


# --------------------------------------------------------------------------- measures
def test_the_measures_follow_their_definitions():
    config = poisson(0.05, 2000, **BREAKDOWNS)
    sim = Simulation(S2, config, seed=12)
    metrics = sim.run_std()
    life = metrics.lifelong
    lo, hi = config.warmup, config.horizon
    flows, waits, delivered, busy = [], [], 0, 0
    for k in range(sim.revealed):
        r, d, x = int(sim.release[k]), int(sim.dispatch_time[k]), int(sim.delivery_time[k])
        if lo <= r < hi:
            flows.append((x if x >= 0 else hi) - r)
            waits.append((d if d >= 0 else hi) - r)
        if lo < x <= hi:
            delivered += 1
        start, stop = (d if d >= 0 else hi), (x if x >= 0 else hi)
        busy += max(0, min(stop, hi) - max(start, lo))
    assert life.arrivals == len(flows) and life.deliveries == delivered
    assert life.flow_mean == pytest.approx(np.mean(flows)) and life.wait_mean == pytest.approx(np.mean(waits))
    assert life.flow_p95 == pytest.approx(np.percentile(flows, 95))
    assert life.throughput == pytest.approx(1000 * delivered / (hi - lo))
    assert life.utilisation == pytest.approx(busy / (4 * (hi - lo)))
    lost = sum(max(0, min(e, hi) - max(s, lo)) for s, e in zip(sim.disruptions.start, sim.disruptions.end))
    assert life.lost_steps == lost > 0
    assert life.backlog == sim.revealed - sim.num_delivered
    assert metrics.summary()["flow_mean"] == life.flow_mean


def test_measures_by_hand():
    config = SimConfig(num_amrs=1, stream=TaskStream("poisson", rate=1.0), horizon=100, warmup=10)
    release = np.array([5, 10, 20, 99])
    dispatch = np.array([5, 12, 50, -1])
    delivery = np.array([30, 60, 100, -1])
    m = lifelong_measures(config, release, dispatch, delivery, 4, 7)
    assert m.arrivals == 3 and m.deliveries == 3  # arrivals at 10, 20, 99; deliveries at 30, 60, 100
    assert m.flow_mean == pytest.approx((50 + 80 + 1) / 3)
    assert m.wait_mean == pytest.approx((2 + 30 + 1) / 3)
    assert m.throughput == pytest.approx(1000 * 3 / 90)
    assert m.utilisation == pytest.approx((20 + 48 + 50) / 90)
    assert m.backlog == 1 and m.lost_steps == 7
