"""The space-time planner expert (``plan_episode``, ``DispatchEnv.planner_action``) .

The planner's cost-to-go must equal the best paper return found by trying
every action sequence in the env itself (small scenes, short episodes), and
following its moves must reach a pickup at exactly that cost.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.helpers import OPEN, env_on, grid
from tests.strategies import SETTINGS, examples, scenes
from warehouse_marl.core.experts import PLAN_MOVE_COST, plan_episode
from warehouse_marl.envs.dispatch import REWARD_MOVE, REWARD_PICKUP, DispatchEnv

N, S, W, E = 0, 1, 2, 3


def rollout(env, state, actions):
    """Play ``actions`` from ``state``; (outcome, return) when the episode ends, else None."""
    env.reset(options={"state": state})
    total = 0.0
    for action in actions:
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
        if terminated or truncated:
            return info["outcome"], total
    return None


def as_cost(total_return: float) -> float:
    """A successful path's return in planner units: each move -0.05 but the last (+2.5), so 2.55 - 0.05 x cost."""
    return (REWARD_PICKUP - REWARD_MOVE - total_return) / -REWARD_MOVE


def best_by_search(env, state, max_steps):
    """The least cost over every action sequence that ends in success (inf if none), by brute force."""
    best = np.inf
    for length in range(1, max_steps + 1):
        for actions in itertools.product(range(4), repeat=length):
            result = rollout(env, state, actions)
            if result is not None and result[0] == "success":
                best = min(best, as_cost(result[1]))
    return best


@settings(max_examples=examples(40), **SETTINGS)
@given(scenes(), st.sampled_from([0.0, 0.15]))
def test_plan_cost_equals_brute_force_search_and_following_it_achieves_it(scene, near_penalty):
    if scene is None:
        return
    state = scene[0]
    max_steps = min(scene[4], 5)
    env = DispatchEnv(wmap=state.map, num_amrs=state.num_active + 1, max_steps=max_steps, near_penalty=near_penalty)
    env.reset(options={"state": state})
    plan = plan_episode(state.map, env.episode.trajectories, state.pickups,
                        near_penalty=near_penalty)
    expected = best_by_search(env, state, max_steps)
    assert plan.costs[0, state.agent] == pytest.approx(expected, rel=1e-5)
    env.reset(options={"state": state})
    if np.isfinite(expected):
        total, info = 0.0, {}
        while not info:
            _, reward, _, _, info = env.step(env.planner_action(near_penalty=near_penalty))
            total += reward
        assert info["outcome"] == "success" and as_cost(total) == pytest.approx(expected, rel=1e-5)
    else:
        assert plan.action(0, state.agent) is None


def test_planner_steps_aside_for_an_amr_that_the_plain_expert_runs_into():
    # The agent at (1,0) wants (1,2); an AMR comes down column 1 and is on (1,1) at step 1.
    amr = [[(0, 1), (1, 1), (2, 1)]]
    env, _, _ = env_on(OPEN, (1, 0), [(1, 2)], amrs=amr)
    info = {}
    while not info:
        _, _, _, _, info = env.step(env.expert_action())
    assert info["outcome"] == "conflict"
    env, _, _ = env_on(OPEN, (1, 0), [(1, 2)], amrs=amr)
    info, moves = {}, []
    while not info:
        moves.append(env.planner_action())
        _, _, _, _, info = env.step(moves[-1])
    assert info["outcome"] == "success" and info["obstacle_hits"] == 0
    assert len(moves) == 4 and moves[0] == N  # around the AMR: 2 extra moves beat waiting (a bump costs 10)


def test_planner_prefers_moves_to_bumps_and_ties_go_north_first():
    env, _, _ = env_on(OPEN, (1, 1), [(0, 0)])  # two shortest paths: N then W, or W then N
    assert env.planner_action() == N
    plan = plan_episode(OPEN, np.zeros((env.max_steps + 1, 0), np.int64), env.state.pickups)
    assert plan.costs[0, OPEN.cell(1, 1)] == 2 * PLAN_MOVE_COST
    assert plan.costs[0, OPEN.cell(0, 0)] > 0  # a pickup is reached by moving onto it, not by standing there


def test_near_penalty_steers_clear_of_active_amrs():
    wmap = grid(*(["S" + "." * 10] + ["." * 11] * 7 + ["." * 10 + "D"]))  # 9 x 11 open floor
    # An AMR parked at (4,5), half-way along the agent's row to the pickup (4,10).
    env, _, _ = env_on(wmap, (4, 0), [(4, 10)], amrs=[[(4, 5)]], max_steps=40)
    traj = env.episode.trajectories
    plain = plan_episode(wmap, traj, env.state.pickups)
    near = plan_episode(wmap, traj, env.state.pickups, near_penalty=0.25)  # 5 moves
    assert plain.costs[0, env.state.agent] == 12 * PLAN_MOVE_COST  # round the AMR: 2 moves more
    assert near.costs[0, env.state.agent] == 18 * PLAN_MOVE_COST  # along the top or bottom edge, 4 ft away
    info = {}
    while not info:
        _, _, _, _, info = env.step(env.planner_action(near_penalty=0.25))
    assert info["outcome"] == "success" and info["traffic"] == 0


def test_plan_errors():
    with pytest.raises(ValueError, match="trajectories must be"):
        plan_episode(OPEN, np.zeros(3, np.int64), np.array([0]))
    with pytest.raises(ValueError, match="near_penalty must be"):
        plan_episode(OPEN, np.zeros((3, 0), np.int64), np.array([0]), near_penalty=-1.0)
    with pytest.raises(RuntimeError, match="call reset"):
        DispatchEnv(wmap=OPEN, num_amrs=1).planner_action()


def test_planner_policies_dispatch_whole_replications_and_count_fallbacks():
    from warehouse_marl.core import Decision
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.evaluation import evaluate
    from warehouse_marl.policies import make_policy

    results = evaluate(["S2A4"], ["std", "planner", "planner-traffic"], replications=2, seed_set="dev",
                       progress=False)
    for name in ("planner", "planner-traffic"):
        stats = results[0]["policies"][name]
        assert all(r["decisions"] >= 20 for r in stats["per_replication"])
        assert 0 <= stats["fallback_rate"] < 0.2  # a conflict-free path within 100 steps almost always exists
    policy = make_policy("planner")
    sim = get_scenario("S1A2").simulation(7)
    policy.reset(np.random.default_rng(0))
    decisions = []
    while sim.request is not None:
        decisions.append(policy(sim.request))
        sim.dispatch(decisions[-1])
    assert sim.metrics().delivered == 20
    assert any(isinstance(d, Decision) and d.waypoints for d in decisions)
    assert policy.decisions == len(decisions) and policy.fallbacks <= len(decisions)


def test_near_penalty_is_charged_for_every_step_ending_within_4_ft():
    wmap = grid(*(["S" + "." * 10] + ["." * 11] * 7 + ["." * 10 + "D"]))
    env, _, _ = env_on(wmap, (4, 0), [(4, 10)], amrs=[[(4, 5)]], near_penalty=0.15)
    rewards = [env.step(E)[1] for _ in range(3)]  # to (4,1) 4 ft away: not near; (4,2) and (4,3): near
    assert rewards == pytest.approx([REWARD_MOVE, REWARD_MOVE - 0.15, REWARD_MOVE - 0.15])
    with pytest.raises(ValueError, match="near_penalty must be a number >= 0"):
        DispatchEnv(wmap=wmap, num_amrs=1, near_penalty=-0.1)


@settings(max_examples=examples(40), **SETTINGS)
@given(scenes(), st.lists(st.integers(0, 3), max_size=4))
def test_conflict_free_moves_are_the_moves_that_step_does_not_end_in_conflict(scene, prefix):
    if scene is None:
        return
    state = scene[0]
    env = DispatchEnv(wmap=state.map, num_amrs=state.num_active + 1, max_steps=scene[4])
    if rollout(env, state, prefix) is not None:
        return  # the episode ended during the prefix
    free = env.conflict_free_moves()  # the env now stands where the prefix led
    for action in range(4):
        result = rollout(env, state, [*prefix, action])
        assert (result is not None and result[0] == "conflict") == (not free[action]), (prefix, action)


def test_the_safe_expert_keeps_to_conflict_free_moves():
    amr = [[(0, 1), (1, 1), (2, 1)]]  # comes down column 1: on (1,1) at step 1
    env, _, _ = env_on(OPEN, (1, 0), [(1, 2)], amrs=amr)
    assert list(env.conflict_free_moves()) == [True, True, True, False]  # east runs into it
    assert env.expert_action() == E and env.safe_expert_action() != E
