"""One replication interface, two engines; the import convention; bad input around them.

* ``Simulation.run``/``Scenario.run`` hand any Python policy to the compiled engine where it can run the map, to
  the Python reference elsewhere (one notice per map), with the same results either way;
* the state codes and contact modes of both engines come from one definition;
* ``import warehouse_marl`` registers the Gymnasium and PettingZoo ids, in either import order, while
  ``import warehouse_marl.core`` loads no gymnasium, pettingzoo, torch or matplotlib;
* TorchRL's documented path for an AEC env rolls out on the default env;
* ``WAREHOUSE_MARL_JIT`` other than 0/1 is a one-line error; a map file with a UTF-8 byte-order mark loads as
  the same file without it.
"""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

from tests.helpers import REPO_ROOT, TINY_ROWS, KernelSpy, map_text
from warehouse_marl.core import AmrState, Replication, Simulation, load_map, open_replication
from warehouse_marl.core import kernel as kernel_module
from warehouse_marl.core import replication as replication_module
from warehouse_marl.core.config import CONTACT_MODES
from warehouse_marl.core.replication import run_policy
from warehouse_marl.core.scenarios import custom_scenario, get_scenario
from warehouse_marl.core.streams import STREAMS
from warehouse_marl.policies import make_policy

numba = pytest.importorskip("numba", reason="the compiled engine needs numba")


def python(code: str, **env) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter, from a folder outside the checkout."""
    return subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, cwd="/",
                          env={**__import__("os").environ, **env}, timeout=300)


# --------------------------------------------------------------------------- the engines
def test_scenario_run_takes_the_compiled_engine_with_the_same_results(monkeypatch):
    """On the paper's maps ``run(policy)`` dispatches through the compiled engine (a spy counts its kernel runs:
    one per decision) and gives the Python engine's metrics, for a rule, a random and a look-ahead policy."""
    kernel = kernel_module.compiled_kernel()
    for sid, policy in (("S2A4", "std"), ("S1A2", "random"), ("S2A3", "rollout")):
        scenario = get_scenario(sid)
        results = []
        for jit in ("1", "0"):
            monkeypatch.setenv("WAREHOUSE_MARL_JIT", jit)
            spy = KernelSpy(kernel)
            monkeypatch.setattr(kernel_module, "_kernel", spy if jit == "1" else kernel)
            metrics = scenario.run(make_policy(policy), seed=3)
            results.append((metrics.summary(), metrics.delivery_times.tolist(), metrics.amr_hold_steps.tolist()))
            if jit == "1" and policy != "rollout":  # the rollout's own continuations run the kernel too
                assert spy.calls == scenario.config.num_tasks  # one run a decision: to the next request or the end
        assert results[0] == results[1]


def test_both_engines_are_replications():
    sim = get_scenario("S1A2").simulation(1)
    assert isinstance(sim, Replication)
    run = open_replication(get_scenario("S1A2").simulation(1))
    assert type(run).__name__ == "CompiledRun" and isinstance(run, Replication)
    assert run.policy_seed.entropy == sim.policy_seed.entropy and run.request.fork().time == 0


def test_one_definition_of_the_state_codes_and_contact_modes():
    from warehouse_marl.core import std_kernel

    codes = (std_kernel._IDLE, std_kernel._TO_PICKUP, std_kernel._LOADING, std_kernel._CARRYING,
             std_kernel._UNLOADING, std_kernel._PARKED, std_kernel._BROKEN)
    assert codes == tuple(int(s) for s in AmrState) == tuple(range(len(AmrState)))
    assert std_kernel.MODES is CONTACT_MODES
    assert kernel_module._MODE_CODES == {mode: code for code, mode in enumerate(CONTACT_MODES)}


def test_a_map_the_compiled_engine_cannot_take_runs_on_python_with_one_notice(tmp_path, monkeypatch):
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
    monkeypatch.setattr(replication_module, "_NOTICED", set())
    rows = ["###########", "#S..S..S#.#", "#.......#.#", "#.##..##..#", "#.......###", "#D......D##",
            "###########"]  # the floor right of the wall is a pocket with no shelf or dock
    path = tmp_path / "pocket.txt"
    path.write_text(map_text(*rows, name="pocket"))
    scenario = custom_scenario(path, 2, num_tasks=3)
    assert not scenario.simulation(0).route_table.connected
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ran = []
        for seed in range(6):
            try:
                ran.append(scenario.run(make_policy("std"), seed=seed).summary())
            except ValueError:  # a task in the pocket, unreachable: the Python engine's own error
                ran.append("unreachable")
    notices = [w for w in caught if "runs on the Python engine" in str(w.message)]
    assert len(notices) == 1 and "not one connected area" in str(notices[0].message)
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
    expected = []
    for seed in range(6):
        try:
            expected.append(scenario.run(make_policy("std"), seed=seed).summary())
        except ValueError:
            expected.append("unreachable")
    assert ran == expected and any(r != "unreachable" for r in ran)


def test_a_map_over_the_route_budget_runs_on_python(tmp_path, monkeypatch):
    path = tmp_path / "tiny.txt"
    path.write_text(map_text(*TINY_ROWS, name="budget"))
    from warehouse_marl.core import routing

    fields = routing.MIN_CACHED_FIELDS * load_map(path).num_cells * routing.FIELD_BYTES_PER_CELL
    monkeypatch.setenv("WAREHOUSE_MARL_ROUTE_MEMORY", str(fields))  # the least it takes: too little for dense
    monkeypatch.setattr(replication_module, "_NOTICED", set())
    scenario = custom_scenario(path, 2)
    sim = Simulation(load_map(path), scenario.config, 4)
    assert not sim.route_table.dense
    with pytest.warns(UserWarning, match="over the memory budget"):
        compiled_try = run_policy(sim, make_policy("std"))
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
    assert Simulation(load_map(path), scenario.config, 4).run(make_policy("std")).summary() == compiled_try.summary()


@pytest.mark.parametrize("value", ["yes", "2", "true "])
def test_a_bad_jit_switch_is_an_error_naming_it(value, monkeypatch):
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", value)
    with pytest.raises(ValueError, match=r"WAREHOUSE_MARL_JIT must be 0 .* or 1 .*, got"):
        get_scenario("S1A2").run(make_policy("std"), seed=1)
    out = subprocess.run([sys.executable, "-m", "warehouse_marl", "evaluate", "--scenario", "S1A2", "--policy", "std",
                          "--replications", "1", "--no-progress"], check=False, capture_output=True, text=True,
                         env={**__import__("os").environ, "WAREHOUSE_MARL_JIT": value}, timeout=300)
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.strip().splitlines() == [
        (f"warehouse-marl: error: WAREHOUSE_MARL_JIT must be 0 (the Python engine) or 1 (the compiled one), "
         f"got {value.strip()!r}")]


def test_a_map_with_a_byte_order_mark_loads_as_without(tmp_path):
    plain = (REPO_ROOT / "maps" / "S2.txt").read_bytes()
    path = tmp_path / "S2.txt"
    path.write_bytes(b"\xef\xbb\xbf" + plain)
    with_bom, without = load_map(path), load_map(REPO_ROOT / "maps" / "S2.txt")
    assert with_bom.sha256 == without.sha256 and with_bom.header == without.header
    assert np.array_equal(with_bom.kinds, without.kinds)
    scenario = custom_scenario(path, 3)
    assert scenario.run(make_policy("std"), seed=2).summary() == get_scenario("S2A3").run(make_policy("std"),
                                                                                           seed=2).summary()


# --------------------------------------------------------------------------- the import convention
@pytest.mark.parametrize("code", [
    'import gymnasium, warehouse_marl; env = gymnasium.make("warehouse_marl/Dispatch-S2A3-v0"); env.reset(seed=0)',
    'import warehouse_marl, gymnasium; env = gymnasium.make("warehouse_marl/Dispatch-S2A3-v0"); env.reset(seed=0)',
    ('import pettingzoo, warehouse_marl; env = pettingzoo.make("aec", "warehouse_marl/Warehouse-S2A4-v0"); '
     'env.reset(seed=0)'),
    ('import warehouse_marl; import pettingzoo; env = pettingzoo.make("parallel", "warehouse_marl/Warehouse-S1A2-v0"); '
     'env.reset(seed=0)'),
])
def test_the_two_line_client_of_each_registry(code):
    out = python(code + "; print(type(env.unwrapped).__name__)")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() in ("DispatchEnv", "WarehouseAecEnv", "WarehouseParallelEnv")


def test_importing_the_core_loads_no_env_library_torch_or_matplotlib():
    code = ("import sys, warehouse_marl.core; "
            "print(sorted(m for m in ('gymnasium', 'pettingzoo', 'torch', 'matplotlib', 'numba') if m in sys.modules))")
    out = python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_torchrl_rolls_out_the_default_aec_env():
    """TorchRL's documented path for an AEC env: ``PettingZooWrapper(env=..., use_mask=True)`` on the default
    ``obs_format``: its specs match what the env returns (no info key it does not know), so a rollout runs."""
    pytest.importorskip("torchrl")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import warehouse_marl

    env = PettingZooWrapper(env=warehouse_marl.env(scenario="S1A2"), use_mask=True, seed=0)
    rollout = env.rollout(30, break_when_any_done=False)
    assert rollout.batch_size[0] == 30


@pytest.mark.parametrize("seed", [0, 1, 1205762772, 2**31 + 5, 2**62 + 3])
def test_the_streams_are_spawns_children(seed):
    """``replication_streams`` makes each child directly; it must be ``SeedSequence(seed).spawn(3)``'s, draw for draw."""
    from warehouse_marl.core.streams import replication_streams

    for ours, spawned in zip(replication_streams(seed), np.random.SeedSequence(seed).spawn(len(STREAMS)), strict=True):
        assert (ours.entropy, ours.spawn_key) == (spawned.entropy, spawned.spawn_key)
        assert np.array_equal(ours.generate_state(16), spawned.generate_state(16))
