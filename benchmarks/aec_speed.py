"""Decisions per second of the PettingZoo AEC and Parallel envs, per scenario and observation type.

Each replication is played through ``warehouse_marl.envs.aec.env`` (the wrapped env users get) with
uniformly random valid actions (a seeded generator over the action mask), calling ``last()`` (so building an
observation) at every turn, as a learner would. A *decision* is a step of a live agent; the dead-agent steps
at the end are not counted but their time is. The ``parallel`` rows play the same through
``warehouse_marl.envs.parallel.parallel_env`` (features observations): a decision is an acting agent's action, and
every agent's observation is built at every epoch, as a Parallel learner gets them. For reference, the ``core``
rows run the same random dispatching on the bare simulation (no observations, no PettingZoo), so the difference
is the env's overhead.

Every row runs both ways, in alternating rounds (the best round is printed): ``python``, the pure-Python
simulation (``WAREHOUSE_MARL_JIT=0``), and ``compiled``, the compiled replication the envs drive where numba is
installed (:class:`warehouse_marl.core.compiled.CompiledRun`). Both play the same replications with the same
choices; each env is warmed up with one replication first (the compiled kernels load from numba's cache then).

Usage::

    python benchmarks/aec_speed.py                 # every scenario, 50 replications each, 3 rounds
    python benchmarks/aec_speed.py --replications 200 --scenario S2A4 --rounds 5
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from warehouse_marl.core.compiled import CompiledRun
from warehouse_marl.core.scenarios import get_scenario, scenario_ids
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.envs.aec import OBS_TYPES
from warehouse_marl.envs.aec import env as make_env
from warehouse_marl.envs.parallel import parallel_env

WAYS = ("python", "compiled")


def play_aec(env, seeds) -> tuple[int, float]:
    """``(decisions, seconds)`` over the replications of ``seeds`` through the AEC env ``env``."""
    rng = np.random.default_rng(0)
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


def play_parallel(env, seeds) -> tuple[int, float]:
    """``(decisions, seconds)`` over the replications of ``seeds`` through the Parallel env ``env``."""
    rng = np.random.default_rng(0)
    decisions = 0
    started = time.perf_counter()
    for seed in seeds:
        observations, infos = env.reset(seed=int(seed))
        while env.agents:
            actions = {}
            for agent in env.agents:
                valid = np.flatnonzero(observations[agent]["action_mask"])
                actions[agent] = int(valid[rng.integers(len(valid))])
                decisions += infos[agent]["acting"]
            observations, _, _, _, infos = env.step(actions)
    return decisions, time.perf_counter() - started


def play_core(scenario, seeds, compiled: bool) -> tuple[int, float]:
    """``(decisions, seconds)`` for random dispatching on the bare simulation, or on its compiled run."""
    rng = np.random.default_rng(0)
    decisions = 0
    started = time.perf_counter()
    for seed in seeds:
        sim = scenario.simulation(int(seed))
        run = CompiledRun(sim) if compiled else sim
        while run.requesting_amr is not None:
            ids = np.flatnonzero(run.assigned < 0)
            run.dispatch(int(ids[rng.integers(len(ids))]))
            decisions += 1
    return decisions, time.perf_counter() - started


def set_way(way: str) -> None:
    os.environ["WAREHOUSE_MARL_JIT"] = "1" if way == "compiled" else "0"


def bench(name: str, seeds, rounds: int) -> list[tuple[str, str, int, float]]:
    """``(row, way, decisions, best seconds)`` for every row of one scenario."""
    scenario = get_scenario(name)
    envs = {obs_type: make_env(name, obs_type=obs_type) for obs_type in OBS_TYPES}
    rows = {f"aec {obs_type}": (lambda s, e=env: play_aec(e, s)) for obs_type, env in envs.items()}
    parallel = parallel_env(name)
    rows["parallel features"] = lambda s: play_parallel(parallel, s)
    rows["core"] = lambda s: play_core(scenario, s, os.environ["WAREHOUSE_MARL_JIT"] == "1")
    for way in WAYS:  # warm-up: first uses, the kernels' cache loads
        set_way(way)
        for play in rows.values():
            play(seeds[:1])
    best: dict[tuple[str, str], tuple[int, float]] = {}
    for _ in range(rounds):
        for label, play in rows.items():
            for way in WAYS:
                set_way(way)
                decisions, seconds = play(seeds)
                key = (label, way)
                if key not in best or seconds < best[key][1]:
                    best[key] = (decisions, seconds)
    os.environ.pop("WAREHOUSE_MARL_JIT")
    return [(label, way, *best[label, way]) for label in rows for way in WAYS]


def main(argv=None) -> None:
    """Print one row per (scenario, env and observation, way), with the compiled/python ratio."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="all", help="a scenario id or name, or 'all' (default)")
    parser.add_argument("--replications", type=int, default=50, help="replications per row and round (dev seeds)")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds; the best is printed")
    args = parser.parse_args(argv)
    names = scenario_ids() if args.scenario == "all" else [get_scenario(args.scenario).id]
    print(f"Random valid actions, one process, Python {platform.python_version()}; {args.replications} "
          f"replications (dev seeds) per row, best of {args.rounds} alternating rounds")
    header = (f"{'scenario':<9} {'row':<17} {'way':<8} {'decisions':>9} {'time (s)':>8} {'decisions/s':>11} "
              f"{'us/decision':>11} {'compiled/python':>15}")
    print(header)
    print("-" * len(header))
    for name in names:
        rows = bench(name, seeds_for(name, "dev", args.replications), args.rounds)
        python_time = {label: seconds for label, way, _, seconds in rows if way == "python"}
        for label, way, decisions, seconds in rows:
            ratio = f"x{python_time[label] / seconds:.2f}" if way == "compiled" else ""
            print(f"{name:<9} {label:<17} {way:<8} {decisions:>9} {seconds:>8.3f} {decisions / seconds:>11,.0f} "
                  f"{1e6 * seconds / decisions:>11.1f} {ratio:>15}")


if __name__ == "__main__":
    main()
