"""The paper's dispatching-agent view (``warehouse_marl.envs.dispatch``).

Exact rules on tiny inline maps (every reward and ending, obstacle hits,
routes, passes), the episode generators' counts and ranges, determinism, both
env checkers on every registered id, building episodes from live simulator
requests, the shortest-path expert, a plain reference implementation that the
fast env must match frame for frame, and a QR-DQN smoke test.
"""

from __future__ import annotations

import collections
import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings

from tests.helpers import OPEN, env_on, grid
from tests.reference.bfs import distances_from
from tests.reference.dispatch import ReferenceDispatch
from tests.strategies import SETTINGS, examples, scenes
from warehouse_marl.core import DOCK, OBSTACLE, SHELF, Decision, route_table
from warehouse_marl.core.dispatch_state import DispatchState, sample_paper_state, state_from_request
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import is_training_seed
from warehouse_marl.envs.dispatch import (
    ACTIVE_COLOUR,
    AGENT_COLOUR,
    PIXEL_ACTIVE_AMR,
    PIXEL_AGENT,
    PIXEL_EMPTY,
    PIXEL_OBSTACLE,
    PIXEL_PICKUP,
    REWARD_CONFLICT,
    REWARD_MOVE,
    REWARD_OBSTACLE,
    REWARD_PICKUP,
    DispatchEnv,
)
from warehouse_marl.envs.registration import dispatch_env_ids, register_envs

DISPATCH_ENV_IDS = dispatch_env_ids()

N, S, W, E = 0, 1, 2, 3

CORRIDOR = grid(
    "#########",
    "#S.....D#",
    "#########",
)  # floor (1,2)..(1,6); shelf (1,1), dock (1,7)

LONG = grid(
    "######################",
    "#S..................D#",
    "######################",
)


def rc(env, cell):
    return divmod(cell, env.map.shape[1])


# --------------------------------------------------------------------------- rewards and endings
def test_move_to_empty_space():
    env, obs, _ = env_on(OPEN, (0, 0), [(1, 3)])
    obs, reward, terminated, truncated, info = env.step(E)
    assert (reward, terminated, truncated, info) == (REWARD_MOVE, False, False, {})
    assert rc(env, env.agent_cell) == (0, 1)
    assert obs[-1, 0, 1] == PIXEL_AGENT and obs[-1, 0, 0] == PIXEL_EMPTY
    assert obs[-2, 0, 0] == PIXEL_AGENT  # the previous frame


def test_a_shelf_that_is_not_a_pickup_is_empty_space():
    env, obs, _ = env_on(CORRIDOR, (1, 2), [(1, 7)])
    assert obs[-1, 1, 1] == PIXEL_EMPTY and obs[-1, 1, 7] == PIXEL_PICKUP
    _, reward, terminated, _, _ = env.step(W)
    assert (reward, terminated) == (REWARD_MOVE, False)
    assert rc(env, env.agent_cell) == (1, 1)


def test_obstacle_hit_keeps_the_position():
    env, _, _ = env_on(CORRIDOR, (1, 4), [(1, 1)])
    for action in (N, S):
        obs, reward, terminated, truncated, info = env.step(action)
        assert (reward, terminated, truncated) == (REWARD_OBSTACLE, False, False)
        assert rc(env, env.agent_cell) == (1, 4)
        assert obs[-1, 1, 4] == PIXEL_AGENT
    *_, info = run_actions(env, [W, W, W])
    assert info["outcome"] == "success"
    assert info["obstacle_hits"] == 2
    assert info["path"] == [(1, 4), (1, 3), (1, 2), (1, 1)]  # bumps add no cell


def test_moving_off_the_map_is_an_obstacle_hit():
    env, _, _ = env_on(OPEN, (0, 0), [(1, 3)])
    for action in (N, W):
        _, reward, terminated, _, _ = env.step(action)
        assert (reward, terminated) == (REWARD_OBSTACLE, False)
        assert rc(env, env.agent_cell) == (0, 0)
    env, _, _ = env_on(OPEN, (2, 4), [(1, 3)])
    for action in (S, E):
        assert env.step(action)[1] == REWARD_OBSTACLE
        assert rc(env, env.agent_cell) == (2, 4)


def run_actions(env, actions):
    """Step through ``actions``; return the last step's result."""
    for action in actions:
        result = env.step(action)
    return result


def test_reaching_a_pickup_terminates_with_success():
    env, _, _ = env_on(CORRIDOR, (1, 3), [(1, 7), (1, 1)], pickup_tasks=[5, 9])
    assert env.step(W)[1:4] == (REWARD_MOVE, False, False)
    obs, reward, terminated, truncated, info = env.step(W)
    assert (reward, terminated, truncated) == (REWARD_PICKUP, True, False)
    assert info == {
        "outcome": "success", "is_success": True, "steps": 2, "obstacle_hits": 0, "traffic": 0,
        "path": [(1, 3), (1, 2), (1, 1)], "pickup": (1, 1), "pickup_index": 1, "task": 9,
    }
    assert obs[-1, 1, 1] == PIXEL_AGENT
    with pytest.raises(RuntimeError, match="reset"):
        env.step(W)


def test_conflict_moving_onto_a_standing_amr():
    env, _, _ = env_on(CORRIDOR, (1, 3), [(1, 1)], amrs=[[(1, 4)]])
    obs, reward, terminated, truncated, info = env.step(E)
    assert (reward, terminated, truncated) == (REWARD_CONFLICT, True, False)
    assert info["outcome"] == "conflict" and not info["is_success"]
    assert info["pickup"] is None and info["task"] is None
    assert obs[-1, 1, 4] == PIXEL_AGENT  # drawn on top of the AMR


def test_conflict_when_swapping_cells():
    env, _, _ = env_on(CORRIDOR, (1, 3), [(1, 7)], amrs=[[(1, 4), (1, 3), (1, 2)]])
    _, reward, terminated, _, info = env.step(E)
    assert (reward, terminated, info["outcome"]) == (REWARD_CONFLICT, True, "conflict")


def test_conflict_when_an_amr_moves_onto_the_agent():
    """The agent bumps into a wall and stays; the AMR arrives: conflict, not an obstacle reward."""
    env, _, _ = env_on(CORRIDOR, (1, 3), [(1, 7)], amrs=[[(1, 4), (1, 3)]])
    _, reward, terminated, _, info = env.step(N)
    assert (reward, terminated, info["outcome"]) == (REWARD_CONFLICT, True, "conflict")
    assert info["obstacle_hits"] == 1


def test_following_an_amr_is_not_a_conflict():
    env, _, _ = env_on(CORRIDOR, (1, 2), [(1, 1)], amrs=[[(1, 3), (1, 4), (1, 5), (1, 6)]])
    for _ in range(3):
        _, reward, terminated, _, _ = env.step(E)
        assert (reward, terminated) == (REWARD_MOVE, False)
    *_, info = run_actions(env, [W, W, W, W])
    assert info["outcome"] == "success"
    assert info["traffic"] == 0  # in contact from the start and never apart


def test_conflict_wins_over_success():
    env, _, _ = env_on(CORRIDOR, (1, 2), [(1, 1)], amrs=[[(1, 1)]])
    _, reward, terminated, _, info = env.step(W)
    assert (reward, info["outcome"], info["pickup"]) == (REWARD_CONFLICT, "conflict", None)


def test_sharing_a_cell_at_the_start_is_not_a_conflict():
    env, _, _ = env_on(CORRIDOR, (1, 3), [(1, 1)], amrs=[[(1, 3), (1, 4), (1, 5)]])
    assert env.step(W)[1:3] == (REWARD_MOVE, False)


@pytest.mark.parametrize("max_steps", [1, 3, 100])
def test_truncation_after_max_steps(max_steps):
    env, _, _ = env_on(CORRIDOR, (1, 4), [(1, 1)], max_steps=max_steps)
    for _ in range(max_steps - 1):
        assert env.step(N)[2:4] == (False, False)
    _, reward, terminated, truncated, info = env.step(N)
    assert (reward, terminated, truncated) == (REWARD_OBSTACLE, False, True)
    assert info["outcome"] == "timeout" and info["steps"] == max_steps
    assert info["obstacle_hits"] == max_steps and info["pickup"] is None


def test_success_on_the_last_step_is_termination():
    env, _, _ = env_on(CORRIDOR, (1, 2), [(1, 1)], max_steps=1)
    _, reward, terminated, truncated, info = env.step(W)
    assert (reward, terminated, truncated, info["outcome"]) == (REWARD_PICKUP, True, False, "success")


# --------------------------------------------------------------------------- active AMRs and passes
def test_active_amr_follows_its_route_then_stays():
    route = [(1, 8), (1, 9), (1, 10), (1, 11)]
    env, obs, _ = env_on(LONG, (1, 2), [(1, 1)], amrs=[route])
    assert obs[-1, 1, 8] == PIXEL_ACTIVE_AMR
    for t in range(1, 8):
        obs, _, terminated, _, _ = env.step(N)  # stand still (bump)
        where = route[min(t, len(route) - 1)]
        assert rc(env, env.amr_cells[0]) == where
        assert not terminated
        assert [tuple(p) for p in np.argwhere(obs[-1] == PIXEL_ACTIVE_AMR)] == [where]


def test_passes_count_new_contacts_only():
    """A pass is closer than 4 ft after a step, having been 4 ft or more apart before."""
    env, _, _ = env_on(LONG, (1, 4), [(1, 20)], amrs=[[(1, 10)]])  # 6 apart
    actions = [E, E, E, W, E, W, W, E, E]  # distance 5 4 3(pass) 4 3(pass) 4 5 4 3(pass)
    for action in actions:
        env.step(action)
    *_, info = run_actions(env, [N] * (100 - len(actions)))
    assert info["outcome"] == "timeout"
    assert info["traffic"] == 3


def test_pass_radius_is_euclidean():
    wmap = grid(
        "#########",
        "#S......#",
        "#.......#",
        "#.......#",
        "#......D#",
        "#########",
    )
    # AMR at (4,5); agent from (1,2) (dr 3, dc 3: 18) to (2,2) (dr 2, dc 3: 13 < 16): a pass.
    env, _, _ = env_on(wmap, (1, 2), [(1, 1)], amrs=[[(4, 5)]])
    env.step(S)
    *_, info = run_actions(env, [N, W])
    assert info["outcome"] == "success" and info["traffic"] == 1
    # (1,2) -> (1,3): dr 3, dc 2 = 13, a pass; at the start 18 was not.
    env, _, _ = env_on(wmap, (1, 2), [(1, 1)], amrs=[[(4, 5)]])
    env.step(E)
    *_, info = run_actions(env, [W, W])
    assert info["traffic"] == 1


# --------------------------------------------------------------------------- observations
def test_tiny_map_observation_is_the_map_shape_or_padded():
    env, obs, _ = env_on(CORRIDOR, (1, 3), [(1, 1)])
    assert env.observation_space.shape == obs.shape == (4, 3, 9)
    expected = np.where(CORRIDOR.kinds == OBSTACLE, PIXEL_OBSTACLE, PIXEL_EMPTY)
    expected[1, 1], expected[1, 3] = PIXEL_PICKUP, PIXEL_AGENT
    assert (obs == expected).all()  # all four frames are the start frame
    env, obs, _ = env_on(CORRIDOR, (1, 3), [(1, 1)], frame_shape=(110, 110))
    assert obs.shape == (4, 110, 110)
    assert (obs[:, :3, :9] == expected).all()
    assert (obs[:, 3:, :] == PIXEL_OBSTACLE).all() and (obs[:, :, 9:] == PIXEL_OBSTACLE).all()


def test_frames_are_stacked_oldest_first():
    env, _, _ = env_on(LONG, (1, 2), [(1, 20)])
    for _ in range(5):
        obs, *_ = env.step(E)
    # After 5 moves east the agent is at col 7; the stack shows cols 4, 5, 6, 7.
    assert [int(np.argwhere(frame == PIXEL_AGENT)[0, 1]) for frame in obs] == [4, 5, 6, 7]


def test_egocentric_view_centres_the_agent_and_pads_as_obstacle():
    env, obs, _ = env_on(LONG, (1, 2), [(1, 20)], amrs=[[(1, 5)]], view="egocentric", frame_shape=(7, 9))
    assert obs.shape == (4, 7, 9)
    frame = obs[-1]
    assert frame[3, 4] == PIXEL_AGENT
    assert frame[3, 7] == PIXEL_ACTIVE_AMR  # 3 cells east
    assert frame[3, 3] == PIXEL_EMPTY  # the shelf (1, 1), not a candidate
    assert frame[3, 2] == PIXEL_OBSTACLE  # the wall (1, 0)
    assert frame[3, 1] == frame[3, 0] == PIXEL_OBSTACLE  # off the map: padding
    assert (frame[:2] == PIXEL_OBSTACLE).all() and (frame[5:] == PIXEL_OBSTACLE).all()
    obs, *_ = env.step(E)
    assert obs[-1, 3, 4] == PIXEL_AGENT and obs[-1, 3, 6] == PIXEL_ACTIVE_AMR


def test_route_channel_shows_the_active_amrs_next_cells():
    # One AMR walks west from (1, 12) along the corridor, then stops at (1, 9); the agent stands at (1, 3).
    route = [(1, 11), (1, 10), (1, 9)]
    env, obs, _ = env_on(LONG, (1, 3), [(1, 20)], amrs=[[(1, 12)] + route], route_horizon=5)
    plain, plain_obs, _ = env_on(LONG, (1, 3), [(1, 20)], amrs=[[(1, 12)] + route])
    assert env.observation_space.shape == obs.shape == (5, 3, 22)
    assert (obs[:4] == plain_obs).all()  # the frames are the paper's
    routes = obs[4]
    assert routes[1, 11] == 248 and routes[1, 10] == 240  # one and two steps ahead
    assert routes[1, 9] == 232  # three steps ahead, and parked there after: the soonest wins
    assert np.count_nonzero(routes) == 3 and routes[1, 12] == 0  # the cell it stands on now is in the frames
    obs, *_ = env.step(E)  # t = 1: the AMR is on (1, 11)
    assert obs[4, 1, 10] == 248 and obs[4, 1, 9] == 240 and np.count_nonzero(obs[4]) == 2
    env, obs, _ = env_on(LONG, (1, 3), [(1, 20)], amrs=[[(1, 12)] + route], route_horizon=2,
                         view="egocentric", frame_shape=(3, 9))
    assert (obs[4] == 0).all()  # (1, 11) is 8 cells east of the agent: outside the 9-wide window
    env, obs, _ = env_on(LONG, (1, 8), [(1, 20)], amrs=[[(1, 12)] + route], route_horizon=2,
                         view="egocentric", frame_shape=(3, 9))
    assert obs[4, 1, 4 + 3] == 248 and obs[4, 1, 4 + 2] == 240  # (1, 11) and (1, 10), centred on (1, 8)


def test_distance_channel_shows_grid_steps_to_the_nearest_pickup():
    env, obs, _ = env_on(CORRIDOR, (1, 3), [(1, 1), (1, 7)], route_horizon=3, distance_channel=True)
    assert obs.shape == (6, 3, 9) and (obs[4] == 0).all()  # no active AMR: an empty route channel
    assert obs[5, 1].tolist() == [0, 255, 254, 253, 252, 253, 254, 255, 0]
    assert (obs[5, 0] == 0).all() and (obs[5, 2] == 0).all()  # walls
    env, obs, _ = env_on(LONG, (1, 2), [(1, 20)], distance_channel=True, view="egocentric", frame_shape=(3, 5))
    assert obs.shape == (5, 3, 5) and obs[4, 1].tolist() == [0, 236, 237, 238, 239]  # (1, 0) is a wall
    obs, *_ = env.step(E)
    assert obs[4, 1].tolist() == [236, 237, 238, 239, 240]


def test_registered_ids_observation_space():
    for env_id in DISPATCH_ENV_IDS:
        for view in ("global", "egocentric"):
            env = gym.make(env_id, view=view)
            assert env.observation_space == gym.spaces.Box(0, 255, (4, 110, 110), np.uint8)
            assert env.action_space == gym.spaces.Discrete(4)
            obs, _ = env.reset(seed=1)
            assert obs.shape == (4, 110, 110) and obs.dtype == np.uint8
            values = set(np.unique(obs).tolist())
            assert {PIXEL_OBSTACLE, PIXEL_AGENT, PIXEL_EMPTY} <= values
            assert view == "egocentric" or PIXEL_PICKUP in values  # a far pickup can lie outside the window
            assert (obs[-1] == PIXEL_AGENT).sum() == 1
    assert register_envs()[: len(DISPATCH_ENV_IDS)] == list(DISPATCH_ENV_IDS)  # idempotent


def test_render_rgb_array():
    env = DispatchEnv(wmap=CORRIDOR, num_amrs=2, render_mode="rgb_array", render_scale=3)
    env.reset(seed=0, options={"state": DispatchState.from_cells(CORRIDOR, (1, 3), [(1, 1)], [[(1, 5)]])})
    image = env.render()
    assert image.dtype == np.uint8 and image.shape[1] == 9 * 3 and image.shape[0] > 3 * 3
    agent, active = np.array(AGENT_COLOUR, np.uint8), np.array(ACTIVE_COLOUR, np.uint8)
    assert (image == agent).all(-1).any() and (image == active).all(-1).any()
    env.step(3)  # east: the path taken is drawn, so the frame changes
    assert not np.array_equal(env.render(), image)
    assert DispatchEnv(wmap=CORRIDOR, num_amrs=1).render() is None


def test_render_human_headless(monkeypatch):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = DispatchEnv(scenario="S2A3", render_mode="human", render_scale=2)
    env.reset(seed=0)
    assert env.render() is None and env._viewer is not None
    env.close()


# --------------------------------------------------------------------------- generators
@pytest.mark.parametrize("env_id, num_active", [
    ("warehouse_marl/Dispatch-S1A2-v0", 1), ("warehouse_marl/Dispatch-S2A3-v0", 2),
    ("warehouse_marl/Dispatch-S2A4-v0", 3),
])
def test_paper_generator_counts_and_ranges(env_id, num_active):
    env = gym.make(env_id)
    env.reset(seed=3)
    base = env.unwrapped
    wmap, table = base.map, route_table(base.map)
    kinds = wmap.kinds.ravel()
    starts = set(wmap.start_cells.tolist())
    counts, dock_pickups, total_pickups = collections.Counter(), 0, 0
    for _ in range(300):
        _, info = env.reset()
        state = base.state
        assert state.num_active == num_active == info["num_active"]
        cells = [state.agent, *state.amr_cells.tolist()]
        assert len(set(cells)) == len(cells) and set(cells) <= starts
        pickups = state.pickups
        assert 1 <= len(pickups) <= 15 and len(set(pickups.tolist())) == len(pickups) == info["num_pickups"]
        assert np.isin(kinds[pickups], (SHELF, DOCK)).all()
        counts[len(pickups)] += 1
        dock_pickups += int((kinds[pickups] == DOCK).sum())
        total_pickups += len(pickups)
        for start, route in zip(state.amr_cells.tolist(), state.amr_routes):
            assert 0 < len(route) <= base.max_steps
            if len(route) < base.max_steps:  # whole: shortest to a pickup, then shortest to a drop-off
                end = int(route[-1])
                assert kinds[end] in (SHELF, DOCK)
                legs = [
                    k for k in range(len(route))
                    if kinds[route[k]] in (SHELF, DOCK) and kinds[route[k]] != kinds[end]
                    and table.distance(start, int(route[k])) == k + 1
                    and table.distance(int(route[k]), end) == len(route) - k - 1
                ]
                assert legs
    assert min(counts) == 1 and max(counts) == 15 and len(counts) == 15
    assert 0.2 < dock_pickups / total_pickups < 0.6  # both kinds (fewer docks: there are few, and pickups are distinct)


def test_a_single_pickup_is_a_dock_half_the_time():
    """One pickup is drawn like a DES task's: a storage (dock) with probability 1 - retrieval_prob."""
    wmap = get_scenario("S2A3").load_map()
    rng = np.random.default_rng(0)
    kinds = [wmap.kinds.flat[sample_paper_state(wmap, 0, rng, max_pickups=1).pickups[0]] for _ in range(2000)]
    assert 0.45 < np.mean(np.array(kinds) == DOCK) < 0.55  # 2000 draws: sd 0.011
    kinds = [
        wmap.kinds.flat[sample_paper_state(wmap, 0, rng, max_pickups=1, retrieval_prob=0.8).pickups[0]]
        for _ in range(2000)
    ]
    assert 0.16 < np.mean(np.array(kinds) == DOCK) < 0.24


def test_des_mode_states_come_from_training_seed_requests():
    env = gym.make("warehouse_marl/Dispatch-S2A4-v0", mode="des")
    env.reset(seed=11)
    base = env.unwrapped
    seen_seeds, times = set(), []
    for _ in range(40):
        _, info = env.reset()
        sim = base.simulation
        request = sim.request
        assert is_training_seed(sim.seed)
        seen_seeds.add(sim.seed)
        state = base.state
        assert state.agent == int(request.cells[request.amr])
        assert set(state.pickups.tolist()) == set(request.tasks.pickup_cells.tolist())
        assert state.num_active == 3 and info["num_active"] == 3
        assert state.pickup_tasks is not None
        times.append((sim.seed, request.time))
    assert len(seen_seeds) >= 2  # replications end and new ones start
    for (s0, t0), (s1, t1) in zip(times, times[1:]):
        assert s0 != s1 or t1 >= t0  # requests in order within a replication


# --------------------------------------------------------------------------- determinism
@pytest.mark.parametrize("mode", ["paper", "des"])
@pytest.mark.parametrize("view", ["global", "egocentric"])
def test_reset_seed_determinism(mode, view):
    def trace(seed):
        env = gym.make("warehouse_marl/Dispatch-S2A3-v0", mode=mode, view=view)
        actions = np.random.default_rng(5).integers(0, 4, 400)
        out = [env.reset(seed=seed)[0]]
        for action in actions:
            obs, reward, terminated, truncated, info = env.step(int(action))
            out += [obs, reward, terminated, truncated, sorted(info.items())]
            if terminated or truncated:
                out.append(env.reset()[0])
        return out

    one, two, other = trace(7), trace(7), trace(8)
    assert len(one) == len(two)
    assert all(np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b for a, b in zip(one, two))
    assert not np.array_equal(one[0], other[0])


# --------------------------------------------------------------------------- API checkers
@pytest.mark.parametrize("view", ["global", "egocentric"])
@pytest.mark.parametrize("env_id", list(DISPATCH_ENV_IDS))
def test_env_checkers(env_id, view):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, view=view)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)


def test_env_checkers_des_mode_and_custom_map():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("warehouse_marl/Dispatch-S1A2-v0", mode="des").unwrapped)
        sb3_check_env(gym.make("warehouse_marl/Dispatch-S2A4-v0", mode="des", view="egocentric").unwrapped)
    tiny = DispatchEnv(wmap=LONG, num_amrs=2, mode="des", frame_shape=(36, 36))
    check_env(tiny, skip_render_check=True)
    sb3_check_env(tiny)


# --------------------------------------------------------------------------- live requests
def test_episode_from_live_requests_and_dispatch_back():
    """At every request of an S2A4 replication: the env's state is the request's; the expert's rollout
    gives a task and waypoints that the simulator accepts."""
    sim = get_scenario("S2A4").simulation(2**31 + 5)
    env = DispatchEnv.from_request(sim.request, view="egocentric")
    width = sim.map.shape[1]
    checked_routes = successes = 0
    while sim.request is not None:
        request = sim.request
        state = state_from_request(request)
        assert state.agent == request.cells[request.amr]
        others = [i for i in range(4) if i != request.amr]
        assert state.amr_cells.tolist() == request.cells[others].tolist()
        for i, route in zip(others, state.amr_routes):
            assert route.tolist() == (request.routes[i][:, 0] * width + request.routes[i][:, 1]).tolist()
        for cell, task in zip(state.pickups.tolist(), state.pickup_tasks.tolist()):
            same = request.tasks.ids[request.tasks.pickup_cells == cell]
            assert task == same.min()
        assert set(state.pickups.tolist()) == set(request.tasks.pickup_cells.tolist())
        if state.start_pickup() is not None:
            with pytest.raises(ValueError, match="no rollout"):
                env.reset(options={"state": state})
            sim.dispatch(int(state.pickup_tasks[state.start_pickup()]))
            continue
        env.reset(options={"request": request})
        t, info = 0, {}
        while not info:
            _, _, _, _, info = env.step(env.expert_action())
            t += 1
            for i, cells in zip(others, env.amr_cells):  # each active AMR walks its remaining route
                route = request.routes[i]
                if len(route):
                    assert divmod(cells, width) == tuple(route[min(t, len(route)) - 1])
                    checked_routes += 1
        if info["outcome"] == "success":
            successes += 1
            task = info["task"]
            assert tuple(request.tasks.pickups[request.tasks.ids == task][0]) == info["pickup"]
            sim.dispatch(Decision(task, waypoints=info["path"][1:]))
        else:
            sim.dispatch(int(request.tasks.ids[np.argmin(request.distances_to_pickups())]))
    assert successes >= 10 and checked_routes > 100
    assert sim.metrics().delivered == 20


def test_from_request_is_cheap_to_reuse():
    sim = get_scenario("S1A2").simulation(2**31)
    first = DispatchEnv.from_request(sim.request)
    second = DispatchEnv.from_request(sim.request)
    assert first._frames._tables is second._frames._tables  # per-map tables built once
    obs, info = second.reset(options={"request": sim.request})
    assert obs.shape == (4, 110, 110) and info["num_active"] == 1


# --------------------------------------------------------------------------- the expert
@pytest.mark.parametrize("scenario", ["S1A2", "S2A3"])
def test_expert_reaches_the_nearest_pickup_in_the_fewest_moves(scenario):
    env = DispatchEnv(scenario, num_amrs=1, max_steps=400)  # no active AMRs: nothing to run into
    env.reset(seed=0)
    for _ in range(15):
        _, _ = env.reset()
        wmap, state = env.map, env.state
        dist = distances_from(wmap, [divmod(int(p), wmap.shape[1]) for p in state.pickups])
        expected = dist[divmod(state.agent, wmap.shape[1])]
        info = {}
        while not info:
            _, _, _, _, info = env.step(env.expert_action())
        assert info["outcome"] == "success"
        assert info["steps"] == expected and info["obstacle_hits"] == 0


def test_expert_matches_the_simulator_route_to_a_single_pickup():
    wmap = get_scenario("S2A3").load_map()
    table = route_table(wmap)
    env = DispatchEnv("S2A3", num_amrs=1)
    rng = np.random.default_rng(4)
    for _ in range(20):
        agent = int(rng.choice(wmap.start_cells))
        pickup = int(rng.choice(wmap.shelf_cells))
        env.reset(options={"state": DispatchState(wmap, agent, np.empty(0, np.int64), (), np.array([pickup]))})
        assert wmap.neighbours[agent, env.expert_action()] == table.route(agent, pickup)[0]


def compare(env, state, actions_rng, expert_share=0.6, max_episode=200):
    """Run env and reference side by side from ``state``; assert identical results every step."""
    obs, _ = env.reset(options={"state": state})
    ref = ReferenceDispatch(state, env.view, env.frame_shape, env.num_frames, env.max_steps, env.route_horizon,
                            env.distance_channel)
    assert np.array_equal(obs, ref.observation())
    for _ in range(max_episode):
        action = int(actions_rng.integers(4))
        if actions_rng.random() < expert_share:
            try:
                action = env.expert_action()
            except ValueError:  # no pickup reachable from here (random maps)
                pass
        obs, reward, terminated, truncated, info = env.step(action)
        ref_obs, ref_reward, ref_term, ref_trunc, outcome = ref.step(action)
        assert np.array_equal(obs, ref_obs)
        assert (reward, terminated, truncated) == (ref_reward, ref_term, ref_trunc)
        if terminated or truncated:
            assert info["outcome"] == outcome
            assert (info["obstacle_hits"], info["traffic"], info["path"]) == (ref.hits, ref.passes, ref.path)
            assert info["pickup"] == (ref.agent if outcome == "success" else None)
            return outcome
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize("view, frame_shape, route_horizon, distance",
                         [("global", None, 0, False), ("egocentric", None, 0, False),
                          ("egocentric", (31, 40), 0, False), ("global", None, 31, True),
                          ("egocentric", None, 30, True), ("egocentric", None, 0, True)])
def test_fast_env_matches_reference_on_s2(view, frame_shape, route_horizon, distance):
    env = DispatchEnv("S2A4", view=view, frame_shape=frame_shape, max_steps=60, route_horizon=route_horizon,
                      distance_channel=distance)
    env.reset(seed=21)
    rng = np.random.default_rng(21)
    outcomes = collections.Counter()
    for _ in range(6):
        env.reset()
        outcomes[compare(env, env.state, rng)] += 1
    assert sum(outcomes.values()) == 6


@settings(max_examples=examples(150), **SETTINGS)
@given(scenes())
def test_fast_env_matches_reference_on_random_scenes(scene):
    if scene is None:
        return
    state, view, frame_shape, num_frames, max_steps, route_horizon, distance, seed = scene
    env = DispatchEnv(wmap=state.map, num_amrs=state.num_active + 1, view=view, frame_shape=frame_shape,
                      num_frames=num_frames, max_steps=max_steps, route_horizon=route_horizon,
                      distance_channel=distance)
    compare(env, state, np.random.default_rng(seed), expert_share=0.3)


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize("kwargs, message", [
    ({"scenario": "S2A3", "view": "top"}, "view must be one of"),
    ({"scenario": "S2A3", "mode": "live"}, "mode must be one of"),
    ({"scenario": "S2A3", "max_steps": 0}, "max_steps must be an integer"),
    ({"scenario": "S2A3", "num_frames": 1.5}, "num_frames must be an integer"),
    ({"scenario": "S2A3", "frame_shape": (100, 110)}, "smaller than the map"),
    ({"scenario": "S2A3", "frame_shape": "big"}, "frame_shape must be"),
    ({"scenario": "S2A3", "render_mode": "video"}, "render_mode must be"),
    ({"scenario": "S2A3", "wmap": CORRIDOR}, "exactly one of scenario"),
    ({}, "exactly one of scenario"),
    ({"scenario": "S9A9"}, "scenario: unknown scenario 'S9A9'; registered: S1A2-v0"),
    ({"wmap": CORRIDOR}, "needs num_amrs"),
    ({"scenario": "S2A3", "route_horizon": 32}, "route_horizon must be an integer in \\[0, 31\\]"),
    ({"scenario": "S2A3", "route_horizon": -1}, "route_horizon must be an integer"),
    ({"scenario": "S2A3", "distance_channel": 1}, "distance_channel must be True or False"),
])
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DispatchEnv(**kwargs)


def test_bad_actions_and_options():
    env, _, _ = env_on(CORRIDOR, (1, 3), [(1, 1)])
    for action in (4, -1):
        with pytest.raises(ValueError, match=r"action must be 0 \(N\), 1 \(S\), 2 \(W\) or 3 \(E\)"):
            env.step(action)
    with pytest.raises(ValueError, match="'state' or 'request'"):
        env.reset(options={"seed": 1})
    with pytest.raises(ValueError, match="must be a DispatchState"):
        env.reset(options={"state": (1, 3)})
    with pytest.raises(ValueError, match="no rollout"):
        env.reset(options={"state": DispatchState.from_cells(CORRIDOR, (1, 1), [(1, 1)])})
    with pytest.raises(ValueError, match="is for map"):
        env.reset(options={"state": DispatchState.from_cells(LONG, (1, 3), [(1, 1)])})
    fresh = DispatchEnv(wmap=CORRIDOR, num_amrs=1)
    with pytest.raises(RuntimeError, match="reset"):
        fresh.step(0)
    with pytest.raises(RuntimeError, match="reset"):
        fresh.expert_action()


@pytest.mark.parametrize("kwargs, message", [
    ({"agent": (0, 0)}, "agent: cell 0 is off the map or an obstacle"),
    ({"pickups": []}, "at least one pickup"),
    ({"pickups": [(1, 1), (1, 1)]}, "pickups must be distinct"),
    ({"pickups": [(0, 1)]}, "pickups: obstacle"),
    ({"amrs": [[(1, 2), (1, 4)]]}, r"amr_routes\[0\]: step 0 jumps"),
    ({"amrs": [[(1, 2), (0, 2)]]}, r"amr_routes\[0\]: obstacle"),
    ({"pickup_tasks": [1, 2]}, "one task id per pickup"),
])
def test_bad_states(kwargs, message):
    args = {"agent": (1, 3), "pickups": [(1, 1)], "amrs": (), "pickup_tasks": None} | kwargs
    with pytest.raises(ValueError, match=message):
        DispatchState.from_cells(CORRIDOR, **args)


# --------------------------------------------------------------------------- learning smoke test
def test_qrdqn_cnn_policy_runs():
    import torch
    from sb3_contrib import QRDQN

    torch.manual_seed(0)
    env = gym.make("warehouse_marl/Dispatch-S2A3-v0", view="egocentric")
    model = QRDQN(
        "CnnPolicy", env, buffer_size=1000, learning_starts=268, batch_size=32, train_freq=4,  # 8 updates
        policy_kwargs={"n_quantiles": 25}, seed=0, device="cpu", verbose=0,
    )
    model.learn(300)
    assert model.num_timesteps == 300
    assert model._n_updates == 8
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(int(action))


def test_keys_to_action_for_gymnasium_play():
    env = DispatchEnv(scenario="S1A2", render_mode="rgb_array")
    keys = env.get_keys_to_action()
    assert {keys[("w",)], keys[("s",)], keys[("a",)], keys[("d",)]} == {0, 1, 2, 3}
    pygame = pytest.importorskip("pygame")
    assert [keys[(k,)] for k in (pygame.K_UP, pygame.K_DOWN, pygame.K_LEFT, pygame.K_RIGHT)] == [0, 1, 2, 3]
    wrapped = gym.make("warehouse_marl/Dispatch-S1A2-v0", render_mode="rgb_array")
    assert wrapped.get_wrapper_attr("get_keys_to_action")() == keys  # what gymnasium.utils.play looks up
