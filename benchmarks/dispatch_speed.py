"""Dispatching-agent env speed: steps per second with random actions, frame stacking included.

For each registered id (``warehouse_marl/Dispatch-S1A2-v0``, ``-S2A3-v0``,
``-S2A4-v0``) and each view (global, egocentric) in paper mode, and each id in
des mode (global view), and the training setup (S2A4, egocentric, des) with
the frames only, with the route channel (``route_horizon=30``) and with the
route and distance channels (the shipped models' input), in one process pinned
to one CPU core where the OS allows it:

1. make the env with ``gymnasium.make`` (Gymnasium's default wrappers, as a user
   gets it) and, separately, the bare ``DispatchEnv``;
2. reset with seed 0, then step ``--steps`` times with uniformly random actions
   drawn beforehand from a seeded generator (so the timing is the env's), resetting
   whenever an episode ends; resets are inside the timed loop;
3. report the best of ``--repeats`` runs (the least disturbed by other load).

Every step returns a fresh ``(4, 110, 110) uint8`` observation (the 4-frame
stack, oldest first). A second table times the parts: a paper-mode reset, a
des-mode reset (one real simulator request), building a state from a live
request (``state_from_request``), and a ``np.copy`` of one observation, for scale.

Usage::

    python benchmarks/dispatch_speed.py                  # 200,000 steps per row, best of 3
    python benchmarks/dispatch_speed.py --steps 1000000
    python benchmarks/dispatch_speed.py --quick          # smoke test: 2,000 steps, 1 run
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Sequence

import numpy as np

QUICK_STEPS = 2_000
VIEWS = ("global", "egocentric")


def pin_to_one_core() -> str:
    """Restrict this process to one CPU core (Linux); returns a note for the table's header."""
    if hasattr(os, "sched_setaffinity"):
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return f"pinned to core {core}"
    return "not pinned (no sched_setaffinity)"


def steps_per_second(env, steps: int, seed: int = 0) -> tuple[float, int]:
    """Time ``steps`` random-action steps of ``env`` (resets included).

    Returns:
        ``(steps per second, episodes finished)``.
    """
    actions = np.random.default_rng(seed).integers(0, 4, size=steps).tolist()
    env.reset(seed=seed)
    episodes = 0
    step, reset = env.step, env.reset
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = step(action)
        if terminated or truncated:
            reset()
            episodes += 1
    return steps / (time.perf_counter() - start), episodes


def best_of(repeats: int, fn):
    """The run of ``fn()`` with the highest first value."""
    return max((fn() for _ in range(repeats)), key=lambda r: r[0])


def per_call_us(fn, calls: int) -> float:
    """Mean microseconds per call of ``fn()`` over ``calls`` calls."""
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return 1e6 * (time.perf_counter() - start) / calls


def print_table(header: Sequence[str], rows: Sequence[Sequence[str]], text_columns: int = 2) -> None:
    """Print an aligned plain-text table: the first ``text_columns`` left-aligned, numbers right-aligned."""
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    for row in (header, tuple("-" * w for w in widths), *rows):
        print("  ".join(c.ljust(w) if i < text_columns else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its tables.

    Args:
        argv: Arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit status.
    """
    parser = argparse.ArgumentParser(
        prog="dispatch_speed.py",
        description="Steps per second of the dispatching-agent env, random actions, 4-frame stack, one process.",
    )
    parser.add_argument("--steps", type=int, default=200_000, metavar="N",
                        help="timed steps per id and view, resets included (default: 200000)")
    parser.add_argument("--repeats", type=int, default=3, metavar="R",
                        help="timed runs per row; the best is reported (default: 3)")
    parser.add_argument("--no-pin", action="store_true", help="do not pin the process to one CPU core")
    parser.add_argument("--quick", action="store_true", help=f"smoke test: {QUICK_STEPS} steps, 1 run")
    args = parser.parse_args(argv)
    steps, repeats = (QUICK_STEPS, 1) if args.quick else (args.steps, args.repeats)
    if steps < 1 or repeats < 1:
        parser.error(f"--steps and --repeats must be >= 1, got {steps} and {repeats}")
    pinned = "not pinned (--no-pin)" if args.no_pin else pin_to_one_core()

    import gymnasium as gym

    from warehouse_marl.core.dispatch_state import state_from_request
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.envs.dispatch import DispatchEnv
    from warehouse_marl.envs.registration import dispatch_env_ids

    rows = []
    ids = dispatch_env_ids().items()
    configs = [(env_id, scenario_id, view, "paper", 0, False) for env_id, scenario_id in ids for view in VIEWS]
    configs += [(env_id, scenario_id, "global", "des", 0, False) for env_id, scenario_id in ids]
    configs += [("warehouse_marl/Dispatch-S2A4-v0", "S2A4-v0", "egocentric", "des", h, d)
                for h, d in ((0, False), (30, False), (30, True))]
    for env_id, scenario_id, view, mode, horizon, distance in configs:
        extra = {"route_horizon": horizon, "distance_channel": distance}
        made = gym.make(env_id, view=view, mode=mode, **extra)
        bare = DispatchEnv(scenario_id, view=view, mode=mode, **extra)
        wrapped_sps, episodes = best_of(repeats, lambda: steps_per_second(made, steps))
        bare_sps, _ = best_of(repeats, lambda: steps_per_second(bare, steps))
        channels = "frames" + (f" + routes {horizon}" if horizon else "") + (" + distance" if distance else "")
        rows.append((env_id.split("/")[1], view, mode, channels, f"{wrapped_sps:,.0f}", f"{bare_sps:,.0f}",
                     f"{1e6 / wrapped_sps:.1f}", str(episodes)))
    print(f"Random actions, 4-frame stack, {steps:,} steps per row (resets included), best of {repeats}; "
          f"one process, {pinned}; Python {sys.version.split()[0]}, numpy {np.__version__}")
    print_table(("env", "view", "mode", "channels", "steps/s (gym.make)", "steps/s (bare env)", "us/step",
                 "episodes"), rows, text_columns=4)

    calls = 200 if args.quick else 2_000
    parts = []
    env = DispatchEnv("S2A4-v0")
    env.reset(seed=0)
    parts.append(("paper-mode reset (S2A4: 3 active AMRs, routes, 1-15 pickups)", per_call_us(env.reset, calls)))
    des = DispatchEnv("S2A4-v0", mode="des")
    des.reset(seed=0)
    parts.append(("des-mode reset (S2A4: advance the simulator to its next request)", per_call_us(des.reset, calls)))
    sim = get_scenario("S2A4").simulation(2**31)
    while sim.time < 100 and sim.request is not None:  # a request with active AMRs en route
        request = sim.request
        sim.dispatch(int(request.tasks.ids[np.argmin(request.distances_to_pickups())]))
    if sim.request is not None:
        request = sim.request
        parts.append(("state_from_request (S2A4, mid-replication)",
                      per_call_us(lambda: state_from_request(request), calls)))
        live = DispatchEnv.from_request(request)
        parts.append(("reset(options={'request': ...}) (state + first frame)",
                      per_call_us(lambda: live.reset(options={"request": request}), calls)))
    obs = env.reset()[0]
    parts.append(("np.copy of one (4, 110, 110) uint8 observation, for scale",
                  per_call_us(lambda: obs.copy(), calls * 10)))
    print()
    print_table(("part", "us/call"), [(name, f"{us:.1f}") for name, us in parts], text_columns=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
