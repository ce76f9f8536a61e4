"""The dispatchers on lifelong replications: every registered one runs (or refuses clearly), none can peek.

No peeking: two replications that agree up to boundary ``T`` and differ after it (a trace whose later rows
differ; a breakdown schedule whose later incidents differ) must look the same to a look-ahead dispatcher at
every request up to ``T``: the same request, the same rollout values and choice, the same fork continuations.
Common random numbers: two policies on a seed meet the same arrivals and the same incidents.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from warehouse_marl.core.config import Disruption, TaskStream
from warehouse_marl.core.request import DispatchRequest
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.sim import Simulation
from warehouse_marl.core.streams import Disruptions, draw_arrivals, draw_disruptions
from warehouse_marl.core.types import TaskSet, frozen
from warehouse_marl.policies import make_policy, policy_names
from warehouse_marl.policies.lookahead import Rollout, lifelong_cost
from warehouse_marl.policies.rules import AgeCappedSTD

T = 700  # the replications of a no-peeking pair agree up to this boundary
SEED = 5


@pytest.fixture(scope="module")
def wmap():
    return get_scenario("S2A4-v0").load_map()


def lifelong_config(horizon: int = 1000, **changes):
    """S2A4's rules and fleet with Poisson arrivals near 85 % utilisation, 32 visible tasks."""
    base = get_scenario("S2A4-v0").config
    fields = {"stream": TaskStream("poisson", rate=0.047), "horizon": horizon, "warmup": 100, "max_visible": 32}
    return base.replace(**{**fields, **changes})


def write_trace(path, pickups: np.ndarray, dropoffs: np.ndarray, release: np.ndarray) -> str:
    """A trace CSV of tasks (``(row, col)`` pickups and drop-offs) arriving at ``release``."""
    lines = ["arrival,pickup_row,pickup_col,dropoff_row,dropoff_col"]
    for t, (pr, pc), (dr, dc) in zip(release.tolist(), pickups.tolist(), dropoffs.tolist()):
        lines.append(f"{t},{pr},{pc},{dr},{dc}")
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def arrival_pair(wmap, tmp_path):
    """Two replications whose traces agree on every row arriving at or before ``T`` and differ after it."""
    poisson = lifelong_config()
    a, b = draw_arrivals(wmap, poisson, 1), draw_arrivals(wmap, poisson, 2)
    early, late = a.release <= T, b.release > T
    first = write_trace(tmp_path / "first.csv", a.tasks.pickups, a.tasks.dropoffs, a.release)
    second = write_trace(tmp_path / "second.csv",
                         *(np.concatenate([x[early], y[late]]) for x, y in (
                             (a.tasks.pickups, b.tasks.pickups), (a.tasks.dropoffs, b.tasks.dropoffs),
                             (a.release, b.release))))
    return [Simulation(wmap, lifelong_config(stream=TaskStream("trace", trace=path)), SEED)
            for path in (first, second)]


def incident_pair(wmap, tmp_path):
    """Two replications on one seed whose breakdown schedules agree on every incident starting at or before
    ``T`` and differ after it."""
    config = lifelong_config(breakdowns=Disruption(0.004, 10, 60), on_breakdown="release")
    sims = [Simulation(wmap, config, SEED), Simulation(wmap, config, SEED)]
    own, other = draw_disruptions(config, SEED), draw_disruptions(config, SEED + 1)
    early, late = own.start <= T, other.start > T
    order = np.lexsort((np.concatenate([own.amr[early], other.amr[late]]),
                        np.concatenate([own.start[early], other.start[late]])))
    sims[1]._disruptions = Disruptions(*(frozen(np.concatenate([getattr(own, f)[early], getattr(other, f)[late]])[order])
                                         for f in ("start", "amr", "end", "breakdown")))
    # Replaced at the first request, before T: the incidents started by then are in the kept prefix.
    assert sims[1].time < T and (own.start[: sims[1]._next_incident] <= sims[1].time).all()
    assert len(sims[1].disruptions) and not np.array_equal(sims[0].disruptions.start, sims[1].disruptions.start)
    return sims


def assert_same_request(a: DispatchRequest, b: DispatchRequest) -> None:
    """Every field equal (the configs apart from the trace file they name)."""
    for field in dataclasses.fields(DispatchRequest):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if field.name == "config":
            assert x.replace(stream=TaskStream()) == y.replace(stream=TaskStream())
        elif isinstance(x, TaskSet):
            for part in dataclasses.fields(TaskSet):
                assert np.array_equal(getattr(x, part.name), getattr(y, part.name)), (field.name, part.name)
        elif isinstance(x, np.ndarray):
            assert np.array_equal(x, y), field.name
        elif isinstance(x, tuple) and x and isinstance(x[0], np.ndarray):
            assert all(np.array_equal(p, q) for p, q in zip(x, y, strict=True)), field.name
        elif field.name in ("map", "route_table"):
            assert x is y
        else:
            assert x == y, field.name


def continuation(request: DispatchRequest, task: int) -> tuple:
    """What a fork of ``request`` that dispatches ``task`` and then runs STD to its end delivers, and when."""
    fork = request.fork()
    assert fork.revealed == len(request.all_tasks)
    fork.dispatch(task)
    metrics = fork.run_std()
    assert fork.revealed == len(request.all_tasks) == len(fork.tasks)  # a fork reveals no new task
    return metrics.makespan, metrics.delivery_times.tolist(), metrics.distance, metrics.traffic


@pytest.mark.parametrize("pair", [arrival_pair, incident_pair], ids=["arrivals", "incidents"])
def test_a_lookahead_policy_cannot_tell_futures_apart(wmap, tmp_path, pair):
    """Up to ``T`` the two replications give the same requests, rollout values, choices and continuations;
    after it they part (so the test could fail)."""
    sims = pair(wmap, tmp_path)
    policies = [Rollout(), Rollout()]
    compared = 0
    while sims[0].request is not None and sims[0].time <= T:
        requests = [sim.request for sim in sims]
        assert requests[1] is not None
        assert_same_request(*requests)
        values = [p.candidate_values(r) for p, r in zip(policies, requests)]
        assert values[0] == values[1]
        choices = [p(r) for p, r in zip(policies, requests)]
        assert choices[0] == choices[1]
        assert continuation(requests[0], choices[0]) == continuation(requests[1], choices[1])
        for sim in sims:
            sim.dispatch(choices[0])
        compared += 1
    assert compared >= 20 and sims[0].time > T
    finals = [sim.run(Rollout()) for sim in sims]
    assert finals[0].delivery_times.tolist() != finals[1].delivery_times.tolist()


def test_a_lifelong_request_holds_only_revealed_tasks(wmap):
    """``all_tasks`` and the per-task arrays hold the tasks released by the request's time, no more; ``tasks``
    are the oldest visible unassigned ones; a fork knows no future arrival or incident."""
    config = lifelong_config(max_visible=3, breakdowns=Disruption(0.004, 10, 60))
    sim = Simulation(wmap, config, SEED)
    release = sim.release.copy()
    policy, seen, limited = make_policy("std-age"), 0, 0
    while sim.request is not None:
        request = sim.request
        known = int((release <= request.time).sum())
        assert len(request.all_tasks) == known == sim.revealed
        for name in ("assigned", "delivery_times", "dispatch_times", "release_times"):
            assert len(getattr(request, name)) == known, name
        assert (request.release_times <= request.time).all()
        unassigned = np.flatnonzero(request.assigned < 0)
        assert request.tasks.ids.tolist() == unassigned[:3].tolist()
        limited += len(unassigned) > 3
        if seen % 10 == 0:
            fork = request.fork()
            assert len(fork.disruptions) == 0 and fork.revealed == known
            fork.dispatch(int(request.tasks.ids[0]))
            fork.run_std()
            assert fork.revealed == known
        sim.dispatch(policy(request))
        seen += 1
    assert seen > 30 and limited > 0


def test_policies_meet_the_same_arrivals_and_incidents(wmap):
    """Common random numbers: on one seed, STD and FCFS meet the same tasks at the same times and the same
    breakdown schedule, though they dispatch differently."""
    config = lifelong_config(breakdowns=Disruption(0.004, 10, 60), delays=Disruption(0.004, 1, 8))
    sims = [Simulation(wmap, config, SEED) for _ in range(2)]
    metrics = [sim.run(make_policy(name)) for sim, name in zip(sims, ("std", "fcfs"))]
    assert metrics[0].delivery_times.tolist() != metrics[1].delivery_times.tolist()
    n = min(sim.revealed for sim in sims)
    assert n > 30
    for name in ("pickup_cells", "dropoff_cells", "kinds"):
        assert np.array_equal(getattr(sims[0].tasks, name)[:n], getattr(sims[1].tasks, name)[:n]), name
    assert np.array_equal(sims[0].release[:n], sims[1].release[:n])
    assert len(sims[0].disruptions) > 0
    for name in ("start", "amr", "end", "breakdown"):
        assert np.array_equal(getattr(sims[0].disruptions, name), getattr(sims[1].disruptions, name)), name


@pytest.mark.parametrize("name", policy_names())
def test_every_registered_policy_runs_a_lifelong_replication_or_refuses(wmap, name):
    """A short lifelong replication with breakdowns that release tasks: each policy runs it to the horizon
    with valid choices, or (``plan`` and ``search``, whole-mission planners) refuses with a one-line error."""
    if name.startswith("paper-dqn") or name in ("distilled", "ippo", "mappo"):
        pytest.importorskip("torch")
    config = lifelong_config(horizon=500, breakdowns=Disruption(0.004, 10, 60), on_breakdown="release")
    sim = Simulation(wmap, config, SEED)
    if name in ("plan", "search"):
        with pytest.raises(ValueError, match="batch replications only") as info:
            sim.run(make_policy(name))
        assert "\n" not in str(info.value)
        return
    metrics = sim.run(make_policy(name))
    assert sim.done and sim.time == config.horizon and metrics.lifelong.deliveries > 0


def test_rollout_scores_a_lifelong_candidate_by_the_revealed_tasks_flow_time(wmap):
    """On a lifelong request every candidate's value is the total flow time of the revealed tasks in its STD
    continuation (open tasks at the horizon), then the continuation's end; the choice is the first minimum;
    the candidates are STD's choice and the ``lifelong_candidates`` nearest."""
    sim = Simulation(wmap, lifelong_config(), SEED)
    rollout, checked = Rollout(lifelong_candidates=3), 0
    while sim.request is not None:
        request = sim.request
        if len(request.tasks) >= 4 and checked < 5:
            tasks = rollout.candidate_tasks(request)
            nearest = request.tasks.ids[np.argsort(request.distances_to_pickups(), kind="stable")][:3]
            assert tasks == nearest.tolist()
            values = rollout.candidate_values(request)
            for task in tasks:
                fork = request.fork()
                fork.dispatch(task)
                metrics = fork.run_std()
                delivered = np.where(metrics.delivery_times >= 0, metrics.delivery_times, 1000)
                assert values[task] == (int((delivered - request.release_times).sum()), metrics.makespan)
                assert values[task] == lifelong_cost(metrics, request.release_times, 1000)
            best = min(values.values())
            assert rollout(request) == next(t for t in tasks if values[t] == best)
            checked += 1
        sim.dispatch(rollout(request))
    assert checked == 5


def test_lifelong_settings_leave_a_batch_rollout_alone(wmap):
    """``lifelong_candidates`` applies to lifelong requests only: on a batch replication every setting of it
    makes the same choices as the default rollout."""
    scenario = get_scenario("S2A4-v0")
    first, second = (scenario.run(Rollout(lifelong_candidates=k), seed=3) for k in (1, None))
    assert first.delivery_times.tolist() == second.delivery_times.tolist()
    sim = scenario.simulation(3)
    assert len(Rollout(lifelong_candidates=1).candidate_tasks(sim.request)) == len(sim.request.tasks)


def test_fcfs_and_std_age_choose_as_documented(wmap):
    """FCFS takes the oldest visible task; ``std-age`` takes it once older than its cap, else STD's."""
    sim = Simulation(wmap, lifelong_config(), SEED)
    std, fcfs, capped, patient = make_policy("std"), make_policy("fcfs"), AgeCappedSTD(60), AgeCappedSTD(10**6)
    differ = old = 0
    while sim.request is not None:
        request = sim.request
        oldest = int(request.tasks.ids[0])
        assert fcfs(request) == oldest and patient(request) == std(request)
        age = request.time - int(request.release_times[oldest])
        assert capped(request) == (oldest if age > 60 else std(request))
        old += age > 60
        differ += std(request) != oldest
        sim.dispatch(std(request))
    assert old > 0 and differ > 0
    with pytest.raises(ValueError, match="max_age"):
        AgeCappedSTD(-1)
