"""The multi-agent envs on lifelong scenarios: spaces, slots, the flow-time reward, truncation, broken AMRs.

A lifelong scenario's action slots are the visible unassigned tasks, oldest first, up to ``max_visible``; the
episode ends at the horizon (truncation) or once every task the replication can reveal is delivered
(termination). PettingZoo's own checks run on a short horizon.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

with warnings.catch_warnings():  # pettingzoo.test imports a classic env through its deprecated creation API
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

from warehouse_marl.core import AmrState
from warehouse_marl.core.config import Disruption, TaskStream
from warehouse_marl.core.scenarios import custom_scenario, get_scenario, maps_dir
from warehouse_marl.envs import aec
from warehouse_marl.envs.aec_obs import LIFELONG_AMR_FEATURES, LIFELONG_GLOBAL_FEATURES, TASK_FEATURES
from warehouse_marl.envs.dispatch import DispatchEnv
from warehouse_marl.envs.multiagent import LIFELONG_METRICS, METRICS
from warehouse_marl.envs.parallel import parallel_env
from warehouse_marl.policies import make_policy

pytestmark = [
    pytest.mark.filterwarnings("ignore:Observation is not a NumPy array"),
    pytest.mark.filterwarnings("ignore:Observation space for each agent probably should be"),
    pytest.mark.filterwarnings("ignore:Action mask numpy array is all zeros"),
]

S2 = maps_dir() / "S2.txt"
HORIZON = 400
MAX_VISIBLE = 8


def lifelong(horizon: int = HORIZON, **config):
    """S2 with 4 AMRs and Poisson arrivals (about 85 % busy under STD), a short horizon, 8 visible tasks."""
    config.setdefault("stream", TaskStream("poisson", rate=0.047))
    return custom_scenario(S2, 4, "S2A4-LL-v0", horizon=horizon, warmup=50, max_visible=MAX_VISIBLE, **config)


def broken(horizon: int = HORIZON):
    """As :func:`lifelong`, with frequent breakdowns whose unpicked tasks are released."""
    return lifelong(horizon, breakdowns=Disruption(0.004, 15, 50), on_breakdown="release")


def play_aec(env, choose, seed):
    """One AEC episode; ``choose(env, agent, obs)`` for live agents. Returns per-agent returns, the live
    steps' ``(agent, obs, info, action)`` and the last ``(terminated, truncated)`` seen."""
    env.reset(seed=seed)
    returns = {a: 0.0 for a in env.possible_agents}
    steps, ends = [], {}
    for agent in env.agent_iter():
        obs, reward, terminated, truncated, info = env.last()
        returns[agent] += reward
        if terminated or truncated:
            ends[agent] = (terminated, truncated)
            env.step(None)
            continue
        action = choose(env, agent, obs)
        steps.append((agent, obs, info, action))
        env.step(action)
    return returns, steps, ends


def std_slot(env, agent, obs):
    """STD's task, as its slot: its place among the request's visible tasks."""
    request = env.unwrapped.request
    return int(np.flatnonzero(request.tasks.ids == make_policy("std")(request))[0])


def flow_so_far(sim) -> int:
    """Every revealed task's flow time so far: ``sum(min(delivery, now) - arrival)``."""
    k, t = sim.revealed, sim.time
    delivery = sim.delivery_time[:k]
    return int((np.where(delivery >= 0, delivery, t) - sim.release[:k]).sum())


# --------------------------------------------------------------------------- spaces
def test_spaces_are_fixed_by_max_visible():
    scenario = lifelong()
    env = aec.env(scenario)
    n = scenario.config.num_amrs
    size = len(LIFELONG_GLOBAL_FEATURES) + n * len(LIFELONG_AMR_FEATURES) + MAX_VISIBLE * len(TASK_FEATURES)
    space = env.observation_space("amr_0")
    assert env.action_space("amr_0").n == MAX_VISIBLE
    assert space["observation"].shape == (size,) and space["action_mask"].shape == (MAX_VISIBLE,)
    assert len(env.unwrapped.feature_names()) == size
    assert "amr0_state_broken" in env.unwrapped.feature_names()
    assert "amr3_stopped_left" in env.unwrapped.feature_names()
    assert space["observation"].high[0] == pytest.approx(HORIZON / 1000)  # time is bounded by the horizon
    assert parallel_env(scenario).action_space("amr_2").n == MAX_VISIBLE + 1  # and "wait"
    wide = aec.env(scenario, max_tasks=12)
    assert wide.action_space("amr_0").n == 12
    with pytest.raises(ValueError, match=r"max_tasks must be an integer >= the scenario's max_visible \(8\), got 5"):
        aec.env(scenario, max_tasks=5)


def test_unusable_lifelong_settings_are_refused():
    with pytest.raises(ValueError, match="reward='makespan' does not apply to lifelong scenario 'S2A4-LL-v0'"):
        aec.env(lifelong(), reward="makespan")
    unbounded = custom_scenario(S2, 4, "S2A4-LU-v0", stream=TaskStream("poisson", rate=0.04), horizon=300)
    with pytest.raises(ValueError, match="lifelong scenario 'S2A4-LU-v0' has max_visible=None"):
        parallel_env(unbounded)


def test_the_dispatching_agent_env_refuses_a_lifelong_scenario():
    with pytest.raises(ValueError, match="DispatchEnv: S2A4-LL-v0 is a lifelong scenario .poisson stream, "
                                         "horizon 400.; the paper's dispatching-agent view needs a batch"):
        DispatchEnv(lifelong())
    DispatchEnv(get_scenario("S2A3"))  # a batch scenario still builds


# --------------------------------------------------------------------------- PettingZoo's checks
@pytest.mark.parametrize("obs_type", ["features", "image"])
def test_pettingzoo_api_and_seed_tests(obs_type):
    scenario = broken(200)
    api_test(aec.env(scenario, obs_type=obs_type), num_cycles=300)
    seed_test(lambda: aec.env(scenario, obs_type=obs_type), num_cycles=300)


def test_pettingzoo_parallel_api_and_seed_tests():
    scenario = broken(200)
    parallel_api_test(parallel_env(scenario), num_cycles=300)
    parallel_seed_test(lambda: parallel_env(scenario))


# --------------------------------------------------------------------------- slots, rewards, the end
def test_slot_k_is_the_kth_oldest_visible_task():
    env = aec.env(lifelong()).unwrapped
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    decisions = 0
    while env.agents:
        agent = env.agent_selection
        if env.terminations[agent] or env.truncations[agent]:
            env.step(None)
            continue
        obs = env.observe(agent)
        ids = env.request.tasks.ids  # the visible unassigned tasks, oldest first
        assert np.array_equal(env.sim.unassigned()[:MAX_VISIBLE], ids) and np.all(np.diff(ids) > 0)
        assert obs["action_mask"].tolist() == [1] * len(ids) + [0] * (MAX_VISIBLE - len(ids))
        slices = env.feature_slices()
        for k, task in enumerate(ids):
            block = obs["observation"][slices[f"task{k}"]]
            assert block[TASK_FEATURES.index("valid")] == 1.0
            row = env.sim.tasks.pickups[task, 0] / (env.map.shape[0] - 1)
            assert block[TASK_FEATURES.index("pickup_row")] == pytest.approx(row)
            age = (env.sim.time - env.sim.release[task]) / 1000
            assert block[TASK_FEATURES.index("age")] == pytest.approx(age)
        for k in range(len(ids), MAX_VISIBLE):
            assert not obs["observation"][slices[f"task{k}"]].any()
        slot = int(rng.integers(len(ids)))
        env.step(slot)
        decisions += 1
        assert env.infos[agent]["task"] == ids[slot] and not env.infos[agent]["invalid_action"]
        assert env.sim.assigned[ids[slot]] == env.possible_agents.index(agent)
    assert decisions >= 10 and env.final_metrics()["fallbacks"] == 0


def test_std_through_the_env_equals_the_core_and_the_return_is_minus_the_flow_time():
    scenario = lifelong()
    for seed in (1, 2):
        env = aec.env(scenario)
        returns, _, ends = play_aec(env, std_slot, seed)
        sim = env.unwrapped.sim
        core = scenario.simulation(seed)
        expected = core.run_std()
        assert env.unwrapped.final_metrics()["flow_mean"] == expected.lifelong.flow_mean
        assert np.array_equal(sim.delivery_time, core.delivery_time) and sim.time == HORIZON
        total_flow = flow_so_far(core)
        for agent in env.possible_agents:  # shared: every AMR's return is minus the total flow time / horizon
            assert returns[agent] == pytest.approx(-total_flow / HORIZON)
        # Ended at the horizon with tasks open: truncated, not terminated, for every agent.
        assert ends == {a: (False, True) for a in env.possible_agents}


def test_the_reward_at_each_turn_is_the_flow_time_since_the_last_one():
    env = aec.env(lifelong(), reward_scale=1.0).unwrapped
    env.reset(seed=3)
    cost, turns = flow_so_far(env.sim), 0
    while not any(env.terminations.values()) and not any(env.truncations.values()):
        env.step(0)  # the oldest visible task: always valid
        now = flow_so_far(env.sim)
        assert all(r == -(now - cost) for r in env.rewards.values())
        cost, turns = now, turns + 1
    assert turns >= 10 and cost > 0


def test_everything_delivered_before_the_horizon_terminates(tmp_path):
    wmap = get_scenario("S2A4").load_map()
    shelves, docks = wmap.rc(wmap.shelf_cells[:3]), wmap.rc(wmap.dock_cells[:3])
    rows = ["arrival,pickup_row,pickup_col,dropoff_row,dropoff_col"]
    rows += [f"{5 * k + 1},{s[0]},{s[1]},{d[0]},{d[1]}" for k, (s, d) in enumerate(zip(shelves, docks))]
    trace = tmp_path / "orders.csv"
    trace.write_text("\n".join(rows) + "\n")
    scenario = lifelong(2000, stream=TaskStream("trace", trace=str(trace)))
    env = aec.env(scenario)
    _, steps, ends = play_aec(env, lambda env, agent, obs: 0, seed=0)
    assert len(steps) == 3 and env.unwrapped.sim.time < 2000
    assert ends == {a: (True, False) for a in env.possible_agents}
    par = parallel_env(scenario)
    par.reset(seed=0)
    while par.agents:
        _, _, terminations, truncations, _ = par.step({a: 0 for a in par.agents})
    assert all(terminations.values()) and not any(truncations.values())


def test_an_empty_slot_is_invalid_and_replaced_by_std():
    env = aec.env(lifelong()).unwrapped
    env.reset(seed=4)
    mask = env.observe(env.agent_selection)["action_mask"]
    empty = int(mask.sum())  # the first empty slot (fewer than 8 tasks have arrived at the first request)
    assert empty < MAX_VISIBLE
    std = make_policy("std")(env.request)
    agent = env.agent_selection
    env.step(empty)
    assert env.infos[agent]["invalid_action"] and env.infos[agent]["task"] == std
    assert env.rewards[agent] <= -env.invalid_action_penalty


def test_infos_keep_their_keys_and_give_the_lifelong_measures_at_the_end():
    env = parallel_env(lifelong())
    _, infos = env.reset(seed=2)
    keys = set(infos["amr_0"])
    assert {f"metrics_{name}" for name in METRICS + LIFELONG_METRICS} <= keys
    while env.agents:
        _, _, _, truncations, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        assert set(infos["amr_0"]) == keys
    assert all(truncations.values())
    final = infos["amr_0"]
    metrics = env.final_metrics()
    assert final["metrics_flow_mean"] == metrics["flow_mean"] > 0 and final["metrics_arrivals"] > 0


def test_two_agents_naming_the_same_slot_clash():
    env = parallel_env(lifelong())
    _, infos = env.reset(seed=0)
    while env.agents:
        acting = [a for a in env.agents if infos[a]["acting"]]
        if len(acting) >= 2 and len(env._slot_tasks) >= 2:
            break
        slots = {a: k for k, a in enumerate(acting)}  # distinct slots: no clash
        _, _, _, _, infos = env.step({a: slots.get(a, env.wait_action) for a in env.agents})
    assert env.agents, "some epoch has two AMRs asking and two tasks visible"
    first, second = acting[:2]
    oldest = int(env._slot_tasks[0])
    _, _, _, _, infos = env.step({a: 0 if a in (first, second) else env.wait_action for a in env.agents})
    assert infos[first]["task"] == oldest and not infos[first]["invalid_action"]
    assert infos[second]["clash"] == 1 and infos[second]["invalid_action"] == 1
    assert infos[second]["task"] != oldest and env.final_metrics()["fallbacks"] == 1


# --------------------------------------------------------------------------- broken AMRs
def test_broken_amrs_never_act_and_their_features_say_so():
    scenario = broken()
    env = aec.env(scenario)
    seen_broken = []

    def check(env, agent, obs):
        u = env.unwrapped
        i = u.possible_agents.index(agent)
        assert u.sim.state[i] != AmrState.BROKEN  # a stopped AMR is not asked
        slices = u.feature_slices()
        n = u.num_amrs
        for k in range(n):
            j = (i + k) % n
            block = obs["observation"][slices[f"amr{k}"]]
            is_broken = u.sim.state[j] == AmrState.BROKEN
            assert block[LIFELONG_AMR_FEATURES.index("state_broken")] == float(is_broken)
            left = block[LIFELONG_AMR_FEATURES.index("stopped_left")]
            if is_broken:
                seen_broken.append(j)
                assert left == pytest.approx(min((u.sim.broken_until[j] - u.sim.time) / 50, 1.0))
                assert left > 0
            else:
                assert left == 0.0
        return std_slot(env, agent, obs)

    play_aec(env, check, seed=1)
    assert seen_broken, "some AMR must be broken down at some decision (0.4 % per AMR-step)"
    par = parallel_env(scenario)
    obs, infos = par.reset(seed=1)
    while par.agents:
        for agent in par.agents:
            i = par.possible_agents.index(agent)
            if par.sim.state[i] == AmrState.BROKEN:
                assert not infos[agent]["acting"]
                assert obs[agent]["action_mask"].tolist() == [0] * MAX_VISIBLE + [1]  # it can only wait
        obs, _, _, _, infos = par.step({a: 0 for a in par.agents})
