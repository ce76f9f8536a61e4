"""Per-seed lower bounds on makespan, and the data file that ships them.

``warehouse-marl bounds --scenario all --seed-set official --write`` computes,
for every seed, the traffic-free mission's simple work bound and its exact
optimum (:mod:`warehouse_marl.core.mission`), and writes them to
``maps/bounds.json`` (shipped with the scenarios), so the evaluation and the
leaderboard need no solver at run time. The file records the solver and its
settings, and each scenario's map sha256: a bound is only used for the exact
map it was computed on.

File layout::

    {"note": "...", "solver": {"name": ..., "time_limit_s": ...},
     "scenarios": {"S2A4-v0": {"map_sha256": "...", "config": "SimConfig(...)", "seed_set": "official",
                               "seeds": [{"seed": 1, "work_bound": 271, "bound": 282, "optimum": 282,
                                          "optimal": true, "seconds": 4.1}, ...]}}}

``bound`` is the proven lower bound (``optimum`` when ``optimal``); every
dispatcher's makespan on that seed is at least ``bound``.
"""

from __future__ import annotations

import json
from pathlib import Path

from warehouse_marl.core.files import atomic_write
from warehouse_marl.core.mission import greedy_plan, makespan_of, mission_at, work_bound
from warehouse_marl.core.mission_solver import MAX_SOLVE_TASKS, solve
from warehouse_marl.core.scenarios import Scenario, get_scenario, maps_dir

BOUNDS_FILE = "bounds.json"
"""The bounds data file's name, in the shipped maps folder."""


def bounds_path() -> Path:
    """The shipped bounds file (inside the installed package, or the checkout's ``maps/``)."""
    return maps_dir() / BOUNDS_FILE


def load_scenarios_file(path: Path) -> dict:
    """A per-scenario data file of ``maps/`` (this one's layout, or the best-known solutions') as a dict;
    ``{"scenarios": {}}`` if there is none.

    Raises:
        ValueError: The file exists but is not valid JSON with a ``scenarios`` object (names the file).
    """
    if not path.is_file():
        return {"scenarios": {}}
    try:
        data = json.loads(path.read_text())
    except ValueError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("scenarios"), dict):
        raise ValueError(f"{path}: expected an object with a 'scenarios' object")
    return data


def scenarios_file_text(data: dict) -> str:
    """A per-scenario data file's text: its top-level fields but ``scenarios`` first, one line each, then each
    scenario's block (its fields, then one line per seed's row), scenarios sorted by id; diffs stay per seed."""
    scenarios = dict(sorted(data["scenarios"].items()))
    lines = ["{"] + [f"  {json.dumps(key)}: {json.dumps(value)}," for key, value in data.items() if key != "scenarios"]
    lines.append('  "scenarios": {')
    for n, (sid, blk) in enumerate(scenarios.items()):
        lines.append(f"    {json.dumps(sid)}: {{")
        lines += [f"      {json.dumps(key)}: {json.dumps(value)}," for key, value in blk.items() if key != "seeds"]
        lines.append('      "seeds": [')
        lines += [f"        {json.dumps(r)}" + ("," if i < len(blk["seeds"]) - 1 else "") for i, r in enumerate(blk["seeds"])]
        lines += ["      ]", "    }" + ("," if n < len(scenarios) - 1 else "")]
    return "\n".join(lines + ["  }", "}", ""])


def load_bounds_file(path: str | Path | None = None) -> dict:
    """The bounds data file as a dict (``{"scenarios": {}}`` if there is none).

    Raises:
        ValueError: The file exists but is not valid JSON of the documented layout (names the file).
    """
    return load_scenarios_file(Path(path) if path is not None else bounds_path())


def seed_bounds(scenario: str | Scenario, path: str | Path | None = None) -> dict[int, dict]:
    """``{seed: {"work_bound", "bound", "optimum", "optimal", "seconds"}}`` shipped for a scenario.

    Empty when the file has no block for the scenario, or when the block was
    computed on another map (its ``map_sha256`` differs from the scenario's).
    """
    scenario = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    block = load_bounds_file(path)["scenarios"].get(scenario.id)
    if not block or block.get("map_sha256") != scenario.map_sha256:
        return {}
    return {int(row["seed"]): row for row in block["seeds"]}


def mean_bound(scenario: str | Scenario, seeds, path: str | Path | None = None) -> float | None:
    """The mean proven lower bound over ``seeds``, or ``None`` if any seed has no shipped bound."""
    table = seed_bounds(scenario, path)
    seeds = [int(s) for s in seeds]
    if not seeds or any(s not in table for s in seeds):
        return None
    return sum(table[s]["bound"] for s in seeds) / len(seeds)


# --------------------------------------------------------------------------- computing them
def seed_bound(scenario: Scenario, seed: int, time_limit_s: float) -> dict:
    """One seed's row: the work bound and the exact traffic-free optimum of its mission at t = 0.

    ``optimum`` is the best plan's makespan and ``bound`` the proven bound; they
    are equal when ``optimal``. A mission with more tasks than the exact solver
    takes gets the work bound and a greedy plan's makespan (``optimal`` false).
    """
    mission, _, _ = mission_at(scenario.simulation(seed).request)
    if mission.num_tasks > MAX_SOLVE_TASKS:  # beyond the exact solver: the work bound, and a greedy plan above it
        bound = work_bound(mission)
        return {"seed": int(seed), "work_bound": int(bound), "bound": int(bound),
                "optimum": int(makespan_of(mission, greedy_plan(mission))), "optimal": False, "seconds": 0.0}
    solution = solve(mission, time_limit=time_limit_s)
    return {
        "seed": int(seed),
        "work_bound": int(work_bound(mission)),
        "bound": int(solution.bound),
        "optimum": int(solution.makespan),
        "optimal": bool(solution.optimal),
        "seconds": round(float(solution.seconds), 2),
    }


def compute_bounds(scenario: Scenario, seeds, time_limit_s: float, workers: int = 1, progress: bool = True,
                   backend=None) -> list[dict]:
    """:func:`seed_bound` for every seed, in order, over ``workers`` processes, with a progress bar on stderr.

    ``backend``: ``None`` or ``"process"`` (``workers`` processes), or ``"ray"`` / a
    :class:`~warehouse_marl.evaluation.backends.RayBackend`: one Ray task per seed (``workers`` not used).
    """
    from warehouse_marl.evaluation import backends

    jobs = [(scenario, int(s), time_limit_s) for s in seeds]
    labels = [(scenario.id, "bounds solver", s) for _, s, _ in jobs]
    return backends.map_jobs(seed_bound, jobs, labels, workers, progress, backend, desc=f"bounds {scenario.id}",
                             unit="seed")


def write_bounds(scenario: Scenario, seed_set: str, rows: list[dict], solver: dict, path: str | Path | None = None) -> Path:
    """Merge ``rows`` into the bounds file's block for ``scenario`` (atomically; other scenarios are kept).

    A block computed on another map sha256 is replaced, not merged.
    """

    path = Path(path) if path is not None else bounds_path()
    data = load_bounds_file(path)
    data["note"] = ("Per-seed lower bounds on makespan: the exact optimum of the traffic-free mission "
                    "(warehouse_marl.core.mission); regenerate with `make bounds`.")
    data["solver"] = solver
    block = data["scenarios"].get(scenario.id)
    if not block or block.get("map_sha256") != scenario.map_sha256:
        block = {"map_sha256": scenario.map_sha256, "config": repr(scenario.config), "seed_set": seed_set, "seeds": []}
    merged = {int(r["seed"]): r for r in block["seeds"]}
    merged.update({int(r["seed"]): r for r in rows})
    block["seeds"] = list(merged.values())
    data["scenarios"][scenario.id] = block
    return atomic_write(path, scenarios_file_text(data))
