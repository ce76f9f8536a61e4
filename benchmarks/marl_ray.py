"""The learned dispatchers' expensive parts on Ray against one process: PPO sampling (``train-marl``'s shards)
and rollout labelling (``train-dispatcher``'s jobs), with the results checked equal.

* **PPO sampling**: the paper recipe's network (untrained), ``--rollouts`` rollouts of ``n_steps`` decisions
  from a :class:`~warehouse_marl.rl.marl_collect.ShardedSampler` of 2 shards, run one after another in this
  process, then as Ray tasks.
* **Rollout labelling**: ``--label-seeds`` training seeds of S2A4 labelled by the rollout teacher
  (``label_replications``, jobs of ten seeds), in this process, then as Ray tasks.

Ray is a local instance with ``--cpus`` CPUs (default 2: this machine's), started before the clock runs; the
first Ray round is timed too (its workers import torch then), and a second round shows the steady state.

Usage::

    python benchmarks/marl_ray.py                 # 3 rollouts of 2,048 decisions, 40 labelled seeds
"""

from __future__ import annotations

import argparse
import time

import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import training_seeds
from warehouse_marl.evaluation.backends import RayBackend, RayPool, ray_session
from warehouse_marl.policies import make_policy
from warehouse_marl.policies.models import shipped_models_dir
from warehouse_marl.rl.distill_data import label_replications
from warehouse_marl.rl.distill_pool import WorkerPool, chunks
from warehouse_marl.rl.marl import _Spaces, input_stats, make_sampler, make_sharded_sampler
from warehouse_marl.rl.marl_collect import TorchBatchPolicy
from warehouse_marl.rl.marl_config import MarlConfig
from warehouse_marl.rl.marl_policy import CandidatePolicy, policy_kwargs
from warehouse_marl.rl.marl_ppo import MarlPPO


def _sampling(mapper, policy, config: MarlConfig, rollouts: int) -> tuple[float, list]:
    sampler = make_sharded_sampler(config, [get_scenario(s) for s in config.scenarios], 123, mapper)
    started = time.perf_counter()
    reps = [sampler.collect(policy, config.n_steps) for _ in range(rollouts)]
    return time.perf_counter() - started, [(r.seed, r.metrics["makespan"], [s[2] for s in r.steps[0]])
                                            for part in reps for r in part]


def _labelling(pool, seeds: int) -> tuple[float, list]:
    scenario = get_scenario("S2A4")
    jobs = [(scenario, 0, chunk, make_policy("rollout"), None, 1.0, k, None)
            for k, chunk in enumerate(chunks(training_seeds(seeds, start=777_000), 10))]
    started = time.perf_counter()
    parts = pool.map(label_replications, jobs)
    return time.perf_counter() - started, [(p.choices.tolist(), p.costs.round(6).tolist()) for p in parts]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rollouts", type=int, default=3, help="PPO rollouts timed per row (default: 3)")
    parser.add_argument("--label-seeds", type=int, default=40, help="training seeds labelled per row (default: 40)")
    parser.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray instance (default: 2)")
    args = parser.parse_args()
    th.set_num_threads(1)
    recipe = MarlConfig.load(shipped_models_dir("ippo") / "paper" / "recipe.json")
    config = MarlConfig(**{**recipe.to_dict(), "shards": 2})
    scenarios = [get_scenario(s) for s in config.scenarios]
    sampler = make_sampler(config, scenarios, 0)
    stats, layout = input_stats(sampler, 200, seed=0), sampler.layout
    model = MarlPPO(CandidatePolicy, DummyVecEnv([lambda: _Spaces(layout)]),
                    policy_kwargs=policy_kwargs(layout, config.hidden, "ippo", stats), seed=0, device="cpu")
    policy = TorchBatchPolicy(model.policy)
    local = WorkerPool(1)
    rows = [("PPO sampling", f"{args.rollouts} x {config.n_steps} decisions", *_sampling(local.map, policy, config,
                                                                                     args.rollouts))]
    rows.append(("rollout labelling", f"{args.label_seeds} seeds of S2A4", *_labelling(local, args.label_seeds)))
    import ray

    ray.init(address="local", num_cpus=args.cpus, include_dashboard=False, logging_level="WARNING")
    with ray_session(RayBackend()):
        pool = RayPool(RayBackend(), "benchmark")
        ray_rows = []
        for round_ in (1, 2):
            ray_rows.append(("PPO sampling", round_, *_sampling(pool.map, policy, config, args.rollouts)))
            ray_rows.append(("rollout labelling", round_, *_labelling(pool, args.label_seeds)))
    ray.shutdown()
    print(f"1 process against a local Ray instance of {args.cpus} CPUs (wall seconds; torch 1 thread a process)")
    print(f"  {'work':18s} {'size':26s} {'1 process':>10s} {'Ray round 1':>12s} {'Ray round 2':>12s} "
          f"{'speed-up':>9s} {'equal':>6s}")
    for name, size, seconds, result in rows:
        first, second = (r for r in ray_rows if r[0] == name)
        equal = first[3] == result and second[3] == result
        print(f"  {name:18s} {size:26s} {seconds:10.1f} {first[2]:12.1f} {second[2]:12.1f} "
              f"{seconds / second[2]:8.2f}x {equal!s:>6s}")


if __name__ == "__main__":
    main()
