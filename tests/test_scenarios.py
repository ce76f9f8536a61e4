"""Scenario registry, golden STD numbers, determinism, and the numpy-only core."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from warehouse_marl.core import MapError, SimConfig, TrafficRules
from warehouse_marl.core.scenarios import Scenario, custom_scenario, get_scenario, scenario_ids
from warehouse_marl.policies import make_policy, policy_names

# STD on the first official seeds. These pin the v0 rules and maps: if a change moves them, the change needs a
# new scenario version (and these numbers regenerated), never a silent edit.
GOLDEN_STD = [
    ("S1A2-v0", 1205762772, {"traffic": 18, "distance": 1708, "makespan": 541, "mft": 280.9}),
    ("S1A2-v0", 1146966802, {"traffic": 16, "distance": 2041, "makespan": 661, "mft": 359.35}),
    ("S1A2-v0", 59562919, {"traffic": 20, "distance": 1769, "makespan": 559, "mft": 291.3}),
    ("S2A3-v0", 47041510, {"traffic": 10, "distance": 2333, "makespan": 447, "mft": 233.15}),
    ("S2A3-v0", 1723555123, {"traffic": 16, "distance": 2144, "makespan": 464, "mft": 240.8}),
    ("S2A3-v0", 1367744687, {"traffic": 18, "distance": 2111, "makespan": 448, "mft": 255.15}),
    ("S2A4-v0", 1995114422, {"traffic": 20, "distance": 2451, "makespan": 360, "mft": 193.55}),
    ("S2A4-v0", 497331500, {"traffic": 37, "distance": 2383, "makespan": 398, "mft": 230.75}),
    ("S2A4-v0", 1575621951, {"traffic": 17, "distance": 2135, "makespan": 319, "mft": 173.5}),
]


@pytest.mark.parametrize("scenario_id, seed, expected", GOLDEN_STD)
def test_golden_std_metrics(scenario_id, seed, expected):
    assert get_scenario(scenario_id).run(make_policy("std"), seed).summary() == pytest.approx(expected)


def test_registry():
    assert scenario_ids() == ["S1A2-v0", "S2A3-v0", "S2A4-v0"]
    assert get_scenario("s2a4") is get_scenario("S2A4-v0")
    assert get_scenario("S1A2").config.num_amrs == 2
    assert [get_scenario(n).config.num_amrs for n in ("S1A2", "S2A3", "S2A4")] == [2, 3, 4]
    with pytest.raises(KeyError, match="unknown scenario 'S9'.*S1A2-v0"):
        get_scenario("S9")
    with pytest.raises(dataclasses.FrozenInstanceError):
        get_scenario("S2A4").config = None
    with pytest.raises(ValueError, match="NAME-vN"):
        Scenario("S2A4", "S2.txt", None, SimConfig(num_amrs=1))
    assert {"std", "random"} <= set(policy_names())
    with pytest.raises(KeyError, match="unknown policy 'nope'; known: .*std"):
        make_policy("nope")


def test_changed_map_is_rejected(tmp_path):
    good = get_scenario("S2A4")
    path = tmp_path / "S2.txt"
    path.write_text(good.resolved_map_path().read_text().replace("D", ".", 1))
    forged = dataclasses.replace(good, id="S2A4-v99", map_path=str(path))
    with pytest.raises(MapError, match="does not match the scenario's"):
        forged.load_map()


def test_custom_scenario(tmp_path):
    path = tmp_path / "mine.txt"
    path.write_text("name: mine\nsource: test\nnotes: -\n\n#########\n#S.....D#\n#.......#\n#S.....D#\n#########\n")
    scenario = custom_scenario(path, num_amrs=3, num_tasks=6)
    assert scenario.id == "mineA3-v0" and scenario.config.num_tasks == 6
    metrics = scenario.run(make_policy("std"), seed=3)
    assert metrics.delivered == 6 and not metrics.truncated


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match=r"SimConfig.num_amrs must be an integer in \[1, 64\], got 0"):
        SimConfig(num_amrs=0)
    with pytest.raises(ValueError, match="TrafficRules.holders"):
        dataclasses.replace(get_scenario("S2A4").config.traffic, holders="some")


_INT_FIELDS = ("num_amrs", "num_tasks", "speed_cells", "load_steps", "unload_steps", "max_steps")


@pytest.mark.parametrize(
    ("cls", "kwargs", "message"),
    [
        # bool is an int to Python; True must not pass as one AMR, one step, or a probability of 1.
        *[(SimConfig, {"num_amrs": 2, name: True}, rf"SimConfig.{name} must be an integer in \[\d+, \d+\], got True")
          for name in _INT_FIELDS],
        (SimConfig, {"num_amrs": 2, "retrieval_prob": True}, r"SimConfig.retrieval_prob must be a number in \[0, 1\], "
         r"got True"),
        (SimConfig, {"num_amrs": 2, "retrieval_prob": "half"}, "SimConfig.retrieval_prob must be a number"),
        (TrafficRules, {"hold_steps": True}, r"TrafficRules.hold_steps must be an integer in \[0, 10000\], got True"),
        (TrafficRules, {"hold_steps": 2.5}, r"TrafficRules.hold_steps must be an integer in \[0, 10000\], got 2.5"),
        (TrafficRules, {"radius_ft": True}, r"TrafficRules.radius_ft must be a number in \(0, 100\], got True"),
        (TrafficRules, {"radius_ft": "4"}, r"TrafficRules.radius_ft must be a number in \(0, 100\], got '4'"),
        (TrafficRules, {"radius_ft": float("inf")}, "TrafficRules.radius_ft must be a number"),
    ],
)
def test_config_refuses_bools_and_non_numbers_naming_the_field(cls, kwargs, message):
    with pytest.raises(ValueError, match=message):
        cls(**kwargs)


def test_config_accepts_plain_and_numpy_numbers():
    assert TrafficRules(radius_ft=3, hold_steps=0).radius_ft == 3
    assert TrafficRules(radius_ft=np.float32(2.5)).radius_ft == 2.5
    assert SimConfig(num_amrs=1, retrieval_prob=np.float64(0.25)).retrieval_prob == 0.25


def test_same_seed_same_replication_and_common_random_numbers():
    scenario = get_scenario("S2A4")
    a = scenario.simulation(11)
    b = scenario.simulation(11)
    c = scenario.simulation(12)
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_array_equal(a.tasks.pickup_cells, b.tasks.pickup_cells)
    assert not np.array_equal(a.tasks.pickup_cells, c.tasks.pickup_cells)
    std = scenario.run(make_policy("std"), 11)
    assert std.summary() == scenario.run(make_policy("std"), 11).summary()
    rand = scenario.run(make_policy("random"), 11)
    assert rand.summary() == scenario.run(make_policy("random"), 11).summary()
    assert std.summary() != rand.summary()


def test_std_beats_random_on_makespan_dev_seeds():
    from warehouse_marl.core.seeds import seeds_for

    for name in ("S1A2", "S2A3", "S2A4"):
        scenario = get_scenario(name)
        seeds = seeds_for(scenario.id, "dev", 20)
        std = np.mean([scenario.run(make_policy("std"), s).makespan for s in seeds])
        rand = np.mean([scenario.run(make_policy("random"), s).makespan for s in seeds])
        assert std < rand, name


def test_core_imports_with_numpy_alone():
    code = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'pettingzoo', 'gymnasium', 'pygame', 'torch', 'stable_baselines3', 'tqdm'}:
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import warehouse_marl.core as core
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.policies import make_policy
print(get_scenario('S1A2').run(make_policy('std'), 1).delivered)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "20"


def test_run_resumes_a_paused_simulation():
    scenario = get_scenario("S2A4")
    whole = scenario.run(make_policy("std"), 5)
    sim = scenario.simulation(5)
    policy = make_policy("std")
    while sim.time < 40:
        if sim.request is not None:
            sim.dispatch(policy(sim.request), until=40)
        else:
            sim.advance(until=40)
    assert sim.request is None and not sim.done
    assert sim.run(policy).summary() == whole.summary()
