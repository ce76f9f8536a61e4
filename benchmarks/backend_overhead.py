"""The Ray backend's overhead against the process pool, on this machine.

Measures, in one run (so the ratios compare like with like on a shared machine):

1. Ray's start and stop: ``ray.init`` of a local instance, and ``ray.shutdown``;
2. N trivial tasks (``int()``) through :func:`warehouse_marl.evaluation.backends.run_tasks`, the path every
   evaluate task takes (the node's version check included): the wall time per task, which is the backend's
   overhead per task with nothing to do;
3. N STD replications on S1A2 (dev seeds) through ``evaluate``: ``workers=1``, ``workers=K`` and
   ``backend="ray"`` (all CPUs of the local instance), their results compared (they must be equal);
4. a submission's policy file (``leaderboard/baselines/std.py``) on the same seeds, once and three times over,
   through the harness: ``run_policy_file`` with K workers, and
   :func:`~warehouse_marl.evaluation.backends.run_policy_file_on_ray` (one policy host per CPU), results
   compared. The slope between the two sizes is the cost of a replication, the rest the start (workers, hosts).

The overhead per task is the wall-time difference per task times the CPUs: the CPU time the backend adds per task.
Steps 2-4 run inside one Ray session (its start is step 1's, paid once per command).

Usage::

    python benchmarks/backend_overhead.py [--tasks 1000] [--replications 100] [--workers 2] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.evaluation import Limits, backends, evaluate, run_policy_file

STD_FILE = ROOT / "leaderboard" / "baselines" / "std.py"


def best(fn, rounds: int) -> tuple[float, list[float], object]:
    """The best wall time of ``rounds`` calls of ``fn``, every time, and the last result."""
    times, result = [], None
    for _ in range(rounds):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), times, result


def fmt(times: list[float]) -> str:
    return ", ".join(f"{t:.2f}" for t in times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=1000, help="trivial tasks (default: 1000)")
    parser.add_argument("--replications", type=int, default=100, help="STD replications on S1A2 (default: 100)")
    parser.add_argument("--workers", type=int, default=2, help="the process pool's workers (default: 2)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds per measurement, best kept (default: 3)")
    args = parser.parse_args()
    ray = backends.import_ray()
    print(f"Python {sys.version.split()[0]}, Ray {ray.__version__}, {os.cpu_count()} CPUs; best of {args.rounds}")

    start = time.perf_counter()
    ray.init(include_dashboard=False, logging_level="WARNING")
    init_s = time.perf_counter() - start
    cpus = backends.cluster_cpus(ray)
    backend = backends.RayBackend()
    try:
        # a first task starts the workers: not counted below
        backends.run_tasks(backend, int, [()] * cpus, [("-", "-", 0)] * cpus, progress=False)
        n = args.tasks
        trivial, trivial_all, _ = best(
            lambda: backends.run_tasks(backend, int, [()] * n, [("-", "-", 0)] * n, progress=False), args.rounds)

        scenario = get_scenario("S1A2")
        r = args.replications
        one, one_all, a = best(lambda: evaluate([scenario], ["std"], r, "dev", 1, progress=False), args.rounds)
        pool, pool_all, b = best(lambda: evaluate([scenario], ["std"], r, "dev", args.workers, progress=False),
                                 args.rounds)
        on_ray, ray_all, c = best(lambda: evaluate([scenario], ["std"], r, "dev", progress=False, backend=backend),
                                  args.rounds)
        assert a == b == c, "the backends disagree"

        seeds = list(seeds_for(scenario.id, "dev", r))
        limits = Limits(decision_s=30.0, setup_s=120.0, total_s=3600.0)
        harness = {}  # (backend, repeats) -> (best, all, result)
        for repeats in (1, 3):  # the seeds once and three times: the slope is the cost per replication
            jobs = [seeds * repeats]
            harness["pool", repeats] = best(
                lambda jobs=jobs: run_policy_file(STD_FILE, [scenario], jobs, None, args.workers, limits,
                                                  progress=False),
                args.rounds)
            harness["ray", repeats] = best(
                lambda jobs=jobs: backends.run_policy_file_on_ray(backend, STD_FILE, [scenario], jobs, None, limits,
                                                                  progress=False), args.rounds)
            assert harness["pool", repeats][2].per_replication == harness["ray", repeats][2].per_replication, \
                "the harness's numbers differ on Ray"
        assert [row["makespan"] for row in harness["pool", 1][2].per_replication[0]] == [
            row["makespan"] for row in a[0]["policies"]["std"]["per_replication"]]
        hosts = harness["ray", 1][2].workers
    finally:
        start = time.perf_counter()
        ray.shutdown()
        shutdown_s = time.perf_counter() - start

    print(f"Ray local instance ({cpus} CPUs): ray.init {init_s:.2f} s, ray.shutdown {shutdown_s:.2f} s")
    print(f"{n} trivial tasks on Ray: {trivial:.2f} s ({fmt(trivial_all)}): {1e3 * trivial / n:.2f} ms a task "
          f"wall, {1e3 * trivial * cpus / n:.2f} ms of CPU a task")
    print(f"{r} STD replications, S1A2 (dev seeds), evaluate:")
    print(f"  workers=1            {one:6.2f} s ({fmt(one_all)}): {1e3 * one / r:.2f} ms a replication")
    print(f"  workers={args.workers:<12} {pool:6.2f} s ({fmt(pool_all)})")
    print(f"  backend=ray          {on_ray:6.2f} s ({fmt(ray_all)}): ray / workers={args.workers} "
          f"{on_ray / pool:.2f}x, overhead {1e3 * (on_ray - pool) * cpus / r:.2f} ms of CPU a task")
    print("the same seeds through the submission harness (leaderboard/baselines/std.py), once and three times:")
    slope = {}
    for way, what in (("pool", f"run_policy_file, {args.workers} workers"), ("ray", f"on Ray, {hosts} policy hosts")):
        t1, all1, _ = harness[way, 1]
        t3, all3, _ = harness[way, 3]
        slope[way] = (t3 - t1) / (2 * r)
        print(f"  {what:<30} {r} reps {t1:6.2f} s ({fmt(all1)}), {3 * r} reps {t3:6.2f} s ({fmt(all3)}): "
              f"{1e3 * slope[way]:.2f} ms a replication, {t1 - r * slope[way]:.2f} s to start")
    print(f"  on Ray / pool, a replication: {slope['ray'] / slope['pool']:.2f}x; overhead "
          f"{1e3 * (slope['ray'] - slope['pool']) * cpus:.2f} ms of CPU a task")
    print("results identical: evaluate on all three, the harness on both")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
