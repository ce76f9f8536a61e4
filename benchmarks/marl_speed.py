"""Where IPPO's and MAPPO's training time goes: decisions per CPU second of the AEC env alone, of the training
sampler with one env and with a vector of envs, and the time of one PPO update.

All in this process, one torch thread, CPU time (``time.process_time``), so the rates are per core:

* ``AEC env, random``: the PettingZoo AEC env stepped with random valid actions and its own ``"features"``
  observation (``env.last()``), nothing else: the env's own speed.
* ``sampler, N envs``: the training sampler (:class:`~warehouse_marl.rl.marl_collect.VectorSampler`): each
  decision's candidate rows (:class:`~warehouse_marl.envs.candidates.CandidateEncoder`), the global state
  (MAPPO) and one batched policy call for the N envs' pending decisions. ``N = 1`` is the one-env path.
* ``PPO update``: ``MaskablePPO.train()`` on one full rollout buffer (the recipe's ``n_steps``, ``n_epochs``,
  ``batch_size``), and the share of a training iteration spent sampling.

Usage::

    python benchmarks/marl_speed.py                       # S2A4, MAPPO's network, 4,000 decisions a row
    python benchmarks/marl_speed.py --algo ippo --decisions 8000
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import TRAINING_SEED_BASE
from warehouse_marl.envs.aec import WarehouseAecEnv
from warehouse_marl.policies.models import shipped_models_dir
from warehouse_marl.rl.marl import _Spaces, input_stats, make_sampler
from warehouse_marl.rl.marl_collect import TorchBatchPolicy
from warehouse_marl.rl.marl_config import MarlConfig
from warehouse_marl.rl.marl_policy import CandidatePolicy, policy_kwargs
from warehouse_marl.rl.marl_ppo import MarlPPO


def aec_rate(scenario_id: str, decisions: int) -> float:
    """Decisions per CPU second of the bare AEC env with random valid actions."""
    env = WarehouseAecEnv(scenario_id, reward="makespan")
    rng = np.random.default_rng(0)
    done, seed = 0, 0
    started = time.process_time()
    while done < decisions:
        env.reset(seed=TRAINING_SEED_BASE + seed)
        seed += 1
        for agent in env.agent_iter():
            obs, _, terminated, truncated, _ = env.last()
            if terminated or truncated:
                env.step(None)
                continue
            env.step(int(rng.choice(np.flatnonzero(obs["action_mask"]))))
            done += 1
    return done / (time.process_time() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="S2A4-v0", help="scenario id (default: S2A4-v0)")
    parser.add_argument("--algo", choices=("ippo", "mappo"), default="mappo",
                        help="whose network and observation (default: mappo, which also encodes the state)")
    parser.add_argument("--decisions", type=int, default=4000, help="decisions per measured row (default: 4000)")
    parser.add_argument("--envs", default="1,4,12,32", help="vector sizes to time (default: 1,4,12,32)")
    args = parser.parse_args()
    th.set_num_threads(1)
    recipe = MarlConfig.load(shipped_models_dir(args.algo) / "paper" / "recipe.json")
    scenario = get_scenario(args.scenario)
    print(f"{args.scenario}, {args.algo}'s network (hidden {recipe.hidden}), one torch thread, CPU time; "
          f"{args.decisions} decisions a row")
    base = aec_rate(args.scenario, args.decisions)
    print(f"  {'path':28s} {'decisions/s':>12s} {'x AEC env':>10s}")
    print(f"  {'AEC env, random':28s} {base:12.0f} {1.0:10.2f}")
    config = MarlConfig(algo=args.algo, scenarios=(scenario.id,), hidden=recipe.hidden, num_envs=1)
    sampler = make_sampler(config, [scenario], seed_start=0)
    stats = input_stats(sampler, 200, seed=0)
    layout = sampler.layout
    model = MarlPPO(CandidatePolicy, DummyVecEnv([lambda: _Spaces(layout)]), n_steps=recipe.n_steps,
                    batch_size=recipe.batch_size, n_epochs=recipe.n_epochs, gamma=recipe.gamma,
                    policy_kwargs=policy_kwargs(layout, recipe.hidden, args.algo, stats), seed=0, device="cpu")
    rates = {}
    for n in (int(v) for v in args.envs.split(",")):
        sampler = make_sampler(MarlConfig(**{**config.to_dict(), "num_envs": n}), [scenario], seed_start=1000)
        started = time.process_time()
        reps = sampler.collect(TorchBatchPolicy(model.policy), args.decisions)
        rates[n] = sum(r.decisions for r in reps) / (time.process_time() - started)
        print(f"  {f'sampler, {n} envs':28s} {rates[n]:12.0f} {rates[n] / base:10.2f}")
    model.sampler = make_sampler(MarlConfig(**{**config.to_dict(), "num_envs": 12}), [scenario], seed_start=5000)
    started = time.process_time()
    model.learn(total_timesteps=recipe.n_steps)
    collect_and_train = time.process_time() - started
    started = time.process_time()
    model.train()
    update = time.process_time() - started
    print(f"  PPO update ({recipe.n_steps} decisions, {recipe.n_epochs} epochs, minibatch {recipe.batch_size}): "
          f"{update:.2f} s; sampling is {1 - update / collect_and_train:.0%} of a training iteration "
          f"({collect_and_train:.1f} s)")
    best = max(rates, key=rates.get)
    print(f"  vector path: x{rates[best] / rates[min(rates)]:.2f} the one-env sampler ({best} envs), "
          f"x{rates[best] / base:.2f} the bare AEC env")


if __name__ == "__main__":
    main()
