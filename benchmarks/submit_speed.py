"""Submission scoring speed: ``std.py`` run through the submission harness, and its cost per decision.

The harness keeps the simulator in the parent and sends each dispatch request to the policy's worker over a
pipe (the map and route table by reference), so every decision costs a round trip. This measures:

1. the wall time of :func:`warehouse_marl.evaluation.run_policy_file` on ``leaderboard/baselines/std.py``
   over S1A2, S2A3 and S2A4, 100 official seeds each (300 replications), with ``--workers`` workers
   (workers' start included, as ``submit`` pays it);
2. the same replications in one process without a harness (``Simulation.run`` with STD), for scale;
3. one request's round trip parent -> worker -> parent in microseconds: pickling with the registry pickler,
   the pipe both ways, unpickling and freezing in the worker, the (trivial) policy, the reply.

To compare with the harness that ran the whole replication in the worker (up to commit 5bcaee4), run this
file with ``PYTHONPATH`` pointing at a checkout of that commit: step 1 uses only ``run_policy_file``'s public
arguments (from ``warehouse_marl.evaluation.sandbox`` there), and step 3 is skipped where
``warehouse_marl.evaluation.wire`` does not exist::

    git worktree add /tmp/before 5bcaee4
    PYTHONPATH=/tmp/before python benchmarks/submit_speed.py
    python benchmarks/submit_speed.py

Usage::

    python benchmarks/submit_speed.py [--workers 2] [--replications 100] [--rounds 3]
"""

from __future__ import annotations

import argparse
import importlib.util
import multiprocessing
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STD_FILE = ROOT / "leaderboard" / "baselines" / "std.py"


def _echo_worker(conn, scenarios) -> None:
    """Answer requests as the harness's worker does (unpickle, freeze, choose), without a policy file."""
    import pickle

    from warehouse_marl.evaluation import wire

    for scenario in scenarios:
        wire.register_map(scenario.load_map())
    frozen = wire.registered()
    while True:
        message = pickle.loads(conn.recv_bytes())
        if message is None:
            return
        request = message[1]
        wire.freeze_arrays(request, frozen)
        plain = wire.plain_choice(int(request.tasks.ids[0]))
        conn.send_bytes(pickle.dumps(("choice", plain, "0 (int)", 0), protocol=pickle.HIGHEST_PROTOCOL))


def round_trip_us(scenarios, samples: int = 2000) -> dict[str, float]:
    """Median and mean microseconds of one request's round trip (requests taken from real replications)."""
    from warehouse_marl.evaluation import wire

    requests = []
    for scenario in scenarios:
        sim = scenario.simulation(1)
        while sim.request is not None and len(requests) < samples * (scenarios.index(scenario) + 1) // len(scenarios):
            requests.append(sim.request)
            sim.dispatch(int(sim.request.tasks.ids[0]))
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    process = ctx.Process(target=_echo_worker, args=(child, scenarios), daemon=True)
    process.start()
    child.close()
    times, sizes = [], []
    for request in requests * 3:
        start = time.perf_counter()
        data = wire.dumps_request(("decide", request))
        parent.send_bytes(data)
        wire.choice_from_plain(wire.loads_plain(parent.recv_bytes())[1])
        times.append(time.perf_counter() - start)
        sizes.append(len(data))
    parent.send_bytes(wire.dumps_request(None))
    process.join(5)
    return {"median_us": 1e6 * statistics.median(times), "mean_us": 1e6 * statistics.fmean(times),
            "bytes": statistics.median(sizes)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--replications", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()

    import warehouse_marl
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.evaluation import seeds_for
    from warehouse_marl.policies import make_policy

    try:
        from warehouse_marl.evaluation import run_policy_file
    except ImportError:  # a checkout from before the harness's modules (see above): it is in sandbox.py there
        from warehouse_marl.evaluation.sandbox import run_policy_file

    scenarios = [get_scenario(name) for name in ("S1A2", "S2A3", "S2A4")]
    seeds = [seeds_for(s.id, "official", args.replications) for s in scenarios]
    print(f"package: {Path(warehouse_marl.__file__).parent}")
    walls = []
    for _ in range(args.rounds):
        start = time.perf_counter()
        result = run_policy_file(STD_FILE, scenarios, seeds, workers=args.workers, progress=False)
        walls.append(time.perf_counter() - start)
    decisions = sum(r["decisions"] for rows in result.per_replication for r in rows)
    n = sum(len(s) for s in seeds)
    print(f"submit-style scoring of std.py, {n} replications, {decisions} decisions, {args.workers} workers: "
          f"{min(walls):.2f} s best of {args.rounds} ({', '.join(f'{w:.2f}' for w in walls)})")
    start = time.perf_counter()
    for scenario, scenario_seeds in zip(scenarios, seeds):
        for seed in scenario_seeds:
            scenario.run(make_policy("std"), seed)
    print(f"the same replications in one process, no harness: {time.perf_counter() - start:.2f} s")
    if importlib.util.find_spec("warehouse_marl.evaluation.wire") is not None:
        trip = round_trip_us(scenarios)
        print(f"one request's round trip parent -> worker -> parent: median {trip['median_us']:.0f} us, mean "
              f"{trip['mean_us']:.0f} us ({trip['bytes']:.0f} bytes pickled)")
    else:
        print("one request's round trip: not measured (this harness runs whole replications in the worker)")


if __name__ == "__main__":
    sys.exit(main())
