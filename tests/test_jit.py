"""The compiled ``run_std`` path (numba, :mod:`warehouse_marl.core.std_kernel`) against the pure-Python one.

Both paths must leave identical metrics, events and end state on every replication: on the paper scenarios
(from the start and from mid-replication forks) and on Hypothesis maps with every ``TrafficRules`` option,
speed and handling time, where the reference simulator checks them too. The switch
(``WAREHOUSE_MARL_JIT=0``) and a missing numba both give the pure-Python path. Without numba installed the
comparisons skip (the pure-Python path is what the rest of the suite tests).
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from hypothesis import assume, given, settings

from tests.helpers import KernelSpy
from tests.reference.sim import ReferenceSim, reference_std
from tests.strategies import SETTINGS, configs, examples, fits, seeds, warehouse_maps
from tests.test_reference import assert_same
from warehouse_marl.core import Simulation
from warehouse_marl.core import kernel as kernel_module
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.policies import ShortestTravelDistance

numba = pytest.importorskip("numba", reason="the compiled engine needs numba (a dependency of the package)")


def end_state(sim: Simulation, metrics) -> tuple:
    """Everything a finished simulation holds that either path writes."""
    return (
        metrics.summary(), metrics.truncated, metrics.delivered, metrics.amr_distance.tolist(),
        metrics.amr_hold_steps.tolist(), metrics.amr_idle_steps.tolist(), metrics.delivery_times.tolist(),
        sim.events, sim._cells, [int(s) for s in sim.state], [type(s) for s in sim.state], sim.task_of,
        sim.route_idx, sim.handling_until, sim.hold_until, sim.parked_at, sim._moved, sim._held_steps,
        [r.tolist() for r in sim.route], sim._rows, sim._cols, sorted(sim._contact), sim.substep,
        sim._boundary_done, sim._queue, sim.done, sim.truncated, sim.traffic, sim.contacts, sim.num_delivered,
        sim._num_unassigned, sim.assigned.tolist(), sim.request,
    )


def run_std(make, jit: bool, monkeypatch) -> tuple:
    """``make().run_std()`` with the compiled path on or off: its end state, or the exception it raised."""
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1" if jit else "0")
    sim = make()
    try:
        return end_state(sim, sim.run_std())
    except ValueError as exc:  # no route (a pocket): both paths must raise the same
        return ("raised", type(exc), str(exc))


def test_the_switch(monkeypatch):
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
    assert not kernel_module.jit_enabled() and kernel_module.compiled_kernel() is None
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
    assert kernel_module.jit_enabled() and kernel_module.compiled_kernel() is not None
    monkeypatch.delenv("WAREHOUSE_MARL_JIT")
    assert kernel_module.jit_enabled()


def test_the_compiled_path_runs_when_on(monkeypatch):
    """On: the kernel runs (a spy sees it); off: it does not."""
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
    spy = KernelSpy(kernel_module.compiled_kernel())
    monkeypatch.setattr(kernel_module, "_kernel", spy)
    scenario = get_scenario("S2A4")
    seed = seeds_for("S2A4-v0", "dev", 1)[0]
    scenario.simulation(seed).run_std()
    assert spy.calls == 1
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
    scenario.simulation(seed).run_std()
    assert spy.calls == 1


def test_without_numba_the_python_path_runs(monkeypatch):
    """A missing numba (the module's import failed) gives the pure-Python path, with the same results."""
    scenario = get_scenario("S1A2")
    seed = seeds_for("S1A2-v0", "dev", 1)[0]
    compiled = run_std(lambda: scenario.simulation(seed), True, monkeypatch)
    monkeypatch.setattr(kernel_module, "_kernel", False)
    assert kernel_module.compiled_kernel() is None
    assert run_std(lambda: scenario.simulation(seed), True, monkeypatch) == compiled


def test_importing_the_core_does_not_import_numba():
    code = "import sys, warehouse_marl.core; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("sid", ["S1A2-v0", "S2A3-v0", "S2A4-v0"])
def test_paper_scenarios_identical(sid, monkeypatch):
    """From the start, and from a fork after 5 STD decisions and a pause mid-replication, on dev seeds."""
    scenario = get_scenario(sid)
    for seed in seeds_for(sid, "dev", 8):
        def forked():
            sim, std = scenario.simulation(seed), ShortestTravelDistance()
            for _ in range(5):
                sim.dispatch(std(sim.request))
            sim.advance(until=sim.time + 3)
            return sim.fork()

        def from_request():  # a fork rebuilt from a request alone, pending its dispatch
            sim, std = scenario.simulation(seed), ShortestTravelDistance()
            for _ in range(7):
                sim.dispatch(std(sim.request))
            return sim.request.fork()

        for make in (lambda: scenario.simulation(seed), forked, from_request):
            assert run_std(make, True, monkeypatch) == run_std(make, False, monkeypatch)


def test_custom_tasks_outside_the_table_fall_back(monkeypatch):
    """A pickup that is not a shelf or dock cell is not in the dense table: the Python path runs."""
    scenario = get_scenario("S1A2")
    wmap, config = scenario.load_map(), scenario.config
    base = Simulation(wmap, config, 3).tasks
    floor = int(wmap.start_cells[0])
    from warehouse_marl.core import TaskSet

    tasks = TaskSet(base.ids, base.kinds, base.pickup_cells.copy(), base.dropoff_cells, base.pickups, base.dropoffs)
    tasks.pickup_cells[0] = floor  # a copy: the frozen original is untouched
    make = lambda: Simulation(wmap, config, 3, tasks=tasks)  # noqa: E731
    assert run_std(make, True, monkeypatch) == run_std(make, False, monkeypatch)
    # and both are STD: the same choices as the request-based rule, which measures the floor cell's distances
    assert make().run_std().summary() == make().run(ShortestTravelDistance()).summary()


@settings(max_examples=examples(300), **SETTINGS)
@given(warehouse_maps(), configs(), seeds)
def test_hypothesis_maps_identical(wmap, config, seed):
    """Every traffic rule, speed, handling time and fleet up to 16: the two paths and the reference agree."""
    assume(fits(wmap, config))
    with pytest.MonkeyPatch.context() as monkeypatch:
        compiled = run_std(lambda: Simulation(wmap, config, seed), True, monkeypatch)
        python = run_std(lambda: Simulation(wmap, config, seed), False, monkeypatch)
    assert compiled == python
    if compiled[0] != "raised":
        sim = Simulation(wmap, config, seed)
        metrics = sim.run_std()  # compiled (the default)
        assert_same(sim, metrics, ReferenceSim(wmap, config, seed).run(reference_std))


@settings(max_examples=examples(150), **SETTINGS)
@given(warehouse_maps(), configs(), seeds)
def test_hypothesis_forks_identical(wmap, config, seed):
    """From a fork two decisions in and paused a step later (held, handling, mid-route AMRs)."""
    assume(fits(wmap, config))

    def forked():
        sim, std = Simulation(wmap, config, seed), ShortestTravelDistance()
        for _ in range(2):
            if sim.request is not None:
                sim.dispatch(std(sim.request))
        sim.advance(until=sim.time + 1)
        return sim.fork()

    with pytest.MonkeyPatch.context() as monkeypatch:
        try:
            forked()
        except ValueError:
            assume(False)
        assert run_std(forked, True, monkeypatch) == run_std(forked, False, monkeypatch)


def test_a_cold_cache_is_announced_before_compiling(monkeypatch, capsys):
    """The first use in a process says so in one line on stderr when numba's cache does not hold the kernel (a new
    install), and nothing otherwise."""
    from warehouse_marl.core import std_kernel

    get_scenario("S1A2").simulation(1).run_std()  # compiled or loaded: the cache holds it now
    assert std_kernel.cache_is_warm() in (True, None)
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
    for warm, warns in ((True, False), (None, False), (False, True)):
        monkeypatch.setattr(kernel_module, "_kernel", None)
        monkeypatch.setattr(std_kernel, "cache_is_warm", lambda warm=warm: warm)
        capsys.readouterr()
        assert kernel_module.compiled_kernel() is std_kernel
        err = capsys.readouterr().err
        assert err == (std_kernel.COMPILE_NOTICE + "\n" if warns else "")
        assert "\n" not in std_kernel.COMPILE_NOTICE
