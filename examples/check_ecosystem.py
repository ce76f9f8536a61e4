"""The rows of ``docs/ecosystem.md``'s table that need no training library, checked in one run.

What it shows, one row each (``--rows`` picks; a row whose library is missing is reported as skipped):

* ``pettingzoo``: PettingZoo's ``api_test`` and ``seed_test`` on the AEC env, ``parallel_api_test`` and
  ``parallel_seed_test`` on the Parallel env, ``ClipRewardV1`` / ``ClipRewardParallelV1`` over them, and the
  ``OrderEnforcingWrapper`` that ``warehouse_marl.env`` returns (a step before the reset is refused).
* ``sb3``: Stable-Baselines3 on the dispatching-agent Gymnasium env: ``make_vec_env`` with a
  ``SubprocVecEnv``, a hundred steps of sb3-contrib's ``QRDQN`` and of ``PPO``, and a short video from
  ``VecVideoRecorder`` (needs the render extra's moviepy).
* ``play``: ``gymnasium.utils.play.play`` on the dispatching-agent env with its ``get_keys_to_action`` (arrow
  keys), on SDL's dummy video driver; a callback closes the window after a few frames.
* ``ray``: Ray core (``pip install ray``): replications as ``ray.remote`` tasks equal
  ``evaluate(..., workers=1)`` seed by seed, and an actor holding an env plays STD to the core's result.

Install: the package with ``[rl,render]`` and, for the last row, ``[ray]`` (``[test]`` has them all).

Run::

    python examples/check_ecosystem.py
    python examples/check_ecosystem.py --rows pettingzoo,play
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import warehouse_marl  # also registers the Gymnasium ids (gymnasium.make in the play row)

ROWS = ("pettingzoo", "sb3", "play", "ray")
NEEDS = {"pettingzoo": "pettingzoo", "sb3": "sb3_contrib", "play": "pygame", "ray": "ray"}
"""The module each row needs."""


def check_pettingzoo(scenario: str) -> str:
    """PettingZoo's API and seed tests, ClipReward on both envs, OrderEnforcing on ``env()``."""
    from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test
    from pettingzoo.utils.wrappers import ClipRewardParallelV1, ClipRewardV1

    api_test(warehouse_marl.env(scenario=scenario), num_cycles=200)
    seed_test(lambda: warehouse_marl.env(scenario=scenario), num_cycles=200)
    parallel_api_test(warehouse_marl.parallel_env(scenario=scenario), num_cycles=200)
    parallel_seed_test(lambda: warehouse_marl.parallel_env(scenario=scenario), num_cycles=200)
    api_test(ClipRewardV1(warehouse_marl.env(scenario=scenario), min_reward=-0.05, max_reward=0.0), num_cycles=100)
    parallel_api_test(ClipRewardParallelV1(warehouse_marl.parallel_env(scenario=scenario), min_reward=-0.05,
                                           max_reward=0.0), num_cycles=100)
    env = warehouse_marl.env(scenario=scenario)
    try:
        env.step(0)
    except AssertionError as error:  # PettingZoo's OrderEnforcingWrapper asserts the call order
        refused = str(error)
        assert "reset" in refused, refused
    else:
        raise AssertionError("step() before reset() was not refused")
    return f"api_test, seed_test, parallel_api_test, parallel_seed_test, ClipReward (both) passed; " \
           f"OrderEnforcing refused a step before reset ({refused!r})"


def check_sb3(scenario: str) -> str:
    """``make_vec_env`` + SubprocVecEnv, QRDQN and PPO for a hundred steps or so, and VecVideoRecorder."""
    from sb3_contrib import QRDQN
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecVideoRecorder

    env_id = f"warehouse_marl.envs:warehouse_marl/Dispatch-{scenario}-v0"  # imports the package in each process
    venv = make_vec_env(env_id, n_envs=2, seed=2**31, vec_env_cls=SubprocVecEnv, env_kwargs={"view": "egocentric"})
    qrdqn = QRDQN("CnnPolicy", venv, buffer_size=500, learning_starts=64, batch_size=16, train_freq=8,
                  policy_kwargs={"n_quantiles": 10}, device="cpu", seed=0)
    qrdqn.learn(128)
    ppo = PPO("CnnPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, device="cpu", seed=0)
    ppo.learn(64)
    venv.close()
    with tempfile.TemporaryDirectory() as folder:
        video = make_vec_env(env_id, n_envs=1, seed=2**31,
                             env_kwargs={"view": "egocentric", "render_mode": "rgb_array"})
        video = VecVideoRecorder(video, folder, record_video_trigger=lambda step: step == 0, video_length=20)
        video.reset()
        for _ in range(25):
            video.step(np.array([video.action_space.sample()]))
        video.close()
        files = sorted(Path(folder).glob("*.mp4"))
        assert files and files[0].stat().st_size > 0, "VecVideoRecorder wrote no video"
        name, size = files[0].name, files[0].stat().st_size
    return f"make_vec_env(SubprocVecEnv x2); QRDQN {qrdqn.num_timesteps} steps, PPO {ppo.num_timesteps} steps; " \
           f"VecVideoRecorder wrote {name} ({size} bytes)"


def check_play(scenario: str) -> str:
    """``gymnasium.utils.play.play`` with the env's own keys, closed by a callback after a few frames."""
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import gymnasium
    import pygame
    from gymnasium.utils.play import play

    env = gymnasium.make(f"warehouse_marl/Dispatch-{scenario}-v0", render_mode="rgb_array")
    frames = []

    def stop_after_a_few(obs_t, obs_tp1, action, reward, terminated, truncated, info):
        frames.append(action)
        if len(frames) == 5:
            pygame.event.post(pygame.event.Event(pygame.QUIT))

    play(env, fps=1000, noop=0, callback=stop_after_a_few)  # keys_to_action=None: play asks the env
    return f"play() ran {len(frames)} steps with the env's keys ({len(env.get_wrapper_attr('get_keys_to_action')())} " \
           "bindings: arrows and WASD)"


def check_ray(scenario: str) -> str:
    """Replications as Ray tasks equal ``evaluate(workers=1)``; an actor holding an env plays STD like the core."""
    import ray

    from warehouse_marl import get_scenario, make_policy
    from warehouse_marl.evaluation import evaluate, seeds_for

    seeds = seeds_for(scenario, "dev", 5)

    @ray.remote
    def replication(seed: int) -> dict:
        return get_scenario(scenario).run(make_policy("std"), seed=seed).summary()

    @ray.remote
    class EnvActor:
        """Holds an AEC env; plays STD through it."""

        def __init__(self):
            self.env = warehouse_marl.env(scenario=scenario)

        def play_std(self, seed: int) -> dict:
            env, policy = self.env, make_policy("std")
            env.reset(seed=seed)
            for agent in env.agent_iter():
                _, _, terminated, truncated, _ = env.last()
                env.step(None if terminated or truncated else policy(env.unwrapped.request))
            metrics = env.unwrapped.final_metrics()
            return {key: metrics[key] for key in ("traffic", "distance", "makespan", "mft")}

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)  # never a running cluster
    try:
        remote = ray.get([replication.remote(seed) for seed in seeds])
        actor = EnvActor.remote()
        through_actor = ray.get([actor.play_std.remote(seed) for seed in seeds])
    finally:
        ray.shutdown()
    local = evaluate([scenario], ["std"], len(seeds), seed_set="dev", workers=1, progress=False)
    rows = local[0]["policies"]["std"]["per_replication"]
    for seed, a, b, row in zip(seeds, remote, through_actor, rows, strict=True):
        expected = {key: row[key] for key in ("traffic", "distance", "makespan", "mft")}
        assert row["seed"] == seed and a == expected and b == expected, (seed, a, b, expected)
    return f"{len(seeds)} dev seeds: ray.remote replications == an actor's env == evaluate(workers=1), seed by seed"


CHECKS = {"pettingzoo": check_pettingzoo, "sb3": check_sb3, "play": check_play, "ray": check_ray}


def main(argv: Sequence[str] | None = None) -> dict[str, str]:
    """Run the rows; returns ``{row: what it printed}`` (``"skipped: ..."`` when its library is missing)."""
    parser = argparse.ArgumentParser(description="Check the library rows of docs/ecosystem.md that need no trainer.")
    parser.add_argument("--rows", default=",".join(ROWS), help=f"comma-separated subset of {','.join(ROWS)}")
    parser.add_argument("--scenario", default="S1A2", help="scenario id or name (default: S1A2, the smallest)")
    args = parser.parse_args(argv)
    rows = [row.strip() for row in args.rows.split(",") if row.strip()]
    unknown = sorted(set(rows) - set(ROWS))
    if unknown:
        parser.error(f"unknown rows {unknown}; choose from {ROWS}")
    out = {}
    for row in rows:
        if importlib.util.find_spec(NEEDS[row]) is None:
            out[row] = f"skipped: {NEEDS[row]} is not installed"
        else:
            out[row] = CHECKS[row](args.scenario)
        print(f"{row}: {out[row]}")
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
