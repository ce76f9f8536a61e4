"""The PettingZoo AEC env: API conformance, determinism, exact agreement with the core, rewards, invalid actions.

Every registered scenario and both observation types. The fast observation builders are checked against
plain per-cell / per-task reference builders written from the documented layout (``tests/reference/``).
"""

import importlib.util
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pettingzoo
import pytest

with warnings.catch_warnings():  # pettingzoo.test imports a classic env through its deprecated creation API
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import api_test, seed_test

from tests.reference.aec_observations import reference_features, reference_image
from warehouse_marl.core import scenarios as scenarios_module
from warehouse_marl.core.scenarios import custom_scenario, get_scenario, scenario_ids
from warehouse_marl.core.seeds import TRAINING_SEED_BASE, seeds_for
from warehouse_marl.envs import aec
from warehouse_marl.envs.aec import (
    AMR_FEATURES,
    GLOBAL_FEATURES,
    IMAGE_CHANNELS,
    TASK_FEATURES,
    WarehouseAecEnv,
    raw_env,
)
from warehouse_marl.envs.registration import aec_env_id, register_envs
from warehouse_marl.policies import make_policy

# api_test's advice for envs without action masks; a Dict of observation and action_mask is PettingZoo's own pattern.
pytestmark = [
    pytest.mark.filterwarnings("ignore:Observation is not a NumPy array"),
    pytest.mark.filterwarnings("ignore:Observation space for each agent probably should be"),
]

SCENARIOS = scenario_ids()
OBS_TYPES = ("features", "image")
ROOT = Path(__file__).resolve().parent.parent

SMALL_MAP = "name: tiny\nsource: test\nnotes: -\n\n##########\n#S......D#\n#.##.##..#\n#S......D#\n##########\n"


def play(env, choose, seed=None):
    """Run one episode from ``reset(seed)``; ``choose(env, agent, obs) -> action`` for live agents.

    Returns ``(returns, decisions, final_infos)``: each agent's summed reward, the ``(agent, time, action)``
    of every live step, and the infos seen by each agent at its dead step.
    """
    env.reset(seed=seed)
    returns = {a: 0.0 for a in env.possible_agents}
    decisions, final = [], {}
    for agent in env.agent_iter():
        obs, reward, terminated, truncated, info = env.last()
        returns[agent] += reward
        if terminated or truncated:
            final[agent] = info
            env.step(None)
            continue
        action = choose(env, agent, obs)
        decisions.append((agent, info["time"], action))
        env.step(action)
    return returns, decisions, final


def random_valid(rng):
    return lambda env, agent, obs: int(rng.choice(np.flatnonzero(obs["action_mask"])))


def std_choice(env, agent, obs):
    return make_policy("std")(env.unwrapped.request)


def flow_cost(delivery_times, t):
    """Flow time accrued in [0, t]: the sum over tasks of min(delivery, t), undelivered tasks counting t."""
    d = np.asarray(delivery_times, dtype=np.int64)
    return int(np.where(d >= 0, np.minimum(d, t), t).sum())


# --------------------------------------------------------------------------- registry and construction
def test_registry_has_every_scenario():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "Overriding environment" warning: registering again is a no-op
        ids = [i for i in register_envs() if "/Warehouse-" in i]
    assert ids == [aec_env_id(s) for s in SCENARIOS]
    assert ids == ["warehouse_marl/Warehouse-S1A2-v0", "warehouse_marl/Warehouse-S2A3-v0",
                   "warehouse_marl/Warehouse-S2A4-v0"]
    for sid, eid in zip(SCENARIOS, ids):
        env = pettingzoo.make("aec", eid)
        assert isinstance(env.unwrapped, WarehouseAecEnv)
        assert env.unwrapped.scenario.id == sid
        assert env.possible_agents == [f"amr_{i}" for i in range(get_scenario(sid).config.num_amrs)]
    made = pettingzoo.make("aec", "warehouse_marl/Warehouse-S1A2", obs_type="image")  # latest version, kwargs pass
    assert made.unwrapped.obs_type == "image" and made.unwrapped.scenario.id == "S1A2-v0"
    assert aec.TRAINING_SEED_BASE == TRAINING_SEED_BASE


def test_registering_again_picks_up_new_scenarios(tmp_path, monkeypatch):
    path = tmp_path / "tiny.txt"
    path.write_text(SMALL_MAP)
    scenario = custom_scenario(path, 2, scenario_id="TinyA2-v3")
    monkeypatch.setitem(scenarios_module._SCENARIOS, scenario.id, scenario)
    eid = "warehouse_marl/Warehouse-TinyA2-v3"
    try:
        assert eid in register_envs()
        env = pettingzoo.make("aec", eid)
        assert env.unwrapped.scenario is scenario and env.possible_agents == ["amr_0", "amr_1"]
    finally:
        pettingzoo.aec_registry.pop(eid, None)


def test_default_scenario_and_spaces():
    env = aec.env()
    assert env.unwrapped.scenario.id == "S2A4-v0"
    space = env.observation_space("amr_0")
    n, m = 4, 20
    assert space["observation"].shape == (len(GLOBAL_FEATURES) + n * len(AMR_FEATURES) + m * len(TASK_FEATURES),)
    assert space["action_mask"].dtype == np.int8 and env.action_space("amr_3").n == m
    assert env.observation_space("amr_1") is env.observation_space("amr_1")
    assert env.observation_space("amr_1") is not env.observation_space("amr_0")  # seeded separately
    assert len(env.unwrapped.feature_names()) == space["observation"].shape[0]
    image = aec.env("S1A2", obs_type="image").observation_space("amr_0")["observation"]
    assert image.shape == (len(IMAGE_CHANNELS), 110, 110) and image.dtype == np.uint8
    wide = aec.env("S1A2", max_tasks=25)
    wide.reset(seed=1)
    obs = wide.observe("amr_0")
    assert obs["action_mask"].tolist() == [1] * 20 + [0] * 5
    assert not obs["observation"][-5 * len(TASK_FEATURES) :].any()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"obs_type": "pixels"}, r"obs_type must be one of \('features', 'image'\), got 'pixels'"),
        ({"reward": "speed"}, r"reward must be one of \('flow_time', 'makespan'\), got 'speed'"),
        ({"render_mode": "video"}, r"render_mode must be None or one of \('rgb_array', 'human'\)"),
        ({"max_tasks": 5}, r"max_tasks must be an integer >= the scenario's num_tasks \(20\), got 5"),
        ({"max_steps": 0}, r"max_steps must be a positive integer or None, got 0"),
        ({"reward_scale": -1.0}, r"reward_scale must be a positive finite number or None, got -1.0"),
        ({"invalid_action_penalty": math.nan}, r"invalid_action_penalty must be a finite number >= 0"),
        ({"num_amrs": 3}, r"num_amrs is only used with map_path"),
        ({"scenario": 7}, r"scenario must be a scenario id or name, or a Scenario, got 7"),
    ],
)
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        raw_env(**kwargs)


def test_unknown_scenario_lists_the_registered_ones():
    with pytest.raises(KeyError, match="unknown scenario 'S9'.*S1A2-v0"):
        aec.env("S9")


def test_calls_out_of_order_get_clear_errors():
    env = aec.env("S1A2")
    with pytest.raises(AssertionError, match=r"reset\(\) needs to be called before step"):
        env.step(0)
    with pytest.raises(AttributeError, match="agent_selection cannot be accessed before reset"):
        env.agent_selection
    env.reset(seed=3)
    with pytest.raises(ValueError, match="unknown agent 'amr_9'"):
        env.observe("amr_9")
    with pytest.raises(ValueError, match="seed must be an integer >= 0 or None, got -1"):
        env.reset(seed=-1)
    env.reset(seed=3)
    while not env.terminations[env.agent_selection]:
        env.step(std_choice(env, env.agent_selection, None))
    with pytest.raises(ValueError, match="when an agent is dead, the only valid action is None"):
        env.step(0)


# --------------------------------------------------------------------------- PettingZoo's own tests
@pytest.mark.parametrize("obs_type", OBS_TYPES)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_api_test(scenario, obs_type):
    api_test(aec.env(scenario, obs_type=obs_type), num_cycles=1000)


@pytest.mark.parametrize("obs_type", OBS_TYPES)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_pettingzoo_seed_test(scenario, obs_type):
    seed_test(lambda: aec.env(scenario, obs_type=obs_type), num_cycles=500)


# --------------------------------------------------------------------------- determinism
def _trace(env, rng, seed, episodes=2):
    """Everything observable over ``episodes`` episodes (the first reset seeded, the rest not)."""
    out = []
    for k in range(episodes):
        env.reset(seed=seed if k == 0 else None)
        out.append(("seed", env.unwrapped.replication_seed))
        for agent in env.agent_iter():
            obs, reward, terminated, truncated, info = env.last()
            out.append((agent, obs["observation"].copy(), obs["action_mask"].copy(), reward, terminated, truncated,
                         dict(info), dict(env.rewards)))
            if terminated or truncated:
                env.step(None)
            else:
                env.step(int(rng.choice(np.flatnonzero(obs["action_mask"]))))
    return out


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert len(x) == len(y)
        for u, v in zip(x, y):
            if isinstance(u, np.ndarray):
                assert u.dtype == v.dtype and np.array_equal(u, v)
            elif isinstance(u, dict):  # infos: the action mask is an array
                assert set(u) == set(v)
                for key in u:
                    assert np.array_equal(u[key], v[key]) if isinstance(u[key], np.ndarray) else u[key] == v[key]
            else:
                assert u == v


@pytest.mark.parametrize("obs_type", OBS_TYPES)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_multi_step_determinism(scenario, obs_type):
    one = _trace(aec.env(scenario, obs_type=obs_type), np.random.default_rng(5), seed=123)
    two = _trace(aec.env(scenario, obs_type=obs_type), np.random.default_rng(5), seed=123)
    _same(one, two)
    seeds = [step[1] for step in one if step[0] == "seed"]
    assert seeds[0] == 123 and seeds[1] >= TRAINING_SEED_BASE  # unseeded resets draw training seeds
    # The same env object, reset with the same seed after other episodes, replays the first episode exactly.
    env = aec.env(scenario, obs_type=obs_type)
    _trace(env, np.random.default_rng(99), seed=7, episodes=1)
    again = _trace(env, np.random.default_rng(5), seed=123, episodes=1)
    _same(again, one[: len(again)])
    other = _trace(aec.env(scenario, obs_type=obs_type), np.random.default_rng(5), seed=124, episodes=1)
    assert not np.array_equal(other[1][1], one[1][1])  # a different seed is a different replication


# --------------------------------------------------------------------------- thin layer: STD equals the core
@pytest.mark.parametrize("obs_type", OBS_TYPES)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_std_through_env_equals_core(scenario, obs_type):
    env = aec.env(scenario, obs_type=obs_type)
    sc = get_scenario(scenario)
    for seed in seeds_for(scenario, "dev", 5):
        _, decisions, final = play(env, std_choice, seed)
        core = sc.simulation(seed)
        metrics = core.run(make_policy("std"))
        assert len(decisions) == sc.config.num_tasks
        for info in final.values():
            expected = {**metrics.summary(), "contacts": metrics.contacts, "delivered": metrics.delivered,
                        "truncated": False, "fallbacks": 0}
            assert {k: info[f"metrics_{k}"] for k in expected} == {k: float(v) for k, v in expected.items()}
        np.testing.assert_array_equal(env.unwrapped.sim.delivery_time, metrics.delivery_times)
        np.testing.assert_array_equal(env.unwrapped.sim.amr_distance, metrics.amr_distance)
        assert env.unwrapped.sim.events == core.events


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_std_is_recoverable_from_the_features(scenario):
    """The features carry the grid distances: argmin over valid slots of distance_to_pickup is STD's choice."""
    env = aec.env(scenario)
    col = TASK_FEATURES.index("distance_to_pickup")
    start = len(GLOBAL_FEATURES) + env.unwrapped.num_amrs * len(AMR_FEATURES)

    def from_features(env, agent, obs):
        dist = obs["observation"][start:].reshape(-1, len(TASK_FEATURES))[:, col]
        choice = int(np.argmin(np.where(obs["action_mask"] == 1, dist, np.inf)))
        assert choice == std_choice(env, agent, obs)
        return choice

    for seed in seeds_for(scenario, "dev", 2):
        play(env, from_features, seed)
        assert env.unwrapped.final_metrics()["fallbacks"] == 0


# --------------------------------------------------------------------------- observations vs references
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_observations_match_references(scenario):
    features, image = aec.env(scenario), aec.env(scenario, obs_type="image")
    rng = np.random.default_rng(11)
    checked = 0
    for seed in (1, 2):
        features.reset(seed=seed)
        image.reset(seed=seed)
        for agent in features.agent_iter():
            # Every agent's view, not just the selected one's, at every decision and at the end.
            for other in features.agents:
                j = features.unwrapped._index[other]
                np.testing.assert_allclose(features.observe(other)["observation"], reference_features(features, j),
                                           rtol=1e-6, atol=1e-7)
                if checked % 7 == 0:  # the per-cell reference is slow: sample it
                    np.testing.assert_array_equal(image.observe(other)["observation"], reference_image(image, j))
                checked += 1
            obs, _, terminated, truncated, _ = features.last()
            assert features.observation_space(agent).contains(obs)
            action = None if terminated or truncated else int(rng.choice(np.flatnonzero(obs["action_mask"])))
            features.step(action)
            image.step(action)
    assert checked > 40


def test_mask_marks_exactly_the_unassigned_tasks():
    env = aec.env("S2A4")
    env.reset(seed=4)
    for agent in env.agent_iter():
        obs, _, terminated, truncated, _ = env.last()
        if terminated or truncated:
            assert not obs["action_mask"].any()
            env.step(None)
            continue
        request = env.unwrapped.request
        assert np.flatnonzero(obs["action_mask"]).tolist() == request.tasks.ids.tolist()
        assert agent == f"amr_{request.amr}"
        env.step(int(request.tasks.ids[-1]))


# --------------------------------------------------------------------------- rewards and infos
@pytest.mark.parametrize("reward", ["flow_time", "makespan"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_return_is_minus_scaled_cost(scenario, reward):
    env = aec.env(scenario, reward=reward)
    scale = env.unwrapped.reward_scale
    assert scale == (0.01 / 20 if reward == "flow_time" else 0.01)
    for seed in (3, 4):
        returns, _, final = play(env, random_valid(np.random.default_rng(seed)), seed)
        metrics = env.unwrapped.sim.metrics()
        cost = metrics.delivery_times.sum() if reward == "flow_time" else metrics.makespan
        assert metrics.delivered == 20 and set(final) == set(env.possible_agents)
        for agent, value in returns.items():
            assert value == pytest.approx(-scale * cost, rel=1e-12), agent
        if reward == "flow_time":
            assert returns["amr_0"] == pytest.approx(-metrics.mft / 100, rel=1e-12)


def test_custom_reward_scale():
    env = aec.env("S1A2", reward_scale=1.0)
    returns, _, _ = play(env, std_choice, 1)
    assert returns["amr_1"] == pytest.approx(-float(env.unwrapped.sim.delivery_time.sum()), rel=1e-12)


def test_each_reward_is_the_cost_since_that_amrs_last_decision():
    """Semi-MDP bookkeeping: an AMR's reward at a turn covers its own last decision to now, and so does elapsed;
    AMRs that parked early still get the cost up to the end of the replication."""
    env = aec.env("S2A4")
    env.reset(seed=21)
    last_decision = {a: 0 for a in env.possible_agents}
    seen = []
    for agent in env.agent_iter():
        obs, reward, terminated, truncated, info = env.last()
        seen.append((agent, info["time"], reward, last_decision[agent]))
        assert info["elapsed"] == info["time"] - last_decision[agent]
        if terminated or truncated:
            env.step(None)
            continue
        last_decision[agent] = info["time"]
        env.step(std_choice(env, agent, obs))
    metrics = env.unwrapped.sim.metrics()
    scale = env.unwrapped.reward_scale
    for agent, now, reward, since in seen:
        expected = -scale * (flow_cost(metrics.delivery_times, now) - flow_cost(metrics.delivery_times, since))
        assert reward == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert (metrics.amr_idle_steps > 0).any()  # some AMRs parked before the end...
    finals = [(agent, reward) for agent, now, reward, since in seen if now == metrics.makespan]
    assert {agent for agent, _ in finals} == set(env.possible_agents)  # ...and every AMR got a final reward
    assert all(reward < 0 for _, reward in finals)


def test_truncation_is_not_termination():
    env = aec.env("S2A4", max_steps=60)
    assert env.unwrapped.scenario.config.max_steps == 60
    returns, decisions, final = play(env, random_valid(np.random.default_rng(0)), 8)
    metrics = env.unwrapped.sim.metrics()
    assert metrics.truncated and metrics.delivered < 20 and len(decisions) < 20  # tasks were left unassigned
    assert set(final) == set(env.possible_agents)
    assert all(info["metrics_truncated"] == 1.0 for info in final.values())
    assert all(info["time"] == 60 for info in final.values())
    scale = env.unwrapped.reward_scale
    for value in returns.values():
        assert value == pytest.approx(-scale * flow_cost(metrics.delivery_times, 60), rel=1e-12)
    env.reset(seed=8)
    for agent in env.agent_iter():
        _, _, terminated, truncated, _ = env.last()
        assert not terminated
        env.step(None if truncated else std_choice(env, agent, None))


# --------------------------------------------------------------------------- invalid actions
INVALID = [
    pytest.param("masked", id="masked-slot"),
    pytest.param(20, id="slot-past-num-tasks"),
    pytest.param(10_000, id="slot-far-out-of-range"),
    pytest.param(-1, id="negative-slot"),
    pytest.param(None, id="None"),
    pytest.param(2.0, id="float"),
    pytest.param(True, id="bool"),
    pytest.param("3", id="string"),
    pytest.param(np.array([1, 2]), id="two-element-array"),
]


@pytest.mark.parametrize("bad", INVALID)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_invalid_action_applies_std_and_costs_the_penalty(scenario, bad):
    bad_env, good_env = aec.env(scenario, max_tasks=21), aec.env(scenario, max_tasks=21)
    penalty = bad_env.unwrapped.invalid_action_penalty
    assert penalty == 1.0
    rng = np.random.default_rng(2)
    bad_env.reset(seed=6)
    good_env.reset(seed=6)
    step = 0
    offender = None
    for agent in bad_env.agent_iter():
        assert good_env.agent_selection == agent
        obs, reward, terminated, truncated, info = bad_env.last()
        _, good_reward, *_ = good_env.last()
        expected = good_reward - (penalty if agent == offender and info["decisions"] == offended_at + 1 else 0.0)
        assert reward == pytest.approx(expected, rel=1e-12, abs=1e-12)
        if terminated or truncated:
            bad_env.step(None)
            good_env.step(None)
            continue
        if step == 3:
            std = std_choice(bad_env, agent, obs)
            masked = int(np.flatnonzero(obs["action_mask"] == 0)[0])  # an assigned task
            action = masked if isinstance(bad, str) and bad == "masked" else bad
            offender, offended_at = agent, info["decisions"]
            bad_env.step(action)
            good_env.step(std)
            assert bad_env.infos[agent]["invalid_action"] and not good_env.infos[agent]["invalid_action"]
            assert bad_env.infos[agent]["task"] == std
            assert bad_env.unwrapped.sim.assigned[std] == int(agent.split("_")[1])
        else:
            action = int(rng.choice(np.flatnonzero(obs["action_mask"])))
            bad_env.step(action)
            good_env.step(action)
            assert not bad_env.infos[agent]["invalid_action"]
        step += 1
    bad_sim, good_sim = bad_env.unwrapped.sim, good_env.unwrapped.sim
    np.testing.assert_array_equal(bad_sim.delivery_time, good_sim.delivery_time)
    assert bad_sim.events == good_sim.events
    assert bad_env.unwrapped.final_metrics() == {**good_env.unwrapped.final_metrics(), "fallbacks": 1}


def test_integer_like_actions_are_valid():
    env = aec.env("S1A2")
    env.reset(seed=2)
    for action in (np.int32(4), np.array(5), np.array([6], dtype=np.int64), 7):
        agent = env.agent_selection
        env.step(action)
        if agent in env.infos:
            assert not env.infos[agent]["invalid_action"]
        assert env.unwrapped.sim.assigned[int(np.asarray(action).reshape(()))] >= 0


# --------------------------------------------------------------------------- custom scenarios, rendering
@pytest.mark.parametrize("obs_type", OBS_TYPES)
def test_custom_map_through_the_same_constructor(tmp_path, obs_type):
    path = tmp_path / "tiny.txt"
    path.write_text(SMALL_MAP)
    env = aec.env(map_path=path, num_amrs=2, obs_type=obs_type)
    assert env.unwrapped.scenario.id == "tinyA2-v0"
    if obs_type == "image":
        assert env.observation_space("amr_0")["observation"].shape == (len(IMAGE_CHANNELS), 5, 10)
    api_test(env, num_cycles=200)
    scenario = custom_scenario(path, 2)
    same = aec.env(scenario, obs_type=obs_type)
    _, _, final = play(same, std_choice, 5)
    assert final["amr_0"]["metrics_makespan"] == scenario.run(make_policy("std"), 5).makespan
    with pytest.raises(ValueError, match="either scenario or map_path"):
        aec.env("S1A2", map_path=path, num_amrs=2)
    with pytest.raises(ValueError, match="num_amrs must be an integer fleet size"):
        aec.env(map_path=path)


def test_render_rgb_array():
    env = aec.env("S1A2", render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] >= 110 and frame.shape[1] >= 110
    for _ in range(4):
        env.step(std_choice(env, env.agent_selection, None))
    assert env.unwrapped.sim.time > 0 and not np.array_equal(env.render(), frame)


def test_render_without_mode_returns_none():
    env = aec.env("S1A2")
    env.reset(seed=1)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


# --------------------------------------------------------------------------- the training example
def _load_example():
    spec = importlib.util.spec_from_file_location("train_maskable_ppo", ROOT / "examples" / "train_maskable_ppo.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["train_maskable_ppo"] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("transitions, policy", [("amr", "slots"), ("fleet", "mlp")])
def test_train_maskable_ppo_smoke(capsys, transitions, policy):
    pytest.importorskip("sb3_contrib")
    module = _load_example()
    out = module.main(
        ["--scenario", "S1A2", "--timesteps", "192", "--n-steps", "64", "--batch-size", "32", "--n-epochs", "2",
         "--eval-seeds", "2", "--seed", "0", "--transitions", transitions, "--policy", policy]
    )
    text = capsys.readouterr().out
    assert "Makespan (time steps)" in text and "std - ppo" in text
    (entry,) = out["results"]
    assert entry["seed_set"] == "dev" and entry["replications"] == 2
    assert out["timesteps"] >= 192
    ppo, std = entry["policies"]["ppo"], entry["policies"]["std"]
    for row in ppo["per_replication"]:
        assert row["delivered"] == 20 and not row["truncated"] and row["fallbacks"] == 0
    expected = [get_scenario("S1A2").run(make_policy("std"), s).summary() for s in seeds_for("S1A2", "dev", 2)]
    assert [{k: r[k] for k in ("traffic", "distance", "makespan", "mft")} for r in std["per_replication"]] == expected
    if transitions == "amr":
        # The last rollout holds whole AMR trajectories, one per episode start: the two AMRs of a replication
        # take 20 decisions between them and, the reward being cooperative, have the same return.
        buffer = out["model"].rollout_buffer
        rewards, starts = buffer.rewards[:, 0], np.flatnonzero(buffer.episode_starts[:, 0])
        segments = [rewards[a:b] for a, b in zip(starts, list(starts[1:]) + [len(rewards)])]
        complete = segments[:-1]  # the last one may be cut by the end of the buffer
        assert starts[0] == 0 and len(complete) >= 4
        for first, second in zip(complete[0::2], complete[1::2]):
            assert len(first) + len(second) == 20
            assert first.sum() == pytest.approx(second.sum(), rel=1e-5)
            assert -4.5 < first.sum() < -2.0  # -MFT / 100 on S1A2


def test_others_see_an_all_zero_mask_and_infos_are_flat_numbers_from_the_reset():
    env = aec.env("S2A3")
    env.reset(seed=3)
    keys = None
    for agent in env.agent_iter():
        obs, _, terminated, truncated, info = env.last()
        for other in env.agents:
            mask = env.observe(other)["action_mask"]
            if other == agent and not (terminated or truncated):
                assert mask.any()
            else:
                assert not mask.any()
            assert "action_mask" not in env.infos[other]  # in the observation only (obs_format="dict")
        for value in info.values():
            assert isinstance(value, (int, float, np.integer, np.floating)) or (
                isinstance(value, np.ndarray) and value.dtype.kind in "iuf"
            )
        keys = keys or set(info)
        assert set(info) == keys  # no key appears only at the end
        done = terminated or truncated
        assert (info["metrics_makespan"] == -1.0) != done
        env.step(None if done else int(np.flatnonzero(obs["action_mask"])[0]))


@pytest.mark.parametrize("obs_format", ["box", "rllib"])
def test_obs_formats_for_box_only_wrappers_and_rllib(obs_format):
    env = aec.env("S2A4", obs_format=obs_format)
    env.reset(seed=1)
    obs = env.observe(env.agent_selection)
    assert env.observation_space("amr_0").contains(obs)
    if obs_format == "box":  # the mask in infos, where the observation has none
        assert isinstance(obs, np.ndarray) and obs.shape == env.observation_space("amr_0").shape
        mask = env.infos[env.agent_selection]["action_mask"]
        assert mask.tolist() == (env.unwrapped.sim.assigned < 0).astype(int).tolist()
    else:
        assert set(obs) == {"observations", "action_mask"}
        assert "action_mask" not in env.infos[env.agent_selection]
    api_test(env, num_cycles=50)
    with pytest.raises(ValueError, match="obs_format must be one of"):
        aec.env("S2A4", obs_format="flat")


def test_the_wrapper_forwards_what_last_reads_and_still_refuses_it_before_reset():
    from pettingzoo.utils.wrappers import OrderEnforcingWrapper

    env = aec.env("S1A2")
    assert isinstance(env, OrderEnforcingWrapper) and str(env) == str(env.unwrapped)
    for name in ("agent_selection", "agents", "rewards", "terminations", "truncations", "infos"):
        with pytest.raises(AttributeError, match=f"{name} cannot be accessed before reset"):
            getattr(env, name)
    env.reset(seed=2)
    raw = env.unwrapped
    for name in ("agent_selection", "agents", "rewards", "terminations", "truncations", "infos",
                 "_cumulative_rewards"):
        assert getattr(env, name) is getattr(raw, name)


@pytest.mark.parametrize("obs_type", ["features", "image"])
def test_the_state_is_amr_0s_features_for_every_agent_and_needs_a_reset(obs_type):
    env = WarehouseAecEnv("S2A3", obs_type=obs_type)
    with pytest.raises(RuntimeError, match="reset"):
        env.state()
    env.reset(seed=4)
    features = WarehouseAecEnv("S2A3")
    features.reset(seed=4)
    for _ in range(5):  # the state moves with the replication, whoever's turn it is
        assert np.array_equal(env.state(), features.observe("amr_0")["observation"])
        action = int(np.flatnonzero(env.action_mask())[0])
        env.step(action)
        features.step(action)
