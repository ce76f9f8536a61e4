"""Simulation speed, this checkout against a pinned earlier commit, side by side in one run.

For each paper scenario (S1A2, S2A3, S2A4), two worker processes time the same STD replications on the dev seeds
(cycled past 100), each pinned to one CPU core where the OS allows it: one imports this checkout's package, the
other the package of ``--baseline`` (a commit, checked out with ``git worktree`` into a scratch folder and put
first on the worker's ``PYTHONPATH``; the rest of the environment, numpy and numba included, is this one's). They
run in alternating rounds, so that load from other processes hits both alike, and every replication's metrics
must agree between the two, or the benchmark fails. The ways:

* ``run(std)``: ``scenario.run(make_policy("std"), seed)``, a policy called with a request per decision (what
  ``evaluate``, ``submit`` and every user policy go through);
* ``run_std``: ``scenario.simulation(seed).run_std()``, STD without requests (what look-ahead uses);
* ``python run(std)``: ``run(std)`` with ``WAREHOUSE_MARL_JIT=0``: this checkout's Python reference engine (the
  baseline's ``run(std)`` is Python either way).

Then, with ``--quickstart``, the README quickstart's main job (:data:`QUICKSTART`) timed as a whole command under
both, and the first ``run_std`` of a fresh process with an empty numba cache (the cold compile) and with that cache.

Usage::

    python benchmarks/sim_speed.py                      # 200 replications per scenario and way, against 0e05fe2
    python benchmarks/sim_speed.py --quickstart         # also the quickstart's main job and the compile cost
    python benchmarks/sim_speed.py --baseline HEAD~5 --replications 500
    python benchmarks/sim_speed.py --quick              # smoke test: 3 replications
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("S1A2-v0", "S2A3-v0", "S2A4-v0")
BASELINE = "0e05fe2"  # the last commit whose Python policies ran on the Python engine only
QUICK_REPLICATIONS = 3
ROUNDS = 4  # alternating rounds per way

_WORKER = r"""
import json, os, sys, time
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
import warehouse_marl
from warehouse_marl import get_scenario, make_policy
from warehouse_marl.core.seeds import seeds_for

ways = {
    "run(std)": lambda sc, s: sc.run(make_policy("std"), s),
    "run_std": lambda sc, s: sc.simulation(s).run_std(),
}
print(json.dumps({"package": warehouse_marl.__file__}), flush=True)
for line in sys.stdin:
    job = json.loads(line)
    os.environ["WAREHOUSE_MARL_JIT"] = job["jit"]
    scenario = get_scenario(job["scenario"])
    dev = seeds_for(scenario.id, "dev")
    seeds = [dev[i % len(dev)] for i in job["indices"]]
    way = ways[job["way"]]
    way(scenario, seeds[0])  # the map, the route table and the kernel loaded before the clock starts
    start = time.perf_counter()
    summaries = [way(scenario, s).summary() for s in seeds]
    print(json.dumps({"seconds": time.perf_counter() - start, "summaries": summaries}), flush=True)
"""


class Worker:
    """A worker process importing the package from ``path`` (``None``: this checkout's), answering timing jobs."""

    def __init__(self, path: Path | None):
        env = dict(os.environ)
        if path is not None:
            env["PYTHONPATH"] = os.pathsep.join([str(path), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        self.process = subprocess.Popen([sys.executable, "-c", _WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        env=env, text=True, cwd=path or ROOT)
        self.package = self._read()["package"]

    def _read(self) -> dict:
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError("a benchmark worker died (its traceback is above)")
        return json.loads(line)

    def time(self, scenario: str, way: str, indices: list[int], jit: str = "1") -> dict:
        """``{"seconds", "summaries"}`` of one chunk of replications."""
        job = {"scenario": scenario, "way": way, "indices": indices, "jit": jit}
        self.process.stdin.write(json.dumps(job) + "\n")
        self.process.stdin.flush()
        return self._read()

    def close(self) -> None:
        self.process.stdin.close()
        self.process.wait(30)


def checkout(commit: str, folder: Path) -> Path:
    """``commit`` checked out (detached) into ``folder`` by ``git worktree``; the folder."""
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--force", str(folder), commit],
                   check=True, capture_output=True, text=True)
    return folder


def measure(workers: dict[str, Worker], replications: int) -> list[tuple]:
    """Rows ``(scenario, way, ms per replication per worker...)``; raises if any replication differs."""
    rows = []
    chunks = [list(range(k, replications, ROUNDS)) for k in range(ROUNDS)]
    chunks = [c for c in chunks if c]
    for sid in SCENARIOS:
        for label, way, jit in (("run(std)", "run(std)", "1"), ("run_std", "run_std", "1"),
                                ("python run(std)", "run(std)", "0")):
            seconds = dict.fromkeys(workers, 0.0)
            summaries: dict[str, list] = {name: [] for name in workers}
            for chunk in chunks:
                for name, worker in workers.items():
                    out = worker.time(sid, way, chunk, jit)
                    seconds[name] += out["seconds"]
                    summaries[name] += out["summaries"]
            first = next(iter(summaries.values()))
            for name, values in summaries.items():
                if values != first:
                    raise AssertionError(f"{sid} {label}: {name} disagrees with the others")
            rows.append((sid, label, {name: 1000 * s / replications for name, s in seconds.items()}))
    return rows


QUICKSTART = ("warehouse-marl evaluate --scenario S2A4 --policy std,paper-dqn,rollout,search,distilled --replications 100 "
              "--workers 2")
"""The README quickstart's main job (``tests/test_docs.py`` checks that the README runs this command)."""


def quickstart(baseline: Path, replications: int) -> dict[str, float]:
    """Wall seconds of the quickstart's main job under each package (alternating, best of two); the baseline runs
    the job's policies it has (its row names them)."""
    command = [sys.executable, "-m", "warehouse_marl", *QUICKSTART.split()[1:], "--no-progress"]
    command[command.index("--replications") + 1] = str(replications)
    at = command.index("--policy") + 1
    env = {**os.environ, "PYTHONPATH": str(baseline)}
    names = "from warehouse_marl.policies import policy_names; print(','.join(policy_names()))"
    known = subprocess.run([sys.executable, "-c", names], env=env, cwd=baseline, check=True, capture_output=True,
                           text=True).stdout.strip().split(",")
    old = ",".join(p for p in command[at].split(",") if p in known)
    runs = {f"baseline ({old})": (baseline, [*command[:at], old, *command[at + 1:]]), "this checkout": (ROOT, command)}
    best = dict.fromkeys(runs, float("inf"))
    for _ in range(2):
        for name, (path, job) in runs.items():
            start = time.perf_counter()
            subprocess.run(job, env={**os.environ, "PYTHONPATH": str(path)}, cwd=path, check=True,
                           capture_output=True, text=True)
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def compile_times() -> list[tuple[str, float, float]]:
    """The first ``run_std`` of a fresh process with an empty numba cache (it compiles), then with that cache.

    Each in a subprocess with ``NUMBA_CACHE_DIR`` set to a new temporary folder; the time includes importing
    numba. Returns ``[("cold", first_s, later_s), ("cached", ...)]``, ``later_s`` a second replication.
    """
    code = (
        "import time, warnings\n"
        "warnings.simplefilter('ignore')\n"
        "from warehouse_marl.core.scenarios import get_scenario\n"
        "sc = get_scenario('S2A4'); sc.simulation(0)\n"
        "t = time.perf_counter(); sc.simulation(1).run_std(); first = time.perf_counter() - t\n"
        "t = time.perf_counter(); sc.simulation(2).run_std(); print(first, time.perf_counter() - t)\n"
    )
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "WAREHOUSE_MARL_JIT": "1"}
        for name in ("cold", "cached"):
            run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
            first, later = (float(v) for v in run.stdout.split())
            out.append((name, first, later))
    return out


def print_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    """A plain-text table, the first two columns left-aligned."""
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(len(header))]
    for row in (header, tuple("-" * w for w in widths), *rows):
        print("  ".join(c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print its tables.

    Args:
        argv: Arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit status.
    """
    parser = argparse.ArgumentParser(prog="sim_speed.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--replications", type=int, default=200, metavar="N",
                        help="timed replications per scenario and way, after a warm-up; dev seeds (default: 200)")
    parser.add_argument("--baseline", default=BASELINE, metavar="COMMIT",
                        help=f"the commit to compare against (default: {BASELINE})")
    parser.add_argument("--quickstart", action="store_true",
                        help="also time the README quickstart's main job under both, and numba's cold compile")
    parser.add_argument("--quick", action="store_true", help=f"smoke test: {QUICK_REPLICATIONS} replications")
    args = parser.parse_args(argv)
    replications = QUICK_REPLICATIONS if args.quick else args.replications
    if replications < 1:
        parser.error(f"--replications must be >= 1, got {replications}")
    with tempfile.TemporaryDirectory(prefix="sim_speed_") as scratch:
        try:
            baseline = checkout(args.baseline, Path(scratch) / "baseline")
        except subprocess.CalledProcessError as exc:
            print(f"sim_speed.py: error: cannot check out --baseline {args.baseline!r}: {exc.stderr.strip()}",
                  file=sys.stderr)
            return 1
        try:
            workers = {"baseline": Worker(baseline), "this checkout": Worker(None)}
            try:
                rows = measure(workers, replications)
            finally:
                for worker in workers.values():
                    worker.close()
            print(f"STD replications, one core per worker, Python {sys.version.split()[0]}; {replications} per "
                  f"scenario and way, dev seeds, {ROUNDS} alternating rounds; baseline: {args.baseline} "
                  "(git worktree); every replication's metrics equal in both")
            table = []
            for sid, way, ms in rows:
                old, new = ms.get("baseline"), ms["this checkout"]
                table.append((sid, way, "" if old is None else f"{old:.3f}", f"{new:.3f}",
                              "" if old is None else f"x{old / new:.2f}"))
            print_table(("scenario", "way", "baseline ms/rep", "this ms/rep", "speed-up"), table)
            if args.quickstart:
                print()
                times = quickstart(baseline, 3 if args.quick else 100)
                print(f"The README quickstart's main job ({QUICKSTART}), wall time, best of 2")
                print_table(("package", "", "seconds"), [(name, "", f"{s:.1f}") for name, s in times.items()])
                print()
                print("Compiled kernel (numba, cache=True), first run_std in a fresh process: compile or cache load")
                print_table(("cache", "", "first run_std (s)", "later run_std (ms)"),
                            [(name, "", f"{first:.2f}", f"{1000 * later:.2f}") for name, first, later in
                             compile_times()])
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(Path(scratch) / "baseline")],
                           capture_output=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
