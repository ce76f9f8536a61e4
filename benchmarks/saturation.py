"""The saturation curve on S2 with 4 AMRs: throughput and mean flow time against offered load, per dispatcher.

The config: map S2, 4 AMRs, the v0 traffic rules, Poisson arrivals, horizon 5,000, warm-up 500, the oldest 32
unassigned tasks visible (S2A4-P85-v0's, at other rates).

Offered load. ``rho = rate * S / num_amrs``, where ``S`` is STD's mean service time per task (steps from a
task's dispatch to its delivery: what the utilisation counts as busy), estimated once before the sweep from STD
runs at a low rate (``--calibration-rate``, 0.015 tasks a step by default, about 0.3 of the fleet) on
``--calibration-seeds`` dev seeds of their own: the mean over every task dispatched in the window and
delivered. The sweep's rates are ``rho * num_amrs / S`` for rho in ``--loads``. STD's service time shrinks as
the load grows (more visible tasks, nearer pickups), so rho = 1 is not yet where STD saturates.

For each load and each dispatcher (``std``, ``fcfs``, ``std-age``, ``rollout``: those the policy registry has;
a missing one is named and skipped) the same ``--seeds`` dev seeds (``--rollout-seeds`` for rollout, which is
slow on the Python engine) are run: common random numbers, every dispatcher and load meets the same task
locations in the same order and the same starts. Printed: mean throughput (deliveries per 1,000 steps in the
window) and mean flow time with 95 % t intervals, utilisation, and the mean per-seed lower bound on the flow
time (:mod:`warehouse_marl.core.lifelong_bounds`). Drawn (``--out``): a two-panel PNG, throughput against load
with the offered rate ``y = 1000 * rate`` and mean flow time against load (log scale) with the bound.

Every replication runs on the Python engine (``Simulation``): the compiled one does not take lifelong configs.

Usage::

    python benchmarks/saturation.py --out docs/lifelong_saturation.png [--seeds 20] [--rollout-seeds 5]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

NUM_AMRS = 4
POLICIES = ("std", "fcfs", "std-age", "rollout")
SEED_NAME = "S2A4-saturation"


def base_config():
    """S2A4-P85-v0's config without its rate (any Poisson rate is set per load)."""
    from warehouse_marl.core.config import SimConfig, TaskStream
    from warehouse_marl.core.scenarios import V0_TRAFFIC

    return SimConfig(num_amrs=NUM_AMRS, traffic=V0_TRAFFIC, stream=TaskStream("poisson", rate=0.01), horizon=5000,
                     warmup=500, max_visible=32)


def with_rate(config, rate: float):
    """``config`` with Poisson arrivals at ``rate`` tasks a step."""
    from warehouse_marl.core.config import TaskStream

    return config.replace(stream=TaskStream("poisson", rate=float(rate)))


def mean_service_time(wmap, config, seeds) -> tuple[float, int]:
    """STD's mean steps from dispatch to delivery over the tasks dispatched in the window and delivered, pooled
    over ``seeds``; and how many tasks that mean is over."""
    from warehouse_marl.core.sim import Simulation

    spans = []
    for seed in seeds:
        sim = Simulation(wmap, config, seed=seed)
        sim.run_std()
        dispatch, delivery = sim.dispatch_time[: sim.revealed], sim.delivery_time[: sim.revealed]
        done = (dispatch >= config.warmup) & (delivery >= 0)
        spans.append(delivery[done] - dispatch[done])
    spans = np.concatenate(spans)
    return float(spans.mean()), len(spans)


def interval(values) -> tuple[float, float]:
    """Mean and half-width of its 95 % t interval (0 for a single value)."""
    from warehouse_marl.evaluation.stats import mean, sample_std, t_quantile

    values = [float(v) for v in values]
    if len(values) < 2:
        return mean(values), 0.0
    return mean(values), t_quantile(0.975, len(values) - 1) * sample_std(values) / math.sqrt(len(values))


def run_one(wmap, config, seed: int, name: str):
    """One replication's lifelong measures under the registered policy ``name`` (STD by its fast path)."""
    from warehouse_marl.core.sim import Simulation
    from warehouse_marl.policies.registry import make_policy

    sim = Simulation(wmap, config, seed=seed)
    metrics = sim.run_std() if name == "std" else sim.run(make_policy(name))
    return metrics.lifelong


def plot(rows, loads, offered, bounds, out: str) -> None:
    """The two panels: throughput against load with ``y = offered``, mean flow time (log) with the bound."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    left.plot(loads, offered, "k--", lw=1, label="offered (1000 x rate)")
    names = list(dict.fromkeys(r["policy"] for r in rows))
    for i, name in enumerate(names):
        mine = [r for r in rows if r["policy"] == name]
        x = np.array([r["load"] for r in mine]) + (i - (len(names) - 1) / 2) * 0.006
        n = mine[0]["n"]
        label = f"{name} (N={n})"
        left.errorbar(x, [r["tp"] for r in mine], yerr=[r["tp_hw"] for r in mine], marker="o", ms=4, capsize=2,
                      label=label)
        right.errorbar(x, [r["flow"] for r in mine], yerr=[r["flow_hw"] for r in mine], marker="o", ms=4, capsize=2,
                       label=label)
    right.plot(loads, bounds, "k:", lw=1.2, label="lower bound (per seed, mean)")
    left.set_xlabel("offered load rho = rate x S / AMRs")
    left.set_ylabel("throughput (deliveries / 1,000 steps)")
    left.set_title("Throughput")
    right.set_xlabel("offered load rho = rate x S / AMRs")
    right.set_ylabel("mean flow time (steps, log)")
    right.set_yscale("log")
    right.set_title("Mean flow time")
    for ax in (left, right):
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("S2, 4 AMRs, Poisson arrivals, horizon 5,000, warm-up 500, 32 visible (95% t intervals)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def main() -> None:
    """Calibrate the service time, sweep the loads, print the table, draw the figure."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20, help="dev seeds per load for std, fcfs and std-age")
    parser.add_argument("--rollout-seeds", type=int, default=5, help="dev seeds per load for rollout (0: skip it)")
    parser.add_argument("--loads", default="0.5,0.6,0.7,0.8,0.9,1.0,1.1", help="offered loads rho, comma separated")
    parser.add_argument("--calibration-rate", type=float, default=0.015,
                        help="the low Poisson rate at which STD's mean service time is estimated")
    parser.add_argument("--calibration-seeds", type=int, default=10, help="dev seeds of the service-time estimate")
    parser.add_argument("--policies", default=",".join(POLICIES), help="registered policy names, comma separated")
    parser.add_argument("--out", default="lifelong_saturation.png", help="where the PNG goes")
    args = parser.parse_args()

    from tqdm import tqdm

    from warehouse_marl.core.lifelong_bounds import flow_bound
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.seeds import seeds_for
    from warehouse_marl.policies.registry import policy_names

    wmap = get_scenario("S2A4-P85-v0").load_map()
    base = base_config()
    loads = [float(v) for v in args.loads.split(",")]
    known = set(policy_names())
    policies = []
    for name in args.policies.split(","):
        if name not in known:
            print(f"note: policy {name!r} is not registered here; skipped")
        elif name == "rollout" and args.rollout_seeds <= 0:
            print("note: rollout skipped (--rollout-seeds 0)")
        else:
            policies.append(name)

    start = time.time()
    calibration = seeds_for(SEED_NAME + "-calibration", "dev", args.calibration_seeds)
    service, count = mean_service_time(wmap, with_rate(base, args.calibration_rate), calibration)
    print(f"STD's mean service time S = {service:.2f} steps (dispatch to delivery; {count} tasks, "
          f"{len(calibration)} dev seeds at rate {args.calibration_rate})")
    seeds = seeds_for(SEED_NAME, "dev", max(args.seeds, args.rollout_seeds))
    per_policy = {name: seeds[: args.rollout_seeds if name == "rollout" else args.seeds] for name in policies}
    total = len(loads) * (sum(len(s) for s in per_policy.values()) + args.seeds)
    rows, offered, bounds = [], [], []
    with tqdm(total=total, desc="replications", unit="run") as bar:
        for load in loads:
            rate = load * NUM_AMRS / service
            config = with_rate(base, rate)
            offered.append(1000 * rate)
            bound_values = []
            for seed in seeds[: args.seeds]:
                bound_values.append(flow_bound(config, wmap, seed).mean)
                bar.update()
            bounds.append(float(np.mean(bound_values)))
            for name in policies:
                measures = []
                for seed in per_policy[name]:
                    measures.append(run_one(wmap, config, seed, name))
                    bar.update()
                tp, tp_hw = interval([m.throughput for m in measures])
                flow, flow_hw = interval([m.flow_mean for m in measures])
                rows.append({"load": load, "rate": rate, "policy": name, "n": len(measures), "tp": tp,
                             "tp_hw": tp_hw, "flow": flow, "flow_hw": flow_hw,
                             "util": float(np.mean([m.utilisation for m in measures])),
                             "backlog": float(np.mean([m.backlog for m in measures])), "bound": bounds[-1]})

    print()
    header = (f"{'load':>5} {'rate':>7} {'offered':>8} {'policy':>8} {'N':>3} {'throughput':>15} "
              f"{'flow_mean':>17} {'bound':>6} {'util':>5} {'backlog':>7}")
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['load']:5.2f} {r['rate']:7.4f} {1000 * r['rate']:8.2f} {r['policy']:>8} {r['n']:3d} "
              f"{r['tp']:7.2f} +- {r['tp_hw']:5.2f} {r['flow']:8.1f} +- {r['flow_hw']:6.1f} {r['bound']:6.1f} "
              f"{r['util']:5.3f} {r['backlog']:7.1f}")
    print(f"\n(throughput: deliveries per 1,000 steps in the window; offered = 1000 x rate; flow_mean in steps, "
          f"open tasks censored at the horizon; +- is the 95% t half-width over the seeds; bound: the mean of the "
          f"per-seed lower bounds on flow_mean; {time.time() - start:.0f} s)")
    plot(rows, loads, offered, bounds, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
