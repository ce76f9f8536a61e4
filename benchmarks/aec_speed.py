"""Decisions per second of the PettingZoo AEC and Parallel envs, per scenario and observation type.

Each replication is played through ``warehouse_marl.envs.aec.env`` (the wrapped env users get) with
uniformly random valid actions (a seeded generator over the action mask), calling ``last()`` (so building an
observation) at every turn, as a learner would. A *decision* is a step of a live agent; the dead-agent steps
at the end are not counted but their time is. For reference, the ``core only`` rows run the same random
dispatching on the bare :class:`~warehouse_marl.core.Simulation` (no observations, no PettingZoo), so the
difference is the env's overhead. The ``parallel`` rows play the same through
``warehouse_marl.envs.parallel.parallel_env`` (features observations): a decision is an acting agent's action, and
every agent's observation is built at every epoch, as a Parallel learner gets them.

Usage::

    python benchmarks/aec_speed.py                 # every scenario, 50 replications each
    python benchmarks/aec_speed.py --replications 200 --scenario S2A4
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from warehouse_marl.core.scenarios import get_scenario, scenario_ids
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.envs.aec import OBS_TYPES
from warehouse_marl.envs.aec import env as make_env
from warehouse_marl.envs.parallel import parallel_env


def bench_env(scenario: str, obs_type: str, seeds) -> tuple[int, float]:
    """``(decisions, seconds)`` over the replications of ``seeds`` through the AEC env."""
    env = make_env(scenario, obs_type=obs_type)
    rng = np.random.default_rng(0)
    env.reset(seed=int(seeds[0]))  # warm caches (route table, first-use allocations)
    decisions = 0
    started = time.perf_counter()
    for seed in seeds:
        env.reset(seed=int(seed))
        for _ in env.agent_iter():
            obs, _, terminated, truncated, _ = env.last()
            if terminated or truncated:
                env.step(None)
                continue
            valid = np.flatnonzero(obs["action_mask"])
            env.step(int(valid[rng.integers(len(valid))]))
            decisions += 1
    return decisions, time.perf_counter() - started


def bench_parallel(scenario: str, seeds) -> tuple[int, float]:
    """``(decisions, seconds)`` over the replications of ``seeds`` through the Parallel env (features)."""
    env = parallel_env(scenario)
    rng = np.random.default_rng(0)
    env.reset(seed=int(seeds[0]))
    decisions = 0
    started = time.perf_counter()
    for seed in seeds:
        _, infos = env.reset(seed=int(seed))
        while env.agents:
            actions = {}
            for agent in env.agents:
                valid = np.flatnonzero(infos[agent]["action_mask"])
                actions[agent] = int(valid[rng.integers(len(valid))])
                decisions += infos[agent]["acting"]
            _, _, _, _, infos = env.step(actions)
    return decisions, time.perf_counter() - started


def bench_core(scenario: str, seeds) -> tuple[int, float]:
    """``(decisions, seconds)`` for random dispatching on the bare simulation."""
    sc = get_scenario(scenario)
    rng = np.random.default_rng(0)
    decisions = 0
    started = time.perf_counter()
    for seed in seeds:
        sim = sc.simulation(int(seed))
        while sim.request is not None:
            ids = sim.request.tasks.ids
            sim.dispatch(int(ids[rng.integers(len(ids))]))
            decisions += 1
    return decisions, time.perf_counter() - started


def main(argv=None) -> None:
    """Print one row per (scenario, observation type) and a core-only row per scenario."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="all", help="a scenario id or name, or 'all' (default)")
    parser.add_argument("--replications", type=int, default=50, help="replications per row (dev seeds)")
    args = parser.parse_args(argv)
    names = scenario_ids() if args.scenario == "all" else [get_scenario(args.scenario).id]
    print(f"AEC env, random valid actions, one process, Python {platform.python_version()}; "
          f"{args.replications} replications (dev seeds) per row")
    header = (f"{'scenario':<9} {'observation':<11} {'decisions':>9} {'time (s)':>8} {'decisions/s':>11} "
              f"{'us/decision':>11}")
    print(header)
    print("-" * len(header))
    for name in names:
        seeds = seeds_for(name, "dev", args.replications)
        rows = [(obs_type, *bench_env(name, obs_type, seeds)) for obs_type in OBS_TYPES]
        rows.append(("parallel", *bench_parallel(name, seeds)))
        rows.append(("core only", *bench_core(name, seeds)))
        for label, decisions, seconds in rows:
            print(f"{name:<9} {label:<11} {decisions:>9} {seconds:>8.3f} {decisions / seconds:>11.0f} "
                  f"{1e6 * seconds / decisions:>11.1f}")


if __name__ == "__main__":
    main()
