"""Training speed of the paper's DQN on CPU: env steps per second while learning, per architecture and setup.

For each architecture (``paper``: Table 1, ``compact``: ours), with every
extension on (dueling, double Q, prioritized replay; n-step 1) and
train_freq 4, batch 32, 1 gradient step:

1. fill the replay buffer with ``--warmup`` random steps (not timed);
2. time ``--steps`` env steps of ``learn`` (epsilon-greedy acting, one update
   every 4 steps), reported as env steps per second;
3. time one forward pass of a batch of 32 (no gradient), one greedy action for
   a single observation, and one full update (``train`` with 1 gradient step:
   sample, double-Q target, loss, backward, Adam, priority update).

The env is the real dispatching-agent env ``warehouse_marl/Dispatch-S2A3-v0``
(global view) when ``warehouse_marl.envs.dispatch`` imports, else the toy
``GoalGridEnv`` with the same observation shape; the output says which. A
third row, ``shipped``, times what trained the shipped models instead: the
``cpu`` recipe (compact net, egocentric ``des`` episodes on S2A4, the
planner's label on every step, margin loss, 3-step returns) with the route
(30 steps) and distance channels, a 6x110x110 observation. It
also reports the replay memory per transition and the buffer's add and sample
times. Torch's intra-op threads matter a lot on a shared 2-core machine
(two threads spin when the other core is busy): ``--threads`` sets them, and
the load average is printed.

Usage::

    python benchmarks/train_speed.py                 # 2000 timed steps per setup
    python benchmarks/train_speed.py --threads 1
    python benchmarks/train_speed.py --quick         # smoke test: 200 steps
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Sequence

import numpy as np

SETUPS = ("paper", "compact", "shipped")


def make_env():
    """The real dispatching-agent env if it imports, else the toy env; returns ``(env, description)``."""
    try:
        import gymnasium as gym

        import warehouse_marl.envs.dispatch  # noqa: F401  (registers the ids)

        return gym.make("warehouse_marl/Dispatch-S2A3-v0"), "warehouse_marl/Dispatch-S2A3-v0 (real env, global view)"
    except Exception as error:  # any failure of the env under construction: fall back, and say so
        from warehouse_marl.rl import GoalGridEnv

        return GoalGridEnv(), f"GoalGridEnv (toy env, same 4x110x110 observation; dispatch env failed: {error!r})"


def timed(function, repeats: int) -> float:
    """Mean seconds per call of ``function`` over ``repeats`` calls, after one untimed call."""
    function()
    start = time.perf_counter()
    for _ in range(repeats):
        function()
    return (time.perf_counter() - start) / repeats


def make_setup(setup: str):
    """The env and the model settings of one row; returns ``(env, config, overrides)`` for ``make_model``.

    ``paper`` and ``compact`` are that architecture with every extension on (n-step 1) on :func:`make_env`'s
    env; ``shipped`` is the cpu recipe with the route and distance channels, as the shipped models were trained.
    """
    if setup == "shipped":
        from warehouse_marl.rl.recipes import TrainConfig
        from warehouse_marl.rl.wrappers import training_env

        config = TrainConfig.for_recipe("cpu", scenario="S2A4", route_horizon=30, distance_channel=True)
        return training_env(config, labels=True), config.dqn, {}
    env, _ = make_env()
    return env, None, {"arch": setup}


def measure(setup: str, steps: int, warmup: int, repeats: int) -> dict[str, float | int | str]:
    """Time learning, forward passes and one update for one setup.

    Args:
        setup: ``"paper"``, ``"compact"`` or ``"shipped"`` (see :func:`make_setup`).
        steps: Timed env steps of ``learn``.
        warmup: Random steps that fill the buffer first (not timed).
        repeats: Calls per micro-timing.

    Returns:
        A row of the results table.
    """
    import torch as th

    from warehouse_marl.rl import make_model

    env, config, overrides = make_setup(setup)
    model = make_model(env, config, buffer_size=max(4 * (steps + warmup), 10_000), learning_starts=warmup,
                       train_freq=4, batch_size=32, gradient_steps=1, seed=0, **overrides)
    model.learn(warmup)  # random actions, no updates yet
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    learn_s = time.perf_counter() - start

    batch = model.replay_buffer.sample(32)
    net = model.policy.quantile_net
    with th.no_grad():
        forward = timed(lambda: net(batch.observations), repeats)
    single = batch.observations[0].numpy()
    act = timed(lambda: model.policy.predict(single, deterministic=True), repeats)
    update = timed(lambda: model.train(gradient_steps=1, batch_size=32), repeats)
    return {
        "setup": setup,
        "obs": "x".join(map(str, env.observation_space.shape)),
        "params": sum(p.numel() for p in net.parameters()),
        "updates": model._n_updates,
        "steps_per_s": steps / learn_s,
        "forward_ms": forward * 1e3,
        "act_ms": act * 1e3,
        "update_ms": update * 1e3,
    }


def replay_numbers(repeats: int) -> dict[str, float]:
    """Bytes per transition of the default buffer (computed, not allocated) and add/sample times."""
    from gymnasium import spaces

    from warehouse_marl.rl import DQNConfig, PrioritizedReplayBuffer

    observation_space = spaces.Box(0, 255, (4, 110, 110), np.uint8)
    action_space = spaces.Discrete(4)
    config = DQNConfig()
    total = PrioritizedReplayBuffer.estimate_nbytes(config.buffer_size, observation_space, action_space)
    slot_bytes = int(np.prod(observation_space.shape))
    row_bytes = total / config.buffer_size - slot_bytes

    # Timings on a buffer of 20,000 slots (the sum tree is 18 levels deep at 200,000, 15 here).
    buffer = PrioritizedReplayBuffer(20_000, observation_space, action_space, device="cpu",
                                     **config.replay_buffer_kwargs(), seed=0)
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, size=(64, 1, 4, 110, 110), dtype=np.uint8)
    count = [0]

    def add() -> None:
        """One step of a 30-step episode, as SB3's loop adds it."""
        i = count[0] % 63
        done = count[0] % 30 == 29
        buffer.add(frames[i], frames[i + 1], np.array([1]), np.array([0.0]), np.array([done]), [{}])
        count[0] += 1

    add_first_s = timed(add, 4000)  # first fill: every slot is a fresh page of memory
    add_s = timed(add, 20_000)  # the ring wrapped: pages already resident
    sample_s = timed(lambda: buffer.sample(32), repeats * 5)
    update_s = timed(lambda: buffer.update_priorities(rng.integers(0, buffer.size(), 32), rng.random(32)),
                     repeats * 5)
    return {
        "buffer_size": config.buffer_size,
        "buffer_gb": total / 1e9,
        "slot_bytes": slot_bytes,
        "row_bytes": row_bytes,
        "per_transition_l30": slot_bytes * (1 + 1 / 30) + row_bytes,
        "sb3_default_per_transition": 2 * slot_bytes + 8 + 3 * 4,
        "add_first_us": add_first_s * 1e6,
        "add_us": add_s * 1e6,
        "sample_ms": sample_s * 1e3,
        "update_priorities_ms": update_s * 1e3,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=2000, help="timed env steps of learning per setup")
    parser.add_argument("--warmup", type=int, default=1000, help="random steps that fill the buffer first")
    parser.add_argument("--repeats", type=int, default=20, help="calls per micro-timing")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    parser.add_argument("--setup", choices=SETUPS, action="append",
                        help="setups to time, repeatable: paper, compact (Table 1's net, ours), shipped (the shipped "
                        "models' recipe; see above); default: all three")
    parser.add_argument("--quick", action="store_true", help="smoke test: 200 steps, 200 warm-up, 3 repeats")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps, args.warmup, args.repeats = 200, 200, 3
    for name in ("steps", "warmup", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1")

    import torch as th

    if args.threads is not None:
        if args.threads < 1:
            parser.error("--threads must be >= 1")
        th.set_num_threads(args.threads)
    _, env_name = make_env()
    print(f"Env: {env_name}")
    print(f"torch {th.__version__}, {th.get_num_threads()} intra-op threads, {os.cpu_count()} CPUs, "
          f"load average at start {os.getloadavg()[0]:.2f}")
    print(f"paper, compact: every extension on (dueling, double Q, prioritized replay, n-step 1); shipped: the cpu "
          f"recipe with the route and distance channels (also 3-step returns, expert labels, margin loss); "
          f"train_freq 4, batch 32, 1 gradient step; {args.warmup} random warm-up steps, then {args.steps} timed "
          f"steps.\n")

    rows = [measure(setup, args.steps, args.warmup, args.repeats) for setup in (args.setup or SETUPS)]
    header = f"{'setup':<8} {'obs':>9} {'params':>10} {'updates':>8} {'env steps/s':>12} {'fwd B=32 ms':>12} " \
             f"{'act B=1 ms':>11} {'update ms':>10}"
    print(header)
    print("-" * len(header))
    for row in rows:
        print(f"{row['setup']:<8} {row['obs']:>9} {row['params']:>10,} {row['updates']:>8} "
              f"{row['steps_per_s']:>12.1f} {row['forward_ms']:>12.2f} {row['act_ms']:>11.2f} "
              f"{row['update_ms']:>10.1f}")

    replay = replay_numbers(args.repeats)
    print(f"\nReplay memory (default DQNConfig: {replay['buffer_size']:,} slots of 4x110x110 uint8, "
          f"{replay['buffer_gb']:.2f} GB):")
    print(f"  per observation slot {replay['slot_bytes']:,} B + per-transition arrays and sum tree "
          f"{replay['row_bytes']:.1f} B")
    print(f"  per transition with 30-step episodes {replay['per_transition_l30']:,.0f} B "
          f"(SB3's default layout: {replay['sb3_default_per_transition']:,} B)")
    print(f"  add {replay['add_first_us']:.1f} us while first filling, {replay['add_us']:.1f} us after; "
          f"sample(32) {replay['sample_ms']:.2f} ms, update_priorities(32) {replay['update_priorities_ms']:.3f} ms")
    decision = paper_dqn_decision_times(args.repeats)
    if decision:
        print("\npaper-dqn decision time (the shipped model, live requests of STD replications on dev seeds):")
        for name, row in decision.items():
            print(f"  {name}: {row['ms']:.1f} ms per decision (mean over {row['n']}), "
                  f"{row['steps']:.1f} rollout steps per decision")
    print(f"\nload average at end {os.getloadavg()[0]:.2f}")
    return 0


def paper_dqn_decision_times(replications: int) -> dict:
    """Mean wall time of one ``paper-dqn`` decision per scenario (empty if no model is shipped)."""
    import time

    from warehouse_marl.core.dispatch_state import task_at_agent
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.seeds import seeds_for
    from warehouse_marl.policies import make_policy
    from warehouse_marl.policies.paper_dqn import models_dir

    out = {}
    policy = make_policy("paper-dqn")
    std = make_policy("std")
    for name in ("S1A2", "S2A3", "S2A4"):
        scenario = get_scenario(name)
        if not (models_dir() / scenario.load_map().name / "model.pt").is_file():
            continue
        spent, count, steps = 0.0, 0, 0
        for seed in seeds_for(scenario.id, "dev", min(replications, 5)):
            sim = scenario.simulation(seed)
            while sim.request is not None:
                request = sim.request
                if task_at_agent(request) is None:
                    start = time.perf_counter()
                    info = policy.model_for(request).rollout(request)
                    spent += time.perf_counter() - start
                    count += 1
                    steps += info["steps"]
                sim.dispatch(std(request))
        out[name] = {"ms": 1000 * spent / max(count, 1), "n": count, "steps": steps / max(count, 1)}
    return out


if __name__ == "__main__":
    sys.exit(main())
