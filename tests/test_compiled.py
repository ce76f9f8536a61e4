"""The envs' compiled replication (:class:`warehouse_marl.core.compiled.CompiledRun`) against the simulation.

Driven decision by decision with the same (random) choices, a compiled run and a :class:`Simulation` must pose
the same requests and end in the same state, event for event: on the paper scenarios and on Hypothesis maps with
every traffic rule (where the route table is dense and connected). The compiled feature encoder must write the
numpy encoder's vector float for float, and the AEC and Parallel envs must play identically with the compiled
path on and off (``WAREHOUSE_MARL_JIT``). Without numba these skip (the envs then run the simulation itself).
"""

from __future__ import annotations

import dataclasses
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tests.strategies import SETTINGS, configs, examples, fits, seeds, warehouse_maps
from tests.test_jit import end_state
from tests.test_reference import RandomWaypoints, fast_policy
from warehouse_marl.core import DispatchRequest, InvalidDecision, Simulation, TaskSet, fork_count
from warehouse_marl.core.compiled import CompiledRun, StdContinuations
from warehouse_marl.core.replication import open_replication, run_policy
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.envs.aec import env as aec_env
from warehouse_marl.envs.parallel import parallel_env

numba = pytest.importorskip("numba", reason="the compiled engine needs numba")


@pytest.fixture(scope="module")
def monkeypatch_module():
    """A monkeypatch for Hypothesis tests (a function-scoped fixture would be shared by their examples anyway)."""
    with pytest.MonkeyPatch.context() as patch:
        yield patch


def assert_same_request(ours, theirs) -> None:
    """Two requests equal field by field: values, dtypes, shapes, and every array read-only."""

    def same(a, b, name):
        if isinstance(a, np.ndarray):
            assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, name
            assert np.array_equal(a, b) and not a.flags.writeable, name
        elif isinstance(a, TaskSet):
            for field in dataclasses.fields(TaskSet):
                same(getattr(a, field.name), getattr(b, field.name), f"{name}.{field.name}")
        elif isinstance(a, tuple) and a and isinstance(a[0], np.ndarray):
            assert len(a) == len(b), name
            for k, (x, y) in enumerate(zip(a, b)):
                same(x, y, f"{name}[{k}]")
        elif name == "map":
            assert a.sha256 == b.sha256
        elif name == "route_table":
            assert a.map.sha256 == b.map.sha256
        else:
            assert a == b and type(a) is type(b), name

    for field in dataclasses.fields(DispatchRequest):
        same(getattr(ours, field.name), getattr(theirs, field.name), field.name)
    distances = ours.distances_to_pickups()
    assert distances.dtype == theirs.distances_to_pickups().dtype
    assert distances.tolist() == theirs.distances_to_pickups().tolist()


def play_both(make, seed: int, check_features=None) -> tuple:
    """Drive ``make()`` as a simulation and as a compiled run with the same random choices (a third of them with
    random waypoints), checking each request, the compiled engine's read from its arrays included."""
    sim, run = make(), CompiledRun(make())
    policy = RandomWaypoints()
    policy.reset(np.random.default_rng(seed))
    while sim.request is not None:
        request = sim.request
        assert (run.requesting_amr, run.queue, run.time) == (request.amr, request.queue, request.time)
        assert run.std_choice() == sim.std_choice()
        assert run.assigned.tolist() == sim.assigned.tolist() and run.num_delivered == sim.num_delivered
        assert run.cells.tolist() == sim.cells.tolist()
        for amr in range(len(sim.state)):
            assert run.remaining_route(amr).tolist() == sim.remaining_route(amr).tolist()
        assert_same_request(run.request, request)
        if check_features is not None:
            check_features(sim, run)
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
    assert run.done and run.requesting_amr is None and run.queue == ()
    built = run.simulation()
    assert _same_metrics(run.metrics(), built.metrics())  # read from the arrays, or from the built simulation
    return end_state(sim, sim.metrics()), end_state(built, run.metrics())


def test_a_kept_request_stays_the_snapshot_of_its_boundary():
    """A request still referenced when the run moves on keeps its own boundary's values (it is detached)."""
    scenario = get_scenario("S2A4")
    sim, run = scenario.simulation(5), CompiledRun(scenario.simulation(5))
    kept = []
    while sim.request is not None:
        kept.append((run.request, sim.request))  # read nothing from the compiled one yet
        task = sim.std_choice()
        sim.dispatch(task)
        run.dispatch(task)
    assert len(kept) == 20
    for ours, theirs in kept:
        assert_same_request(ours, theirs)


def test_the_compiled_request_pickles_as_a_plain_request():
    run = CompiledRun(get_scenario("S1A2").simulation(3))
    run.dispatch(run.std_choice())
    copy = pickle.loads(pickle.dumps(run.request))
    assert type(copy) is DispatchRequest
    assert_same_request(run.request, copy)  # the copy's arrays are writable: pickle keeps no flags


@settings(max_examples=examples(150), **SETTINGS)
@given(warehouse_maps(), configs(), seeds, st.sampled_from(["std", "random"]))
def test_run_on_both_engines(monkeypatch_module, wmap, config, seed, policy):
    """``run_policy`` hands over to the compiled engine where it can: the same metrics, events and end state as
    the Python engine, waypoints included; where it cannot (a disconnected floor), the Python engine runs."""
    assume(fits(wmap, config))
    try:
        Simulation(wmap, config, seed)
    except ValueError:
        assume(False)
    ends, engines = [], []
    for jit in ("0", "1"):
        monkeypatch_module.setenv("WAREHOUSE_MARL_JIT", jit)
        sim = Simulation(wmap, config, seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the one notice for a map the compiled engine cannot take
            metrics = run_policy(sim, fast_policy(policy))
            replication = open_replication(Simulation(wmap, config, seed))  # the same run, kept to read its end
            engine = type(replication).__name__
            chosen = fast_policy(policy)
            if hasattr(chosen, "reset"):
                chosen.reset(np.random.default_rng(replication.policy_seed))
            while replication.requesting_amr is not None:
                replication.dispatch(chosen(replication.request))
        assert _same_metrics(metrics, replication.metrics())
        ends.append(end_state(replication.simulation(), metrics))
        engines.append(engine)
    assert ends[0] == ends[1]
    assert engines[0] == "Simulation"


def _same_metrics(a, b) -> bool:
    return a.summary() == b.summary() and all(
        np.array_equal(getattr(a, f), getattr(b, f)) for f in ("amr_distance", "amr_hold_steps", "amr_idle_steps",
                                                                "delivery_times"))


@pytest.mark.parametrize("sid", ["S1A2-v0", "S2A3-v0", "S2A4-v0"])
def test_paper_scenarios_request_by_request(sid):
    scenario = get_scenario(sid)
    for seed in seeds_for(sid, "dev", 6):
        ours, theirs = play_both(lambda seed=seed: scenario.simulation(seed), seed)
        assert ours == theirs


def supported_simulation(wmap, config, seed) -> Simulation:
    """A Hypothesis example's simulation, where the compiled run supports it (the example is skipped elsewhere)."""
    assume(fits(wmap, config))
    try:
        sim = Simulation(wmap, config, seed)
    except ValueError:
        assume(False)
    assume(CompiledRun.supports(sim))
    return sim


@settings(max_examples=examples(200), **SETTINGS)
@given(warehouse_maps(), configs(), seeds)
def test_hypothesis_maps_request_by_request(wmap, config, seed):
    """Every traffic rule, speed, handling time and fleet up to 16, on connected maps (where a run is supported)."""
    supported_simulation(wmap, config, seed)
    ours, theirs = play_both(lambda: Simulation(wmap, config, seed), seed)
    assert ours == theirs


def _continuations_match(sim: Simulation) -> None:
    """Every candidate's StdContinuations metrics equal a fork's ``dispatch`` then ``run_std``, one fork each."""
    continuations = StdContinuations.of(sim)
    assert continuations is not None
    for task in np.flatnonzero(sim.assigned < 0).tolist():
        before = fork_count()
        ours = continuations(task)
        assert fork_count() == before + 1
        fork = sim.fork()
        fork.dispatch(task)
        assert _same_metrics(ours, fork.run_std())


@pytest.mark.parametrize("sid", ["S1A2-v0", "S2A3-v0", "S2A4-v0"])
def test_std_continuations_are_a_forks_dispatch_then_run_std(sid):
    scenario = get_scenario(sid)
    for seed in seeds_for(sid, "dev", 3):
        sim = scenario.simulation(seed)
        while sim.request is not None:
            if len(sim.queue) > 1 or sim.time % 3 == 0:  # a sample of requests, several AMRs asking at once among them
                _continuations_match(sim.request.fork())
            sim.dispatch(sim.std_choice())


def test_delayed_continuations_are_holds_in_the_python_simulation(monkeypatch):
    """``delays`` is a hold on each AMR from the request's time: the pure-Python simulation with those holds agrees."""
    scenario, rng, changed = get_scenario("S2A4"), np.random.default_rng(0), 0
    for seed in seeds_for("S2A4-v0", "dev", 2):
        sim = scenario.simulation(seed)
        while sim.request is not None:
            root = sim.request.fork()
            continuations = StdContinuations.of(root)
            delays = rng.integers(0, 4, len(sim.state))
            task = int(rng.choice(np.flatnonzero(sim.assigned < 0)))
            ours = continuations(task, delays)
            monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
            fork = root.fork()
            fork.hold_until = [max(h, fork.time + int(d)) for h, d in zip(fork.hold_until, delays)]
            fork.dispatch(task)
            assert _same_metrics(ours, fork.run_std())
            monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
            changed += not _same_metrics(ours, continuations(task))
            sim.dispatch(sim.std_choice())
    assert changed > 10  # the delays do change continuations


@settings(max_examples=examples(60), **SETTINGS)
@given(warehouse_maps(), configs(), seeds)
def test_std_continuations_on_hypothesis_maps(wmap, config, seed):
    sim = supported_simulation(wmap, config, seed)
    for _ in range(3):
        if sim.request is None:
            break
        _continuations_match(sim)
        sim.dispatch(sim.std_choice())


def test_std_continuations_refuse_a_bad_task_and_leave_the_simulation_alone():
    sim = get_scenario("S1A2").simulation(4)
    sim.dispatch(sim.std_choice())
    taken = int(np.flatnonzero(sim.assigned >= 0)[0])
    state = (sim.time, sim.assigned.tolist(), sim.queue, list(sim._cells))
    continuations = StdContinuations.of(sim)
    for bad in (taken, -1, 10**6, 1.0, True, "3", None):
        with pytest.raises(InvalidDecision):
            continuations(bad)
    for bad in (np.zeros(3, int), np.full(2, 1.5), np.array([1, -1]), [[0, 0]]):
        with pytest.raises(ValueError, match="delays must be 2 non-negative integers"):
            continuations(sim.std_choice(), bad)
    first = continuations(sim.std_choice())
    assert _same_metrics(first, continuations(sim.std_choice(), np.zeros(2, int)))
    assert _same_metrics(first, continuations(sim.std_choice()))  # each call starts from the same state
    assert state == (sim.time, sim.assigned.tolist(), sim.queue, list(sim._cells))
    sim.run_std()
    assert StdContinuations.of(sim) is None  # no request pending
    with pytest.raises(ValueError, match="StdContinuations needs"):
        StdContinuations(sim)


def test_the_packed_moves_are_the_next_hops():
    table = get_scenario("S2A4").simulation(0).route_table
    packed = table.packed_directions()
    width, cells = table.map.shape[1], np.arange(table.map.num_cells)
    moves = (packed[:, cells >> 2] >> ((cells & 3) * 2)) & 3
    offsets = np.array([-width, width, -1, 1])
    moving = table.target_dist > 0
    assert np.array_equal((cells + offsets[moves])[moving], table.target_hop[moving])
    assert packed.nbytes * 16 <= table.target_hop.nbytes + 16 * len(packed) and not packed.flags.writeable


def test_compiled_features_equal_the_numpy_encoder():
    env = aec_env("S2A4").unwrapped
    encoder = env._features

    def check(sim, run):
        encoder.begin(sim)
        for i in range(len(sim.state)):
            np.testing.assert_array_equal(encoder.encode(run, i), encoder.encode(sim, i))

    scenario = get_scenario("S2A4")
    for seed in seeds_for("S2A4-v0", "dev", 3):
        play_both(lambda seed=seed: scenario.simulation(seed), seed, check)


def test_a_bad_task_is_refused_and_changes_nothing():
    run = CompiledRun(get_scenario("S1A2").simulation(4))
    taken = int(np.flatnonzero(run.assigned < 0)[0])
    run.dispatch(taken)
    state = (run.time, run.assigned.tolist(), run.requesting_amr, run.cells.tolist(), run.amr_rows.tolist())
    with pytest.raises(InvalidDecision, match=f"task {taken} is not unassigned"):
        run.dispatch(taken)
    for bad in (-1, 10**6, 1.0, True, "3", None):
        with pytest.raises(InvalidDecision):
            run.dispatch(bad)
    assert state == (run.time, run.assigned.tolist(), run.requesting_amr, run.cells.tolist(), run.amr_rows.tolist())
    with pytest.raises(ValueError, match="read-only"):
        run.assigned[0] = 3  # the live arrays are handed out read-only
    sim = get_scenario("S1A2").simulation(4)
    sim.run_std()
    with pytest.raises(ValueError, match="CompiledRun needs"):
        CompiledRun(sim)  # done: no request pending


def test_a_compiled_run_pickles_mid_replication():
    run = CompiledRun(get_scenario("S2A3").simulation(9))
    for _ in range(5):
        run.dispatch(run.std_choice())
    clone = pickle.loads(pickle.dumps(run))
    while run.requesting_amr is not None:
        task = run.std_choice()
        run.dispatch(task)
        clone.dispatch(task)
    assert _same_metrics(run.metrics(), clone.metrics()) and clone.simulation().events == run.simulation().events
    with pytest.raises(RuntimeError, match="no dispatch request is pending"):
        run.dispatch(0)


def play_aec(monkeypatch, jit: bool, obs_type: str) -> list:
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1" if jit else "0")
    env = aec_env("S2A4", obs_type=obs_type)
    out = []
    for seed in seeds_for("S2A4-v0", "dev", 2):
        env.reset(seed=int(seed))
        assert isinstance(env.unwrapped._run, CompiledRun) == jit
        rng = np.random.default_rng(seed)
        for agent in env.agent_iter():
            obs, reward, terminated, truncated, info = env.last()
            valid = np.flatnonzero(obs["action_mask"])
            action = None if terminated or truncated else int(rng.integers(env.unwrapped.max_tasks + 2))
            if action is not None and rng.random() < 0.8:  # mostly valid, some invalid (STD's answer)
                action = int(valid[rng.integers(len(valid))])
            info = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in info.items()}
            out.append((agent, obs["observation"].tolist(), obs["action_mask"].tolist(), reward, info, action))
            env.step(action)
        out.append(env.unwrapped.sim.metrics().summary())
    return out


@pytest.mark.parametrize("obs_type", ["features", "image"])
def test_the_aec_env_plays_the_same_compiled_or_not(monkeypatch, obs_type):
    assert play_aec(monkeypatch, True, obs_type) == play_aec(monkeypatch, False, obs_type)


def play_parallel(monkeypatch, jit: bool) -> list:
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1" if jit else "0")
    env = parallel_env("S2A3")
    out = []
    for seed in seeds_for("S2A3-v0", "dev", 2):
        _, infos = env.reset(seed=int(seed))
        rng = np.random.default_rng(seed)
        while env.agents:
            actions = {a: int(rng.integers(env.num_actions)) for a in env.agents}  # clashes and invalid ones too
            obs, rewards, terms, truncs, infos = env.step(actions)
            out.append(({a: o["observation"].tolist() for a, o in obs.items()}, rewards, terms, truncs,
                        {a: {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in i.items()}
                         for a, i in infos.items()}))
    return out


def test_the_parallel_env_plays_the_same_compiled_or_not(monkeypatch):
    assert play_parallel(monkeypatch, True) == play_parallel(monkeypatch, False)


def test_env_sim_is_a_snapshot_of_the_state_after_each_step(monkeypatch):
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
    env = aec_env("S1A2")
    env.reset(seed=3)
    first = env.unwrapped.sim
    assert env.unwrapped.sim is first  # reused until the next step
    env.step(int(np.flatnonzero(env.last()[0]["action_mask"])[0]))
    after = env.unwrapped.sim
    assert after is not first and after.time >= first.time
    assert after.assigned.tolist() == env.unwrapped._run.assigned.tolist()
    assert env.unwrapped.request.amr == env.unwrapped._run.requesting_amr



def test_the_aec_speed_benchmark_runs_both_ways():
    script = Path(__file__).resolve().parent.parent / "benchmarks" / "aec_speed.py"
    proc = subprocess.run([sys.executable, str(script), "--scenario", "S1A2", "--replications", "1", "--rounds", "1"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = [line.split() for line in proc.stdout.splitlines() if line.startswith("S1A2-v0")]
    compiled = [row for row in rows if "compiled" in row]
    python = [row for row in rows if "python" in row]
    assert len(compiled) == len(python) == 4  # aec features, aec image, parallel features, core
    assert all(row[-1].startswith("x") for row in compiled) and not any(row[-1].startswith("x") for row in python)
