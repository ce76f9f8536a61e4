"""The PettingZoo Parallel env (``warehouse_marl.envs.parallel``): the idle AMRs of a decision epoch act at once.

PettingZoo's own checks, STD through it equal to the core replication by replication, the clash rule, the "wait"
action and masks, flat infos, the observation formats, and returns equal to the AEC env's.
"""

from __future__ import annotations

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import warehouse_marl  # noqa: F401  registers the ids
from warehouse_marl import env as aec_env
from warehouse_marl import get_scenario, make_policy, parallel_env
from warehouse_marl.core.seeds import seeds_for

SCENARIOS = ("S1A2", "S2A3", "S2A4")


def std_actions(env) -> dict:
    """STD for every acting agent, each seeing the earlier agents' choices (the AEC env's order)."""
    actions = {a: env.wait_action for a in env.agents}
    request = env.sim.request
    taken: set[int] = set()
    for i in env._acting:
        ids = [t for t in request.tasks.ids.tolist() if t not in taken]
        dist = env.routes.distances(env.sim.tasks.pickup_cells[ids], int(request.cells[i]))
        task = ids[int(np.argmin(dist))]
        taken.add(task)
        actions[f"amr_{i}"] = task
    return actions


def play(env, choose, seed) -> tuple[dict, list]:
    """Run a replication; the return per agent and every step's infos."""
    _, infos = env.reset(seed=seed)
    returns = {a: 0.0 for a in env.agents}
    seen = [infos]
    while env.agents:
        _, rewards, _, _, infos = env.step(choose(env, infos))
        for agent, reward in rewards.items():
            returns[agent] += reward
        seen.append(infos)
    return returns, seen


def test_pettingzoo_parallel_api_and_seed_tests():
    parallel_api_test(parallel_env("S2A4"), num_cycles=1000)
    parallel_seed_test(lambda: parallel_env("S2A3"))
    made = pettingzoo.make("parallel", "warehouse_marl/Warehouse-S1A2-v0")
    assert isinstance(made, warehouse_marl.envs.WarehouseParallelEnv) and made.metadata["is_parallelizable"]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_std_through_the_parallel_env_equals_the_core(scenario):
    for seed in seeds_for(scenario, "dev", 5):
        env = parallel_env(scenario)
        play(env, lambda env, infos: std_actions(env), seed)
        metrics = env.final_metrics()
        expected = get_scenario(scenario).run(make_policy("std"), seed)
        assert {k: metrics[k] for k in expected.summary()} == expected.summary()
        assert metrics["fallbacks"] == 0 and metrics["delivered"] == 20


def test_every_agent_acts_at_t0_and_the_others_can_only_wait():
    env = parallel_env("S2A4")
    obs, infos = env.reset(seed=2)
    assert env.agents == env.possible_agents and all(infos[a]["acting"] == 1 for a in env.agents)
    for _ in range(30):
        if not env.agents:
            break
        for agent in env.agents:
            mask = obs[agent]["action_mask"]
            assert mask.shape == (env.max_tasks + 1,) and mask.any()  # never all zero
            assert "action_mask" not in infos[agent]  # the default obs_format has it in the observation only
            if infos[agent]["acting"]:
                assert not mask[env.wait_action]
                assert np.flatnonzero(mask).tolist() == np.flatnonzero(env.sim.assigned < 0).tolist()
            else:
                assert np.flatnonzero(mask).tolist() == [env.wait_action]
        obs, _, _, _, infos = env.step(std_actions(env))


def test_a_clash_goes_to_the_first_agent_and_the_later_one_gets_std_and_the_penalty():
    env = parallel_env("S2A4")
    env.reset(seed=2)
    first, second = env._acting[:2]
    actions = std_actions(env)
    clash, own = actions[f"amr_{first}"], actions[f"amr_{second}"]
    actions[f"amr_{second}"] = clash
    _, rewards, _, _, infos = env.step(actions)
    sim = env.sim  # a snapshot of the state after the step where the compiled path runs
    assert sim.assigned[clash] == first and sim.assigned[own] == second  # the later one got STD's choice
    assert infos[f"amr_{first}"]["invalid_action"] == 0 and infos[f"amr_{second}"]["invalid_action"] == 1
    assert infos[f"amr_{first}"]["clash"] == 0 and infos[f"amr_{second}"]["clash"] == 1
    shared = rewards[f"amr_{first}"]
    assert rewards[f"amr_{second}"] == pytest.approx(shared - env.invalid_action_penalty)
    assert env.final_metrics()["fallbacks"] == 1


@pytest.mark.parametrize("bad", ["wait", "missing", "masked", None])
def test_an_acting_agent_must_take_a_task(bad):
    env = parallel_env("S1A2")
    env.reset(seed=4)
    actions = std_actions(env)
    agent = f"amr_{env._acting[0]}"
    if bad == "wait":
        actions[agent] = env.wait_action
    elif bad == "missing":
        del actions[agent]
    elif bad == "masked":
        actions[agent] = env.max_tasks + 7
    else:
        actions[agent] = None
    _, _, _, _, infos = env.step(actions)
    assert infos[agent]["invalid_action"] == 1 and infos[agent]["clash"] == 0 and env.final_metrics()["fallbacks"] == 1
    with pytest.raises(ValueError, match="unknown agents"):
        env.step({"amr_9": 0})


def test_infos_are_flat_numbers_with_the_same_keys_and_the_metrics_at_the_end():
    env = parallel_env("S2A3")
    _, seen = play(env, lambda env, infos: std_actions(env), 1)
    keys = set(seen[0]["amr_0"])
    assert {"time", "acting", "invalid_action", "metrics_makespan", "metrics_mft"} <= keys
    assert "action_mask" not in keys  # in the observation (obs_format="box" puts it here)
    for infos in seen:
        for info in infos.values():
            assert set(info) == keys
            assert all(isinstance(v, (int, float, np.ndarray)) for v in info.values())
    assert all(info["metrics_makespan"] == -1.0 for info in seen[-2].values())
    final = env.final_metrics()
    assert all(info["metrics_makespan"] == final["makespan"] for info in seen[-1].values())
    assert not env.agents


@pytest.mark.parametrize("obs_format", ["dict", "box", "rllib"])
@pytest.mark.parametrize("obs_type", ["features", "image"])
def test_observations_are_in_their_spaces(obs_format, obs_type):
    env = parallel_env("S2A4", obs_type=obs_type, obs_format=obs_format)
    obs, _ = env.reset(seed=0)
    for agent, value in obs.items():
        assert env.observation_space(agent).contains(value)
    assert env.state().shape == env._features.highs().shape


@pytest.mark.parametrize("reward", ["flow_time", "makespan"])
def test_returns_equal_the_aec_envs_under_std(reward):
    env = parallel_env("S2A4", reward=reward)
    returns, _ = play(env, lambda env, infos: std_actions(env), 9)
    aec = aec_env("S2A4", reward=reward)
    aec.reset(seed=9)
    aec_returns = {a: 0.0 for a in aec.possible_agents}
    for agent in aec.agent_iter():
        obs, reward_now, terminated, truncated, _ = aec.last()
        aec_returns[agent] += reward_now
        request = aec.unwrapped.request
        aec.step(None if terminated or truncated else int(request.tasks.ids[np.argmin(request.distances_to_pickups())]))
    assert returns == pytest.approx(aec_returns, rel=1e-12)
