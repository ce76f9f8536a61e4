"""Everything the package registers, one by one: scenarios, Gymnasium ids, PettingZoo AEC ids, policies.

Each registered thing is made, reset with a seed and stepped a few times; the
observations must lie in their spaces, and an env (or a simulation) pickled
mid-episode must carry on exactly as the original does. A new registration is
covered here without writing a test for it. The ids are collected when this
module is imported, before any test registers temporary ones.
"""

from __future__ import annotations

import dataclasses
import pickle

import gymnasium as gym
import numpy as np
import pettingzoo
import pytest

import warehouse_marl  # noqa: F401  registers the Gymnasium and PettingZoo ids
from warehouse_marl import get_scenario, make_policy, policy_names, scenario_ids
from warehouse_marl.core.scenarios import example_scenario_ids
from warehouse_marl.envs.registration import ENV_NAMESPACE, aec_env_id, dispatch_env_ids

SCENARIO_IDS = scenario_ids() + example_scenario_ids()  # W500A50 too: a few dispatches cost a fraction of a second
GYM_IDS = sorted(k for k in gym.registry if k.startswith(f"{ENV_NAMESPACE}/"))
AEC_IDS = sorted(k for k in pettingzoo.aec_registry if k.startswith(f"{ENV_NAMESPACE}/"))
POLICIES = policy_names()
STEPS = 6  # decisions or env steps per check


def test_every_scenario_has_its_envs_registered():
    """The AEC env of every benchmark scenario and each documented dispatch id, nothing unaccounted for."""
    assert SCENARIO_IDS and POLICIES
    assert AEC_IDS == sorted(aec_env_id(s) for s in scenario_ids())
    assert GYM_IDS == sorted(dispatch_env_ids())
    assert set(dispatch_env_ids().values()) <= set(SCENARIO_IDS)


def next_requests(sim, count: int) -> list[tuple]:
    """Dispatch ``count`` requests by STD; each request's time, AMR, positions and open task ids."""
    seen = []
    for _ in range(count):
        request = sim.request
        if request is None:
            break
        seen.append((request.time, request.amr, request.positions.tolist(), request.tasks.ids.tolist()))
        sim.dispatch(sim.std_choice())
    return seen


@pytest.mark.parametrize("scenario_id", SCENARIO_IDS)
def test_scenario_runs_and_its_simulation_pickles(scenario_id):
    scenario = get_scenario(scenario_id)
    wmap = scenario.load_map()  # checks the map file against the scenario's sha256
    sim = scenario.simulation(seed=3)
    first = next_requests(sim, STEPS)
    assert len(first) == STEPS
    times = [t for t, *_ in first]
    assert times == sorted(times) and times[-1] <= scenario.config.max_steps
    for _, amr, positions, open_tasks in first:
        assert 0 <= amr < scenario.config.num_amrs and open_tasks
        assert len(positions) == scenario.config.num_amrs
        assert all(wmap.passable[wmap.cell(r, c)] for r, c in positions)
    assert next_requests(scenario.simulation(seed=3), STEPS) == first  # a pure function of the seed
    clone = pickle.loads(pickle.dumps(sim))
    assert next_requests(clone, STEPS) == next_requests(sim, STEPS)


def play_gym(env, actions) -> list:
    """Step ``env`` through ``actions`` (a reset after each ending), checking the spaces; what it returned."""
    out = []
    for action in actions:
        assert env.action_space.contains(action)
        obs, reward, terminated, truncated, _ = env.step(action)
        assert env.observation_space.contains(obs)
        assert isinstance(reward, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
        out.append((obs, reward, terminated, truncated))
        if terminated or truncated:
            obs, _ = env.reset()
            assert env.observation_space.contains(obs)
            out.append((obs,))
    return out


def gym_env_mid_episode(gym_id: str):
    """The env made from ``gym_id``, reset with a seed and stepped ``STEPS`` times; and ``STEPS`` more actions."""
    env = gym.make(gym_id)
    obs, _ = env.reset(seed=5)
    assert env.observation_space.contains(obs)
    env.action_space.seed(5)
    actions = [int(env.action_space.sample()) for _ in range(2 * STEPS)]
    play_gym(env, actions[:STEPS])
    return env, actions[STEPS:]


@pytest.mark.parametrize("gym_id", GYM_IDS)
def test_gymnasium_env_steps_in_its_spaces_and_pickles(gym_id):
    env, more = gym_env_mid_episode(gym_id)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.spec.id == gym_id and clone.observation_space == env.observation_space
    play_gym(clone, more)
    play_gym(env, more)


# The frame encoder draws through flat views of its frame ring; a pickle must rebuild them onto the copy's ring.
@pytest.mark.parametrize("gym_id", GYM_IDS)
def test_gymnasium_env_pickled_mid_episode_carries_on_identically(gym_id):
    env, more = gym_env_mid_episode(gym_id)
    clone = pickle.loads(pickle.dumps(env))
    ours, theirs = play_gym(env, more), play_gym(clone, more)
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        assert np.array_equal(a[0], b[0]) and a[1:] == b[1:]


@pytest.mark.parametrize("aec_id", AEC_IDS)
def test_pettingzoo_aec_env_steps_in_its_spaces_and_pickles(aec_id):
    env = pettingzoo.make("aec", aec_id)
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    choices = rng.random(2 * STEPS)  # one draw per step, so the env and its clone pick alike

    def play(env, draws) -> list:
        out = []
        for draw in draws:
            agent = env.agent_selection
            obs, reward, terminated, truncated, _ = env.last()
            assert env.observation_space(agent).contains(obs)
            if terminated or truncated:
                action = None
            else:
                valid = np.flatnonzero(obs["action_mask"])
                action = int(valid[int(draw * len(valid))])
                assert env.action_space(agent).contains(action)
            out.append((agent, obs["observation"].tolist(), obs["action_mask"].tolist(), float(reward), action))
            env.step(action)
        return out

    play(env, choices[:STEPS])
    clone = pickle.loads(pickle.dumps(env))
    assert play(env, choices[STEPS:]) == play(clone, choices[STEPS:])
    env.close()
    clone.close()


@pytest.mark.parametrize("name", POLICIES)
def test_policy_runs_a_short_replication_the_same_way_twice(name):
    """One S1A2 replication capped at 200 steps, twice from fresh instances: identical metrics."""
    if name.startswith("paper-dqn") or name in ("distilled", "ippo", "mappo"):
        pytest.importorskip("torch")
    base = get_scenario("S1A2")
    scenario = dataclasses.replace(base, config=dataclasses.replace(base.config, max_steps=200))
    policies = [make_policy(name), make_policy(name)]
    first, second = (scenario.run(policy, seed=2) for policy in policies)
    assert first.truncated or first.delivered == scenario.config.num_tasks
    assert 0 <= first.delivered <= scenario.config.num_tasks and first.makespan <= 200
    if any(getattr(policy, "unproven", 0) for policy in policies):  # plan: a solve cut by its wall-clock limit
        pytest.skip(f"{name}: a solve hit its time limit (a loaded machine); its plan then depends on the clock")
    assert (first.makespan, first.distance, first.traffic, first.delivered) == (
        second.makespan, second.distance, second.traffic, second.delivered)
    assert first.delivery_times.tolist() == second.delivery_times.tolist()
    assert first.amr_distance.tolist() == second.amr_distance.tolist()
