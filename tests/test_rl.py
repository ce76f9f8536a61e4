"""The paper's DQN machinery: dueling head, double-Q targets, prioritized replay, Table 1 shapes, weights I/O.

Everything runs on :class:`warehouse_marl.rl.GoalGridEnv` (the dispatching-agent
env's spaces, microsecond steps) or on tiny observation spaces, never on the
warehouse, so these tests do not depend on the dispatch env.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sb3_contrib import QRDQN
from sb3_contrib.common.utils import quantile_huber_loss

from tests.strategies import examples
from warehouse_marl.rl import (
    ARCHITECTURES,
    CompactCNN,
    DQNConfig,
    DuelingQRDQNPolicy,
    GoalGridEnv,
    PaperCNN,
    PaperQRDQN,
    PrioritizedReplayBuffer,
    SumTree,
    build_policy,
    dueling_combine,
    goal_grid_expert,
    large_margin_loss,
    load_weights,
    make_model,
    prefill_demonstrations,
    quantile_huber_loss_per_sample,
    quantile_td_targets,
    read_weights,
    save_weights,
    warm_start_weights,
)


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """Run torch on one thread: on a busy 2-core machine two intra-op threads spin and run ~10x slower."""
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


IMAGE_SPACE = spaces.Box(0, 255, (4, 110, 110), np.uint8)
ACTIONS = spaces.Discrete(4)
SMALL = dict(buffer_size=3_000, learning_starts=50, target_update_interval=100)


def observations_batch(seed: int, count: int) -> np.ndarray:
    """``(count, 4, 110, 110)`` uint8 observations from GoalGridEnv episodes."""
    env = GoalGridEnv()
    obs, _ = env.reset(seed=seed)
    frames = [obs]
    rng = np.random.default_rng(seed)
    while len(frames) < count:
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(4)))
        frames.append(obs)
        if terminated or truncated:
            obs, _ = env.reset()
            frames.append(obs)
    return np.stack(frames[:count])


# --------------------------------------------------------------------------- networks


def test_dueling_combine_hand_computed():
    values = th.tensor([[[1.0], [2.0]]])  # (1, N=2, 1)
    advantages = th.tensor([[[1.0, 2.0, 3.0], [0.0, 0.0, 6.0]]])  # (1, 2, A=3): means 2 and 2
    expected = th.tensor([[[0.0, 1.0, 2.0], [0.0, 0.0, 6.0]]])
    assert th.equal(dueling_combine(values, advantages), expected)


@pytest.mark.parametrize("dueling", [True, False])
def test_dueling_network_combines_its_streams(dueling):
    th.manual_seed(0)
    policy = DuelingQRDQNPolicy(
        IMAGE_SPACE, ACTIONS, lambda _: 1e-3, n_quantiles=5, features_extractor_class=CompactCNN, dueling=dueling
    )
    net = policy.quantile_net
    obs = th.as_tensor(observations_batch(0, 3))
    quantiles = net(obs)
    assert quantiles.shape == (3, 5, 4)
    features = net.extract_features(obs, net.features_extractor)
    advantages = net.advantage_net(features).view(-1, 5, 4)
    if dueling:
        values = net.value_net(features).view(-1, 5, 1)
        assert th.allclose(quantiles, values + advantages - advantages.mean(dim=2, keepdim=True), atol=1e-6)
        # The mean over actions of Q is V, per quantile: the identifiability constraint.
        assert th.allclose(quantiles.mean(dim=2, keepdim=True), values, atol=1e-5)
        assert policy.quantile_net_target.value_net is not None
    else:
        assert net.value_net is None
        assert th.allclose(quantiles, advantages)
        assert not any("value_net" in key for key in policy.state_dict())


def test_table1_shapes():
    encoder = PaperCNN(IMAGE_SPACE)
    assert encoder.features_dim == 3136
    assert encoder.output_shape == (64, 7, 7)
    convs = [m for m in encoder.cnn if isinstance(m, th.nn.Conv2d)]
    assert [tuple(c.weight.shape) for c in convs] == [
        (16, 4, 6, 6), (32, 16, 5, 5), (64, 32, 5, 5), (64, 64, 3, 3), (64, 64, 3, 3)
    ]
    assert [c.stride for c in convs] == [(2, 2), (2, 2), (2, 2), (1, 1), (1, 1)]
    assert all(c.padding == (0, 0) for c in convs)
    sizes, x = [], th.zeros(1, 4, 110, 110)
    for module in encoder.cnn:
        x = module(x)
        if isinstance(module, th.nn.Conv2d):
            sizes.append(x.shape[-1])
    assert sizes == [53, 25, 11, 9, 7]
    assert x.shape == (1, 3136)

    n_quantiles = 7
    policy = DuelingQRDQNPolicy(IMAGE_SPACE, ACTIONS, lambda _: 1e-3, n_quantiles=n_quantiles)
    net = policy.quantile_net
    assert isinstance(net.features_extractor, PaperCNN)
    advantage = [m for m in net.advantage_net if isinstance(m, th.nn.Linear)]
    value = [m for m in net.value_net if isinstance(m, th.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in advantage] == [(3136, 1408), (1408, 4 * n_quantiles)]
    assert [(m.in_features, m.out_features) for m in value] == [(3136, 1408), (1408, n_quantiles)]
    assert net(th.zeros(2, 4, 110, 110, dtype=th.uint8)).shape == (2, n_quantiles, 4)


def test_compact_shapes_and_registry():
    encoder = CompactCNN(IMAGE_SPACE)
    assert encoder.features_dim == 1600 and encoder.output_shape == (64, 5, 5)
    conv_params = sum(p.numel() for p in encoder.parameters())
    assert 5_000 < conv_params < 50_000
    assert ARCHITECTURES["paper"].net_arch == (1408,)
    assert ARCHITECTURES["compact"].net_arch == (256,)


def test_encoders_reject_bad_spaces():
    with pytest.raises(ValueError, match="observation_space"):
        PaperCNN(spaces.Box(0, 255, (110, 110), np.uint8))
    with pytest.raises(ValueError, match="too small"):
        PaperCNN(spaces.Box(0, 255, (4, 20, 20), np.uint8))


def test_images_are_normalised():
    """uint8 0..255 reaches the encoder as floats in [0, 1]."""
    policy = DuelingQRDQNPolicy(IMAGE_SPACE, ACTIONS, lambda _: 1e-3, n_quantiles=3,
                                features_extractor_class=CompactCNN)
    seen = []
    policy.quantile_net.features_extractor.register_forward_pre_hook(lambda _m, args: seen.append(args[0]))
    policy.quantile_net(th.full((1, 4, 110, 110), 255, dtype=th.uint8))
    assert seen[0].dtype == th.float32 and float(seen[0].max()) == 1.0


# --------------------------------------------------------------------------- losses and targets


def test_double_q_target_hand_computed():
    # One sample, N = 2 quantiles, A = 2 actions; quantiles are (B, N, A).
    online = th.tensor([[[0.0, 2.0], [2.0, 4.0]]])  # action means 1 and 3: online picks action 1
    target = th.tensor([[[10.0, 2.0], [12.0, 4.0]]])  # action means 11 and 3: target alone picks 0
    rewards, gamma = th.tensor([[1.0]]), 0.5
    not_done, done = th.tensor([[0.0]]), th.tensor([[1.0]])
    double = quantile_td_targets(target, rewards, not_done, gamma, next_online_quantiles=online)
    assert th.equal(double, th.tensor([[1.0 + 0.5 * 2.0, 1.0 + 0.5 * 4.0]]))  # target net's action-1 quantiles
    single = quantile_td_targets(target, rewards, not_done, gamma)
    assert th.equal(single, th.tensor([[1.0 + 0.5 * 10.0, 1.0 + 0.5 * 12.0]]))
    assert th.equal(quantile_td_targets(target, rewards, done, gamma, online), th.tensor([[1.0, 1.0]]))
    per_sample_discount = quantile_td_targets(target, rewards, not_done, th.tensor([[0.25]]), online)
    assert th.equal(per_sample_discount, th.tensor([[1.5, 2.0]]))


class _Fixed(th.nn.Module):
    """A stand-in network that returns the same quantiles for any batch."""

    def __init__(self, quantiles: th.Tensor) -> None:
        super().__init__()
        self.quantiles = quantiles

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.quantiles.expand(obs.shape[0], -1, -1)


@pytest.mark.parametrize("double_q", [True, False])
def test_model_uses_online_net_for_the_next_action(double_q):
    model = make_model(GoalGridEnv(), arch="compact", n_quantiles=2, double_q=double_q, seed=0, **SMALL)
    model.quantile_net = _Fixed(th.tensor([[[0.0, 2.0, -5.0, 0.0], [2.0, 4.0, -5.0, 0.0]]]))
    model.quantile_net_target = _Fixed(th.tensor([[[10.0, 2.0, 0.0, 0.0], [12.0, 4.0, 0.0, 0.0]]]))
    targets = model.compute_target_quantiles(
        th.zeros(2, 4, 110, 110), th.tensor([[1.0], [0.0]]), th.tensor([[0.0], [1.0]]), 0.5
    )
    first = [2.0, 3.0] if double_q else [6.0, 7.0]
    assert th.equal(targets, th.tensor([first, [0.0, 0.0]]))


def test_per_sample_quantile_huber_loss():
    # N = 1 (tau = 0.5): delta 0.5 -> 0.5 * 0.5 * 0.5**2; delta -3 -> 0.5 * (3 - 0.5).
    current = th.tensor([[0.0], [0.0]])
    target = th.tensor([[0.5], [-3.0]])
    assert th.allclose(quantile_huber_loss_per_sample(current, target), th.tensor([0.0625, 1.25]))
    generator = th.Generator().manual_seed(0)
    current = th.randn(8, 5, generator=generator) * 3
    target = th.randn(8, 5, generator=generator) * 3
    ours = quantile_huber_loss_per_sample(current, target)
    assert ours.shape == (8,)
    assert th.allclose(ours.mean(), quantile_huber_loss(current, target, sum_over_quantiles=True))


def test_large_margin_loss_hand_computed():
    q_values = th.tensor([[1.0, 2.0, 0.0], [1.0, 2.0, 0.0], [5.0, 0.0, 0.0]])
    losses = large_margin_loss(q_values, th.tensor([1, 0, 0]), margin=0.8)
    # expert best by more than the margin -> 0; expert action 0 under action 1 -> 2 + 0.8 - 1.
    assert th.allclose(losses, th.tensor([0.0, 1.8, 0.0]))


# --------------------------------------------------------------------------- sum tree


@settings(max_examples=examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    capacity=st.integers(1, 40),
    updates=st.lists(st.tuples(st.integers(0, 39), st.integers(0, 20)), min_size=1, max_size=60),
    fractions=st.lists(st.floats(0.0, 1.0, exclude_max=True), min_size=1, max_size=20),
)
def test_sum_tree_matches_numpy_reference(capacity, updates, fractions):
    tree = SumTree(capacity)
    reference = np.zeros(capacity)  # (capacity,) integer-valued, so every sum is exact
    indices = np.array([i % capacity for i, _ in updates])
    values = np.array([float(v) for _, v in updates])
    split = len(updates) // 2  # one batched update with repeats, then one by one
    tree.update(indices[:split], values[:split])
    for i, v in zip(indices[:split], values[:split]):
        reference[i] = v
    for i, v in zip(indices[split:], values[split:]):
        tree.update(np.array([i]), np.array([v]))
        reference[i] = v
    assert tree.total == reference.sum()
    assert np.array_equal(tree.priorities(np.arange(capacity)), reference)
    positive = reference[reference > 0]
    assert tree.min() == (positive.min() if positive.size else np.inf)
    if reference.sum() > 0:
        queries = np.array(fractions) * reference.sum()
        expected = np.searchsorted(np.cumsum(reference), queries, side="right")
        found = tree.find(queries)
        assert np.array_equal(found, expected)
        assert np.all(reference[found] > 0)
    else:
        with pytest.raises(ValueError, match="empty"):
            tree.find(np.array([0.0]))


def test_sum_tree_rejects_bad_input():
    tree = SumTree(4)
    with pytest.raises(ValueError, match="indices"):
        tree.update(np.array([4]), np.array([1.0]))
    with pytest.raises(ValueError, match="priorities"):
        tree.update(np.array([0]), np.array([-1.0]))
    with pytest.raises(ValueError, match="capacity"):
        SumTree(0)


# --------------------------------------------------------------------------- replay buffer

CODE_SPACE = spaces.Box(0, 255, (1, 1, 2), np.uint8)  # an observation encodes a number 0..65535


def code(number: int) -> np.ndarray:
    return np.array([[[number // 256, number % 256]]], dtype=np.uint8)


def decode(observations: th.Tensor) -> np.ndarray:
    array = observations.numpy().astype(np.int64).reshape(len(observations), 2)
    return array[:, 0] * 256 + array[:, 1]


def code_buffer(buffer_size: int, **kwargs) -> PrioritizedReplayBuffer:
    return PrioritizedReplayBuffer(buffer_size, CODE_SPACE, spaces.Discrete(100_000), device="cpu", **kwargs)


def add_episode(buffer, first_code: int, first_id: int, rewards, terminated=True, truncated=False) -> list[tuple]:
    """Add one episode whose observations are codes first_code.. and actions the ids first_id..."""
    records = []
    for step, reward in enumerate(rewards):
        last = step == len(rewards) - 1
        done = last and (terminated or truncated)
        info = {"TimeLimit.truncated": bool(last and truncated and not terminated)}
        buffer.add(code(first_code + step)[None], code(first_code + step + 1)[None], np.array([first_id + step]),
                   np.array([reward]), np.array([done]), [info])
        records.append((first_id + step, first_code + step, first_code + step + 1))
    return records


def test_buffer_stores_each_observation_once_and_keeps_truncated_terminals():
    buffer = code_buffer(50, prioritized=False, seed=0)
    add_episode(buffer, 100, 0, [1.0, 1.0, 1.0], terminated=False, truncated=True)
    add_episode(buffer, 200, 3, [1.0, 1.0], terminated=True)
    assert buffer.size() == 5
    assert buffer._obs_written[0] == (3 + 1) + (2 + 1)  # one slot per observation, one extra per episode
    batch = buffer._get_samples(np.arange(5))
    assert list(decode(batch.observations)) == [100, 101, 102, 200, 201]
    assert list(decode(batch.next_observations)) == [101, 102, 103, 201, 202]  # 103: the truncated terminal
    assert batch.dones.view(-1).tolist() == [0, 0, 0, 0, 1]  # a time limit bootstraps
    assert batch.discounts.view(-1).tolist() == pytest.approx([0.99] * 5)


@settings(max_examples=examples(40), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    buffer_size=st.integers(2, 12),
    num_envs=st.integers(1, 2),
    lengths=st.lists(st.integers(1, 6), min_size=2, max_size=24),
    prioritized=st.booleans(),
)
def test_buffer_ring_never_serves_overwritten_observations(buffer_size, num_envs, lengths, prioritized):
    """Random episode streams, one per env: every sample is one of the newest transitions, with its own pair."""
    buffer = PrioritizedReplayBuffer(buffer_size * num_envs, CODE_SPACE, spaces.Discrete(100_000), device="cpu",
                                     n_envs=num_envs, prioritized=prioritized, seed=1)
    # Env e plays episodes lengths[e::num_envs], cycled; observation codes and transition ids are unique.
    streams = [lengths[e::num_envs] or [1] for e in range(num_envs)]
    episode, step = [0] * num_envs, [0] * num_envs
    next_code, records, per_env_ids = 0, {}, [[] for _ in range(num_envs)]
    episode_codes = [None] * num_envs
    for transition in range(sum(lengths) + 3):
        obs, next_obs, ids, dones = [], [], [], []
        for e in range(num_envs):
            length = streams[e][episode[e] % len(streams[e])]
            if step[e] == 0:
                episode_codes[e] = next_code
                next_code += length + 1
            first = episode_codes[e]
            obs.append(code(first + step[e]))
            next_obs.append(code(first + step[e] + 1))
            ids.append(transition * num_envs + e)
            records[ids[-1]] = (first + step[e], first + step[e] + 1)
            per_env_ids[e].append(ids[-1])
            step[e] += 1
            dones.append(step[e] == length)
            if step[e] == length:
                episode[e], step[e] = episode[e] + 1, 0
        buffer.add(np.stack(obs), np.stack(next_obs), np.array(ids), np.zeros(num_envs), np.array(dones),
                   [{} for _ in range(num_envs)])
    live = buffer.size()
    assert 1 <= live <= buffer_size * num_envs
    assert live == int(np.count_nonzero(buffer.tree.priorities(np.arange(buffer_size * num_envs))))
    batch = buffer.sample(64)
    ids = batch.actions.view(-1).numpy()
    assert np.array_equal(decode(batch.observations), [records[i][0] for i in ids])
    assert np.array_equal(decode(batch.next_observations), [records[i][1] for i in ids])
    # Per env, the live transitions are exactly its newest ones, and the newest is always live.
    all_live = buffer._get_samples(np.flatnonzero(buffer.tree.priorities(np.arange(buffer_size * num_envs))))
    live_ids = set(all_live.actions.view(-1).tolist())
    for e in range(num_envs):
        mine = [i for i in per_env_ids[e] if i in live_ids]
        assert mine == per_env_ids[e][len(per_env_ids[e]) - len(mine):]
        assert per_env_ids[e][-1] in live_ids
        assert len(mine) >= min(len(per_env_ids[e]), buffer_size // 2)  # at worst one slot per 1-step episode


def test_n_step_returns_hand_computed():
    buffer = code_buffer(50, prioritized=False, n_steps=3, gamma=0.5, seed=0)
    add_episode(buffer, 0, 0, [1.0, 2.0, 3.0, 4.0], terminated=True)
    add_episode(buffer, 10, 4, [1.0, 1.0], terminated=False)  # still running: the last row is the newest
    batch = buffer._get_samples(np.arange(6))
    assert batch.rewards.view(-1).tolist() == pytest.approx([1 + 1 + 0.75, 2 + 1.5 + 1, 3 + 2, 4, 1.5, 1])
    assert batch.discounts.view(-1).tolist() == pytest.approx([0.125, 0.125, 0.25, 0.5, 0.25, 0.5])
    assert batch.dones.view(-1).tolist() == [0, 1, 1, 1, 0, 0]
    assert list(decode(batch.next_observations)) == [3, 4, 4, 4, 12, 12]


def test_prioritized_sampling_frequencies_and_weights():
    buffer = code_buffer(9, prioritized=True, alpha=0.5, beta_initial=0.4, priority_eps=1e-6, seed=123)
    add_episode(buffer, 0, 0, [0.0] * 8)  # 8 transitions, 9 observation slots
    assert buffer.size() == 8
    losses = np.array([0.0, 1.0, 4.0, 9.0, 16.0, 25.0, 36.0, 49.0])  # priorities ~ sqrt: 0..7
    buffer.update_priorities(np.arange(8), losses)
    priorities = (losses + 1e-6) ** 0.5
    expected = priorities / priorities.sum()
    draws = 64 * 500
    counts = np.zeros(8)
    for _ in range(500):
        batch = buffer.sample(64)
        np.add.at(counts, batch.indices, 1)
    chi_square = np.sum((counts - draws * expected) ** 2 / (draws * expected))
    assert chi_square < 24.3  # the 99.9% quantile of chi-square with 7 degrees of freedom
    # Leaf 0 has priority 1e-3: expected 0.0036% of draws, about 1 in 32,000.
    assert counts[0] <= 5
    buffer.set_progress(0.5)
    assert buffer.beta == pytest.approx(0.7)
    batch = buffer._get_samples(np.arange(8))
    assert np.allclose(batch.weights.numpy(), (priorities.min() / priorities) ** 0.7, rtol=1e-5)
    assert float(batch.weights.max()) == pytest.approx(1.0)
    buffer.set_progress(2.0)
    assert buffer.beta == 1.0


def test_uniform_sampling_and_new_transitions_get_max_priority():
    uniform = code_buffer(7, prioritized=False, seed=5)
    add_episode(uniform, 0, 0, [0.0] * 6)  # 6 transitions, 7 observation slots
    uniform.update_priorities(np.arange(6), np.arange(6.0))  # ignored when uniform
    counts = np.zeros(7)
    for _ in range(200):
        batch = uniform.sample(32)
        np.add.at(counts, batch.indices, 1)
        assert th.all(batch.weights == 1)
    assert counts[6] == 0 and np.all(np.abs(counts[:6] / counts.sum() - 1 / 6) < 0.01)

    prioritized = code_buffer(6, prioritized=True, alpha=1.0, seed=5)
    add_episode(prioritized, 0, 0, [0.0] * 3, terminated=False)
    prioritized.update_priorities(np.arange(3), np.array([0.5, 3.0, 1.0]))
    add_episode(prioritized, 3, 3, [0.0])
    assert prioritized.tree.priorities(np.array([3]))[0] == pytest.approx(3.0 + 1e-6)


def test_demonstrations_are_kept_flagged_and_prioritised():
    buffer = code_buffer(20, prioritized=True, alpha=1.0, demo_priority_bonus=1.0, seed=2)
    buffer.add_demonstration_episode(np.stack([code(1000 + i) for i in range(4)]), np.array([7, 8, 9]),
                                     np.array([0.0, 0.0, 2.5]), terminated=True, truncated=False)
    assert buffer.num_demonstrations == 3 and buffer.num_demo_rows == 3 and buffer.num_demo_slots == 4
    next_code = 0
    for episode in range(30):  # many times the agent capacity
        add_episode(buffer, next_code, 10 + 3 * episode, [0.0] * 3)
        next_code += 4
    demo = buffer._get_samples(np.arange(3))
    assert list(decode(demo.observations)) == [1000, 1001, 1002]
    assert list(decode(demo.next_observations)) == [1001, 1002, 1003]
    assert demo.actions.view(-1).tolist() == [7, 8, 9] and th.all(demo.is_demo == 1)
    assert demo.dones.view(-1).tolist() == [0, 0, 1]
    seen_demo = sum(float(buffer.sample(32).is_demo.sum()) for _ in range(20))
    assert seen_demo > 0
    buffer.update_priorities(np.array([0, 5]), np.array([0.5, 0.5]))
    assert buffer.tree.priorities(np.array([0, 5])) == pytest.approx([1.5 + 1e-6, 0.5 + 1e-6])
    with pytest.raises(ValueError, match="before the first agent transition"):
        buffer.add_demonstration_episode(np.stack([code(0), code(1)]), np.array([0]), np.array([0.0]), True, False)


def test_expert_labels_are_stored_with_transitions():
    buffer = code_buffer(20, prioritized=False, seed=0)
    buffer.add_demonstration_episode(np.stack([code(500 + i) for i in range(3)]), np.array([2, 1]),
                                     np.array([0.0, 2.5]), terminated=True, truncated=False)
    for step, label in enumerate([3, None, 0]):
        info = {} if label is None else {"expert_action": label}
        buffer.add(code(step)[None], code(step + 1)[None], np.array([1]), np.array([0.0]), np.array([step == 2]),
                   [info])
    batch = buffer._get_samples(np.arange(5))
    assert batch.expert_actions.tolist() == [2, 1, 3, -1, 0]  # demos: their own actions; -1: no label


@pytest.mark.slow
def test_margin_loss_applies_to_labelled_agent_transitions_only():
    class Labelled(GoalGridEnv):
        def step(self, action):
            label = goal_grid_expert(self, None, {})
            obs, reward, terminated, truncated, info = super().step(action)
            return obs, reward, terminated, truncated, {**info, "expert_action": label}

    for env, labelled in ((Labelled(), True), (GoalGridEnv(), False)):
        model = make_model(env, arch="compact", n_quantiles=4, margin_loss_weight=1.0, seed=0, **SMALL)
        model.learn(200)
        margin = model.logger.name_to_value["train/margin_loss"]
        assert (margin > 0) if labelled else (margin == 0)


def test_estimated_bytes_match_the_allocated_buffer():
    for size, envs in [(10, 1), (37, 2), (1000, 1)]:
        buffer = PrioritizedReplayBuffer(size, IMAGE_SPACE, ACTIONS, device="cpu", n_envs=envs)
        assert buffer.nbytes() == PrioritizedReplayBuffer.estimate_nbytes(size, IMAGE_SPACE, ACTIONS, envs)
    # The default buffer: one 48,400-byte slot per observation plus about 80 bytes.
    default = PrioritizedReplayBuffer.estimate_nbytes(DQNConfig().buffer_size, IMAGE_SPACE, ACTIONS)
    assert 48_400 < default / DQNConfig().buffer_size < 48_500


def test_demonstration_errors():
    buffer = code_buffer(6)
    with pytest.raises(ValueError, match="observations must have shape"):
        buffer.add_demonstration_episode(np.stack([code(0)]), np.array([0]), np.array([0.0]), True, False)
    with pytest.raises(ValueError, match="at least 2 must stay"):
        buffer.add_demonstration_episode(np.stack([code(i) for i in range(6)]), np.arange(5), np.zeros(5),
                                         True, False)
    with pytest.raises(ValueError, match="empty"):
        buffer.sample(4)
    with pytest.raises(ValueError, match="alpha"):
        code_buffer(6, alpha=2.0)
    with pytest.raises(ValueError, match="buffer_size"):
        code_buffer(1)
    with pytest.raises(ValueError, match="Box"):
        PrioritizedReplayBuffer(10, spaces.Dict({"a": CODE_SPACE}), spaces.Discrete(2))


def test_prefill_with_the_expert_on_goal_grid():
    model = make_model(GoalGridEnv(), arch="compact", n_quantiles=3, seed=0, **SMALL)
    counts = prefill_demonstrations(model.replay_buffer, GoalGridEnv(), goal_grid_expert, 100, seed=3)
    assert counts["transitions"] == 100 == model.replay_buffer.num_demonstrations
    # The expert walks the Manhattan distance (<= 8 < 20 steps): every whole episode reaches the goal.
    assert counts["terminated"] >= counts["episodes"] - 1 and counts["truncated"] == 0
    batch = model.replay_buffer._get_samples(np.arange(100))
    assert th.all(batch.is_demo == 1)
    assert float(batch.rewards.max()) == 2.5


# --------------------------------------------------------------------------- models


def test_config_validation_and_json_round_trip():
    config = DQNConfig(arch="compact", n_step=3, net_arch=[128])
    assert config.net_arch == (128,)
    assert DQNConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(ValueError, match="arch"):
        DQNConfig(arch="huge")
    with pytest.raises(ValueError, match="n_step"):
        DQNConfig(n_step=0)
    with pytest.raises(ValueError, match="gamma"):
        DQNConfig(gamma=1.5)
    with pytest.raises(ValueError, match="unknown DQNConfig fields"):
        DQNConfig.from_dict({"arch": "paper", "depth": 3})
    with pytest.raises(ValueError, match="unknown DQNConfig fields"):
        make_model(GoalGridEnv(), dueling_heads=2)
    model = make_model(GoalGridEnv(), config, n_quantiles=3, buffer_size=100)
    assert model.dqn_config == config.replace(n_quantiles=3, buffer_size=100)
    assert model.n_quantiles == 3 and model.replay_buffer.n_steps == 3 and model.replay_buffer.gamma == model.gamma
    assert model.policy.net_arch == [128]
    with pytest.raises(ValueError, match="gamma"):
        PaperQRDQN(DuelingQRDQNPolicy, GoalGridEnv(), gamma=0.9, buffer_size=100,
                   replay_buffer_class=PrioritizedReplayBuffer, replay_buffer_kwargs={"gamma": 0.5},
                   policy_kwargs=dict(features_extractor_class=CompactCNN, n_quantiles=3))


def test_policy_works_with_plain_sb3_contrib_qrdqn():
    model = QRDQN(DuelingQRDQNPolicy, GoalGridEnv(), buffer_size=100, learning_starts=10,
                  policy_kwargs=dict(features_extractor_class=CompactCNN, n_quantiles=3), seed=0)
    model.learn(24)
    assert model._n_updates > 0
    assert model.policy.quantile_net.value_net is not None


def test_weights_only_save_and_load_give_identical_greedy_actions(tmp_path):
    config = DQNConfig(arch="compact", n_quantiles=5, **SMALL)
    model = make_model(GoalGridEnv(), config, seed=1)
    model.learn(80)  # move the weights off their initialisation
    path = save_weights(model, tmp_path / "model.pt")
    (tmp_path / "config.json").write_text(json.dumps(config.to_dict()))

    state = th.load(path, weights_only=True)
    assert all(isinstance(v, th.Tensor) for v in state.values())
    rebuilt_config = DQNConfig.from_dict(json.loads((tmp_path / "config.json").read_text()))
    th.manual_seed(99)  # a different initialisation, overwritten by the weights
    policy = load_weights(build_policy(IMAGE_SPACE, ACTIONS, rebuilt_config), path)
    obs = observations_batch(7, 64)
    original, _ = model.policy.predict(obs, deterministic=True)
    loaded, _ = policy.predict(obs, deterministic=True)
    assert np.array_equal(original, loaded)
    with th.no_grad():
        assert th.equal(model.policy.quantile_net(th.as_tensor(obs)), policy.quantile_net(th.as_tensor(obs)))
        assert th.equal(policy.quantile_net_target(th.as_tensor(obs)), policy.quantile_net(th.as_tensor(obs)))


@pytest.mark.parametrize("arch", ["compact", "paper"])
def test_warm_start_with_an_added_input_channel_computes_the_same(tmp_path, arch):
    config = DQNConfig(arch=arch, n_quantiles=5, **SMALL)
    th.manual_seed(3)
    old = build_policy(IMAGE_SPACE, ACTIONS, config)
    path = save_weights(old, tmp_path / "old.pt")
    wider = spaces.Box(0, 255, (5, 110, 110), np.uint8)
    th.manual_seed(4)
    new = warm_start_weights(build_policy(wider, ACTIONS, config), path)
    first = new.quantile_net.features_extractor.cnn[0].weight
    assert first.shape[1] == 5 and th.count_nonzero(first[:, 4]) == 0
    frames = observations_batch(5, 8)
    extra = np.random.default_rng(6).integers(0, 256, size=(8, 1, 110, 110), dtype=np.uint8)
    with th.no_grad():
        before = old.quantile_net(th.as_tensor(frames))
        after = new.quantile_net(th.as_tensor(np.concatenate([frames, extra], axis=1)))
        target = new.quantile_net_target(th.as_tensor(np.concatenate([frames, extra], axis=1)))
    assert th.allclose(before, after, atol=1e-5) and th.equal(after, target)


def test_warm_start_refuses_other_shapes(tmp_path):
    config = DQNConfig(arch="compact", n_quantiles=5, **SMALL)
    path = save_weights(build_policy(IMAGE_SPACE, ACTIONS, config), tmp_path / "old.pt")
    with pytest.raises(ValueError, match="only a convolution's input channels may grow"):
        warm_start_weights(build_policy(IMAGE_SPACE, ACTIONS, config.replace(n_quantiles=7)), path)
    with pytest.raises(ValueError, match="do not match this network's"):
        warm_start_weights(build_policy(IMAGE_SPACE, ACTIONS, config.replace(dueling=False)), path)
    narrower = spaces.Box(0, 255, (3, 110, 110), np.uint8)
    with pytest.raises(ValueError, match="only a convolution's input channels may grow"):
        warm_start_weights(build_policy(narrower, ACTIONS, config), path)


def unloadable_weights(folder) -> dict:
    """Files named like weights that are not: text, a truncated save, an empty file, a bare tensor."""
    good = save_weights(build_policy(IMAGE_SPACE, ACTIONS, DQNConfig(arch="compact", n_quantiles=5, **SMALL)),
                        folder / "good.pt").read_bytes()
    files = {"text": b"not weights\n", "truncated": good[: len(good) // 2], "empty": b""}
    for name, data in files.items():
        (folder / f"{name}.pt").write_bytes(data)
    th.save(th.zeros(3), folder / "tensor.pt")
    return {name: folder / f"{name}.pt" for name in (*files, "tensor")}


def test_unloadable_weights_are_a_one_line_error_naming_the_file(tmp_path):
    policy = build_policy(IMAGE_SPACE, ACTIONS, DQNConfig(arch="compact", n_quantiles=5, **SMALL))
    for name, path in unloadable_weights(tmp_path).items():
        for load in (read_weights, lambda p: load_weights(policy, p), lambda p: warm_start_weights(policy, p)):
            with pytest.raises(ValueError) as info:
                load(path)
            message = str(info.value)
            assert message.startswith(f"{path}: ") and "\n" not in message, (name, message)
            expected = "not a state_dict of named tensors" if name == "tensor" else "not a weights file"
            assert expected in message, (name, message)
    with pytest.raises(ValueError, match="missing.pt: cannot read the weights file"):
        read_weights(tmp_path / "missing.pt")
    other = save_weights(build_policy(IMAGE_SPACE, ACTIONS, DQNConfig(arch="compact", n_quantiles=7, **SMALL)),
                         tmp_path / "other.pt")
    with pytest.raises(ValueError, match=r"other.pt: tensor .* has shape .*, this network needs"):
        load_weights(policy, other)  # another architecture: one line too, not torch's multi-line RuntimeError


@pytest.mark.slow
def test_training_smoke_every_extension_on():
    env = GoalGridEnv()
    model = make_model(env, arch="compact", n_quantiles=8, dueling=True, double_q=True, prioritized=True, n_step=3,
                       margin_loss_weight=1.0, demo_priority_bonus=0.5, seed=0, **SMALL)
    prefill_demonstrations(model.replay_buffer, GoalGridEnv(), goal_grid_expert, 60, seed=0)
    before = {k: v.clone() for k, v in model.policy.quantile_net.state_dict().items()}
    model.learn(300)
    buffer = model.replay_buffer
    assert model._n_updates >= 60
    assert np.isfinite(model.logger.name_to_value["train/loss"])
    assert model.logger.name_to_value["train/margin_loss"] >= 0
    assert 0.4 < buffer.beta <= 1.0
    priorities = buffer.tree.priorities(np.arange(buffer.size()))
    assert len(np.unique(priorities[priorities > 0])) > 10  # priorities were updated from losses
    assert buffer.num_demonstrations == 60 and buffer.size() == 360
    after = model.policy.quantile_net.state_dict()
    assert any(not th.equal(before[k], after[k]) for k in before)


@pytest.mark.slow
def test_training_smoke_every_extension_off():
    env = GoalGridEnv()
    model = make_model(env, arch="compact", n_quantiles=8, dueling=False, double_q=False, prioritized=False,
                       n_step=1, seed=0, **SMALL)
    model.learn(300)
    assert model._n_updates >= 60
    assert model.policy.quantile_net.value_net is None and not model.double_q
    assert model.logger.name_to_value["train/mean_is_weight"] == 1.0
    assert np.isfinite(model.logger.name_to_value["train/loss"])
    assert buffer_is_uniform(model.replay_buffer)


def test_training_smoke_vectorised_envs():
    from stable_baselines3.common.vec_env import DummyVecEnv

    env = DummyVecEnv([GoalGridEnv, GoalGridEnv])
    model = make_model(env, arch="compact", n_quantiles=4, n_step=2, seed=0, **SMALL)
    model.learn(160)
    assert model.replay_buffer.n_envs == 2 and model.replay_buffer.size() == 160
    assert model._n_updates > 0 and np.isfinite(model.logger.name_to_value["train/loss"])


def buffer_is_uniform(buffer: PrioritizedReplayBuffer) -> bool:
    priorities = buffer.tree.priorities(np.arange(buffer.buffer_size))
    return set(np.unique(priorities)) <= {0.0, 1.0}


# --------------------------------------------------------------------------- toy env


def test_goal_grid_env_api_and_determinism():
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    gym_check_env(GoalGridEnv(), skip_render_check=True)
    sb3_check_env(GoalGridEnv())
    first, second = GoalGridEnv(), GoalGridEnv()
    a, _ = first.reset(seed=4)
    b, _ = second.reset(seed=4)
    assert np.array_equal(a, b)
    for action in [0, 3, 1, 2, 2]:
        a, ra, *_ = first.step(action)
        b, rb, *_ = second.step(action)
        assert np.array_equal(a, b) and ra == rb
    # Expert: reaches the goal in exactly the Manhattan distance.
    env = GoalGridEnv()
    obs, info = env.reset(seed=11)
    distance, steps, terminated = info["distance"], 0, False
    assert distance > 0
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(goal_grid_expert(env, obs, info))
        steps += 1
    assert reward == 2.5 and steps == distance and info["distance"] == 0
    with pytest.raises(ValueError, match="action"):
        env.step(4)
