"""Fingerprints of whole replications, to show a simulator change is bit-identical.

For each paper scenario and every official and dev seed, it runs STD, random and
``run_std`` from a mid-replication fork, and records a sha256 of each
replication's metrics and full contact event list. ``--write`` saves the
fingerprints (run it on the old code), ``--check`` compares against a saved file
(run it on the new code) and lists every replication that differs.

Usage::

    python tools/sim_digest.py --write /tmp/digest.json     # before the change
    python tools/sim_digest.py --check /tmp/digest.json     # after it: exit 1 on any difference
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from typing import Sequence

SCENARIOS = ("S1A2-v0", "S2A3-v0", "S2A4-v0")


def fingerprint(sim, metrics) -> str:
    """sha256 of a finished replication: every metric, per-AMR array and contact event."""
    record = (metrics.makespan, repr(metrics.mft), metrics.distance, metrics.traffic, metrics.contacts,
              metrics.truncated, metrics.delivered, metrics.amr_distance.tolist(), metrics.amr_hold_steps.tolist(),
              metrics.amr_idle_steps.tolist(), metrics.delivery_times.tolist(), sim.events)
    return hashlib.sha256(repr(record).encode()).hexdigest()


def digests() -> dict[str, str]:
    """``{"<scenario>/<policy>/<seed set>/<seed>": sha256}`` over the paper scenarios."""
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.evaluation import all_seeds
    from warehouse_marl.policies import make_policy

    out = {}
    for sid in SCENARIOS:
        scenario = get_scenario(sid)
        for seed_set in ("official", "dev"):
            for seed in all_seeds(sid, seed_set):
                for name in ("std", "random"):
                    sim = scenario.simulation(seed)
                    out[f"{sid}/{name}/{seed_set}/{seed}"] = fingerprint(sim, sim.run(make_policy(name)))
                # A fork made mid-replication (after 5 STD decisions and a mid-step pause), finished by run_std.
                sim, std = scenario.simulation(seed), make_policy("std")
                for _ in range(5):
                    sim.dispatch(std(sim.request))
                sim.advance(until=sim.time + 3)
                fork = sim.fork()
                out[f"{sid}/fork-run_std/{seed_set}/{seed}"] = fingerprint(fork, fork.run_std())
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="sim_digest.py", description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", metavar="FILE", help="save the fingerprints to FILE")
    group.add_argument("--check", metavar="FILE", help="compare against FILE; exit 1 on any difference")
    args = parser.parse_args(argv)
    now = digests()
    if args.write:
        with open(args.write, "w") as f:
            json.dump(now, f, indent=0, sort_keys=True)
        print(f"wrote {len(now)} replication fingerprints to {args.write}")
        return 0
    with open(args.check) as f:
        saved = json.load(f)
    differ = sorted(k for k in saved.keys() | now.keys() if saved.get(k) != now.get(k))
    for key in differ[:20]:
        print(f"differs: {key}")
    print(f"{len(now) - len(differ)}/{len(now)} replications identical to {args.check}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
