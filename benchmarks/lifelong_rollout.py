"""The lifelong baselines: rollout's CPU time per decision, and mean flow time against STD (dev seeds).

1. **quality**: ``std``, ``fcfs``, ``std-age`` and ``rollout`` on the first ``--seeds`` dev seeds of an
   S2A4-P85-like config (map S2, 4 AMRs, Poisson arrivals at 0.047 a step, horizon 5,000, warm-up 500, the
   oldest 32 unassigned tasks visible): mean flow time (the scenario's primary measure), p95 flow time,
   utilisation, and each policy's paired difference in mean flow time against STD (95 % t interval).
2. **rollout speed**: CPU ms per ``rollout`` decision (``time.process_time`` around each call): median, p99
   and max over every decision of the quality runs, and over the decisions that forked (two or more
   candidates; a single visible task is dispatched without look-ahead).
3. **W500**: the same on the 500 x 500 ft example map with 50 AMRs (Poisson at ``--w500-rate``, 100 tasks
   visible, horizon 5,000): STD runs to the warm-up, then ``rollout`` answers the next ``--w500-decisions``
   decisions (or until ``--w500-seconds`` of CPU time are spent), timed one by one; STD's utilisation on the
   same seed is printed next to the rate.

Which engine the continuations run on is printed: the compiled one (``StdContinuations``) where it runs the
replication (numba, ``WAREHOUSE_MARL_JIT`` not 0, a dense route table: not W500's), else forks on the Python
engine; a short untimed replication first compiles the kernel. ``--tune`` instead prints what the defaults were
chosen from, on training seeds (never the dev or official ones): ``std-age``'s flow time per age cap, and
rollout's per ``lifelong_candidates``, with the mean and the worst seed's paired difference against STD.

Usage::

    python benchmarks/lifelong_rollout.py                 # 10 dev seeds, 300 W500 decisions (a few minutes)
    python benchmarks/lifelong_rollout.py --quick         # smoke test: 1 seed, a short horizon, 5 W500 decisions
    python benchmarks/lifelong_rollout.py --tune           # std-age on 60 training seeds, rollout on 10
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

S2_RATE = 0.047
AGE_CAPS = (150, 200, 300, 400, 500, 700, 1000)
CANDIDATE_COUNTS = (2, 4, 8, 16)


def s2_config(horizon: int = 5000, warmup: int = 500):
    """The S2A4-P85-like config: S2's v0 rules and fleet, Poisson arrivals at :data:`S2_RATE`."""
    from warehouse_marl.core.config import TaskStream
    from warehouse_marl.core.scenarios import get_scenario

    base = get_scenario("S2A4-v0").config
    return base.replace(stream=TaskStream("poisson", rate=S2_RATE), horizon=horizon, warmup=warmup, max_visible=32)


def w500_config(rate: float, horizon: int = 5000, warmup: int = 500):
    """The W500 example's fleet (50 AMRs) with Poisson arrivals at ``rate`` and 100 visible tasks."""
    from warehouse_marl.core.config import TaskStream
    from warehouse_marl.core.scenarios import get_scenario

    base = get_scenario("W500A50-v0").config
    return base.replace(stream=TaskStream("poisson", rate=rate), horizon=horizon, warmup=warmup, max_visible=100)


def engine_of(wmap, config) -> str:
    """Where a rollout's continuations run for ``config``: ``"compiled"`` or ``"python (why)"``."""
    from warehouse_marl.core.compiled import CompiledRun
    from warehouse_marl.core.sim import Simulation

    sim = Simulation(wmap, config, seed=0)
    why = CompiledRun.unsupported(sim)
    return "compiled" if why is None else f"python ({why})"


class Timed:
    """Wraps a policy: the CPU seconds of each decision and whether it had two or more visible tasks."""

    def __init__(self, policy):
        self.policy, self.seconds, self.forked = policy, [], []

    def reset(self, rng) -> None:
        """Reset the wrapped policy."""
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset(rng)

    def __call__(self, request):
        start = time.process_time()
        choice = self.policy(request)
        self.seconds.append(time.process_time() - start)
        self.forked.append(len(request.tasks) > 1)
        return choice


def percentiles_ms(seconds) -> str:
    """``median / p99 / max`` in ms, or ``-`` without values."""
    if not len(seconds):
        return "-"
    ms = np.asarray(seconds) * 1e3
    return f"{np.median(ms):.1f} / {np.percentile(ms, 99):.1f} / {ms.max():.1f}"


def speed_rows(label: str, timed: Timed) -> list[str]:
    """Two table rows: every decision, and the forking ones."""
    seconds, forked = np.asarray(timed.seconds), np.asarray(timed.forked, bool)
    return [f"| {label} | all | {len(seconds)} | {percentiles_ms(seconds)} |",
            f"| {label} | forked (>= 2 visible) | {int(forked.sum())} | {percentiles_ms(seconds[forked])} |"]


def quality(seeds, horizon: int, warmup: int) -> Timed:
    """Section 1: prints the table; returns rollout's timings (section 2)."""
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.sim import Simulation
    from warehouse_marl.evaluation.stats import paired_difference
    from warehouse_marl.policies import make_policy

    wmap, config = get_scenario("S2A4-v0").load_map(), s2_config(horizon, warmup)
    print(f"S2A4-P85-like: rate {S2_RATE}, horizon {config.horizon}, warm-up {config.warmup}, "
          f"max_visible {config.max_visible}; {len(seeds)} dev seeds; rollout engine: {engine_of(wmap, config)}")
    Simulation(wmap, s2_config(300, 0), seeds[0]).run(make_policy("rollout"))  # warm-up: compiles the kernel, if any
    timed = Timed(make_policy("rollout"))
    results = {}
    for name in ("std", "fcfs", "std-age", "rollout"):
        start = time.process_time()
        runs = [Simulation(wmap, config, seed).run(timed if name == "rollout" else make_policy(name)).lifelong
                for seed in seeds]
        results[name] = (runs, time.process_time() - start)
    std_flow = [m.flow_mean for m in results["std"][0]]
    print("\n| policy | flow_mean | flow_p95 | utilisation | vs STD: flow_mean diff [95 % CI] | % | CPU s |")
    print("|---|---|---|---|---|---|---|")
    for name, (runs, cpu) in results.items():
        flow = [m.flow_mean for m in runs]
        row = (f"| {name} | {statistics.mean(flow):.2f} | {statistics.mean(m.flow_p95 for m in runs):.1f} | "
               f"{statistics.mean(m.utilisation for m in runs):.3f} | ")
        if name == "std":
            row += "- | - |"
        else:
            d = paired_difference(flow, std_flow)
            ci = f" [{d.ci_low:+.2f}, {d.ci_high:+.2f}]" if len(seeds) > 1 else ""
            row += f"{d.mean:+.2f}{ci} | {100 * d.mean / statistics.mean(std_flow):+.1f} |"
        print(row + f" {cpu:.1f} |")
    return timed


def w500(seed: int, rate: float, decisions: int, seconds: float, horizon: int, warmup: int) -> Timed:
    """Section 3: STD to the warm-up, then rollout for ``decisions`` decisions; returns the timings."""
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.sim import Simulation
    from warehouse_marl.policies import make_policy

    wmap, config = get_scenario("W500A50-v0").load_map(), w500_config(rate, horizon, warmup)
    start = time.process_time()
    std = Simulation(wmap, config, seed).run_std().lifelong
    std_cpu = time.process_time() - start
    print(f"\nW500, 50 AMRs: rate {rate}, horizon {config.horizon}, max_visible {config.max_visible}, seed {seed}; "
          f"STD utilisation {std.utilisation:.3f}, flow_mean {std.flow_mean:.1f}, backlog {std.backlog} "
          f"({std_cpu:.0f} CPU s); rollout engine: {engine_of(wmap, config)}")
    sim, timed = Simulation(wmap, config, seed), Timed(make_policy("rollout"))
    while sim.request is not None and sim.time < config.warmup:
        sim.dispatch(sim.std_choice())
    spent = time.process_time()
    while sim.request is not None and len(timed.seconds) < decisions and time.process_time() - spent < seconds:
        sim.dispatch(timed(sim.request))
    print(f"rollout answered {len(timed.seconds)} decisions from t = {config.warmup} to t = {sim.time} "
          f"(cap: {decisions} decisions or {seconds:.0f} CPU s)")
    return timed


def tune(seeds, rollout_seeds) -> None:
    """``--tune``: the defaults' grids on training seeds: mean flow time, and the paired difference against STD
    (mean, and the worst seed's)."""
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.sim import Simulation
    from warehouse_marl.policies.lookahead import Rollout
    from warehouse_marl.policies.rules import AgeCappedSTD

    wmap, config = get_scenario("S2A4-v0").load_map(), s2_config()
    std = {s: Simulation(wmap, config, s).run_std().lifelong for s in seeds}
    print(f"S2A4-P85-like; std-age on {len(seeds)} training seeds, rollout on the first {len(rollout_seeds)}")
    print("\n| policy | setting | seeds | flow_mean | flow_p95 | diff vs STD | worst seed's diff |\n|---|---|---|---|---|---|---|")

    def row(policy: str, setting: str, runs: dict) -> None:
        diffs = [m.flow_mean - std[s].flow_mean for s, m in runs.items()]
        print(f"| {policy} | {setting} | {len(runs)} | {np.mean([m.flow_mean for m in runs.values()]):.2f} | "
              f"{np.mean([m.flow_p95 for m in runs.values()]):.1f} | {np.mean(diffs):+.2f} | {max(diffs):+.1f} |",
              flush=True)

    row("std", "-", std)
    for cap in AGE_CAPS:
        row("std-age", f"max_age={cap}", {s: Simulation(wmap, config, s).run(AgeCappedSTD(cap)).lifelong for s in seeds})
    for k in CANDIDATE_COUNTS:
        row("rollout", f"lifelong_candidates={k}",
            {s: Simulation(wmap, config, s).run(Rollout(lifelong_candidates=k)).lifelong for s in rollout_seeds})


def main(argv=None) -> None:
    """Command line: see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="dev seeds of the S2 config (default 10)")
    parser.add_argument("--w500-rate", type=float, default=0.12,
                        help="W500 Poisson rate, tasks a step (default 0.12: STD about 85 %% busy; 0.5 saturates it)")
    parser.add_argument("--w500-decisions", type=int, default=300, help="W500 rollout decisions timed (default 300)")
    parser.add_argument("--w500-seconds", type=float, default=900.0,
                        help="stop the W500 sample after this many CPU seconds (default 900)")
    parser.add_argument("--no-w500", action="store_true", help="skip the W500 section")
    parser.add_argument("--quick", action="store_true", help="smoke test: 1 seed, horizon 1,000, 5 W500 decisions")
    parser.add_argument("--tune", action="store_true", help="print the defaults' grids on training seeds instead")
    parser.add_argument("--tune-seeds", type=int, default=60, help="training seeds for --tune's std-age (default 60)")
    parser.add_argument("--tune-rollout-seeds", type=int, default=10,
                        help="training seeds for --tune's rollout (default 10)")
    args = parser.parse_args(argv)
    from warehouse_marl.core.seeds import seeds_for, training_seeds

    if args.tune:
        tune(list(training_seeds(args.tune_seeds)), list(training_seeds(args.tune_rollout_seeds)))
        return
    horizon, warmup = (1000, 200) if args.quick else (5000, 500)
    seeds = seeds_for("S2A4-P85-v0", "dev", 1 if args.quick else args.seeds)
    timed = quality(seeds, horizon, warmup)
    print("\nrollout CPU ms per decision (median / p99 / max)\n\n| config | decisions | count | ms |\n|---|---|---|---|")
    for row in speed_rows("S2A4-P85-like", timed):
        print(row)
    if not args.no_w500:
        w = w500(seeds[0], args.w500_rate, 5 if args.quick else args.w500_decisions, args.w500_seconds,
                 horizon, warmup)
        print("\n| config | decisions | count | ms |\n|---|---|---|---|")
        for row in speed_rows(f"W500A50, rate {args.w500_rate}", w):
            print(row)


if __name__ == "__main__":
    main()
