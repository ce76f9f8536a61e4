"""Best-known solutions per seed: the least makespan found *with* traffic, and the dispatch that gives it.

A solution of a paper scenario's seed is the order in which its dispatch requests are answered: a permutation
of the task ids, the k-th request getting the k-th task. Every permutation is a valid dispatch (a batch
replication asks exactly once per task and the k-th request always finds its task unassigned), and a
replication is a pure function of (scenario, seed, choices), so a solution is checked by replaying it
(:func:`replay`): it gives the seed's makespan with traffic and the tasks each AMR took, in order.

Per seed, the traffic-free optimum of ``maps/bounds.json`` is a lower bound on any dispatcher's makespan and the
best-known makespan an upper bound on the best one: together they bracket the optimum with traffic. A seed whose
best-known makespan equals its bound is solved to proven optimality.

:func:`search_seed` finds a solution: it starts from the best of the dispatches of :data:`START_POLICIES` (each
recorded as it dispatches) and improves it by simulated annealing over plans (each AMR's task list; moves: one
task moved, two swapped, a stretch reversed, two lists' tails exchanged), every candidate followed on the
compiled kernel (:class:`~warehouse_marl.core.plan_search.PlanSearch`), until its time budget is spent or the
bound is reached. ``warehouse-marl best-known`` runs it per seed and keeps, per seed, the
better of the file's solution and the new one; ``--from-entry`` offers a leaderboard entry's per-seed dispatch
instead (recorded from its committed policy file under the harness).

File layout (``maps/best_known.json``)::

    {"note": "...",
     "scenarios": {"S2A4-v0": {"map_sha256": "...", "config": "SimConfig(...)", "seed_set": "official",
                               "seeds": [{"seed": 1, "makespan": 290, "flow": 3611, "sequence": [3, 17, ...],
                                          "amr_orders": [[3, 9, ...], ...], "source": "search",
                                          "budget_s": 20.0, "evaluations": 41234}, ...]}}}

``flow`` is the sum of the delivery times (the tie-breaker between equal makespans); ``source`` is ``"search"``
(with its budget and the evaluations it made) or ``"entry NAME"``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from warehouse_marl.core.files import atomic_write
from warehouse_marl.core.plan_search import PlanSearch, follow_plan
from warehouse_marl.core.replication import open_replication, run_policy
from warehouse_marl.core.scenarios import Scenario, get_scenario, maps_dir
from warehouse_marl.core.types import InvalidDecision, Metrics
from warehouse_marl.evaluation.bounds import load_scenarios_file, scenarios_file_text, seed_bounds

BEST_KNOWN_FILE = "best_known.json"
"""The best-known solutions' file name, in the shipped maps folder (beside ``bounds.json``)."""

START_POLICIES = ("std", "rollout", "rollout-flow", "plan", "rollout-of-rollout")
"""The dispatchers whose recorded dispatch :func:`search_seed` starts from (the best of them):
``"rollout-of-rollout"`` is a rollout whose base policy is ``rollout`` itself, on the 6 nearest candidates (on
4 dev seeds of S2A4: mean makespan 305.0 against rollout's 313.5 and STD's 360.0, in about 1.6 s a seed)."""

START_TEMPERATURE = 3.0
"""The annealing's temperature at the start, in time steps of makespan; it falls geometrically to 2% of it at
the end of the budget."""

FLOW_WEIGHT = 0.0025
"""The annealing's weight on the flow (the sum of the delivery times) beside the makespan: a twentieth of the
mean delivery time of the paper's 20 tasks."""

PROBE_WORK = 250_000
"""The work (:meth:`PlanSearch.anneal <warehouse_marl.core.plan_search.PlanSearch.anneal>`'s unit) of a short
annealing run at the start temperature that times the kernel before the budget's schedule is set."""


class BestKnownError(ValueError):
    """A best-known row or file that is not what it claims (names the scenario, seed and values)."""


def best_known_path() -> Path:
    """The shipped best-known file (inside the installed package, or the checkout's ``maps/``)."""
    return maps_dir() / BEST_KNOWN_FILE


# --------------------------------------------------------------------------- replaying a solution
def replay(scenario: Scenario, seed: int, sequence: Sequence[int], simulation=None) -> tuple[Metrics, list[list[int]]]:
    """Replay ``sequence`` (the k-th request gets ``sequence[k]``) on the seed; its metrics and each AMR's tasks.

    Args:
        scenario: A batch (paper) scenario.
        seed: The replication seed.
        sequence: A permutation of the scenario's task ids.
        simulation: ``scenario.simulation(seed)`` if already built (it is not changed).

    Raises:
        BestKnownError: ``sequence`` is not a permutation of the task ids (names the scenario, seed and why).
    """
    where = f"{scenario.id} seed {seed}"
    num_tasks = scenario.config.num_tasks
    if sorted(int(t) for t in sequence) != list(range(num_tasks)):
        raise BestKnownError(f"{where}: the sequence must be a permutation of the {num_tasks} task ids 0.."
                             f"{num_tasks - 1}, got {list(sequence)!r}")
    run = open_replication(simulation if simulation is not None else scenario.simulation(seed))
    orders: list[list[int]] = [[] for _ in range(scenario.config.num_amrs)]
    for task in sequence:
        amr = run.requesting_amr
        if amr is None:
            raise BestKnownError(f"{where}: the replication ended before task {task} was dispatched")
        try:
            run.dispatch(int(task))
        except InvalidDecision as exc:
            raise BestKnownError(f"{where}: {exc}") from None
        orders[amr].append(int(task))
    return run.metrics(), orders


def _flow(metrics: Metrics) -> int:
    return int(np.asarray(metrics.delivery_times).sum())


def check_row(scenario: Scenario, row: dict, bounds: dict[int, dict] | None = None) -> None:
    """Replay a best-known row and refuse it unless it gives its makespan, flow and AMR orders, at or above the
    seed's shipped bound.

    Raises:
        BestKnownError: The replay differs from the row, or the makespan is below the bound (names the scenario,
            seed and both values).
    """
    seed = int(row["seed"])
    metrics, orders = replay(scenario, seed, row["sequence"])
    where = f"{scenario.id} seed {seed}"
    for key, claimed, actual in (("makespan", row["makespan"], metrics.makespan),
                                 ("flow", row["flow"], _flow(metrics)), ("amr_orders", row["amr_orders"], orders)):
        if claimed != actual:
            raise BestKnownError(f"{where}: the sequence replays to {key} {actual!r}, the row claims {claimed!r}")
    bound = (bounds if bounds is not None else seed_bounds(scenario)).get(seed, {}).get("bound")
    if bound is not None and metrics.makespan < bound:
        raise BestKnownError(f"{where}: makespan {metrics.makespan} is below the seed's proven lower bound {bound} "
                             "(maps/bounds.json): the bound or the simulator changed")


# --------------------------------------------------------------------------- the file
def load_best_known(path: str | Path | None = None) -> dict:
    """The best-known file as a dict (``{"scenarios": {}}`` if there is none); nothing is replayed.

    Raises:
        BestKnownError: The file exists but is not valid JSON of the documented layout (names the file).
    """
    try:
        return load_scenarios_file(Path(path) if path is not None else best_known_path())
    except ValueError as exc:
        raise BestKnownError(str(exc)) from None


def seed_best_known(scenario: str | Scenario, path: str | Path | None = None) -> dict[int, dict]:
    """``{seed: row}`` of a scenario's best-known solutions; empty without a block for it or for another map."""
    scenario = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    block = load_best_known(path)["scenarios"].get(scenario.id)
    if not block or block.get("map_sha256") != scenario.map_sha256:
        return {}
    return {int(row["seed"]): row for row in block["seeds"]}


def check_file(scenario: Scenario, path: str | Path | None = None) -> dict[int, dict]:
    """Every row of the file's block for ``scenario`` replayed by :func:`check_row`; ``{seed: row}``.

    Raises:
        BestKnownError: A row that does not replay to its makespan, flow and orders, or is below its seed's bound
            (names the file, the scenario, the seed and the values).
    """
    table, bounds = seed_best_known(scenario, path), seed_bounds(scenario)
    for row in table.values():
        try:
            check_row(scenario, row, bounds)
        except BestKnownError as exc:
            raise BestKnownError(f"{Path(path) if path is not None else best_known_path()}: {exc}") from None
    return table


def better(row: dict, other: dict | None) -> bool:
    """Whether ``row`` beats ``other`` (``None``: nothing yet): less makespan, then less flow."""
    return other is None or (row["makespan"], row["flow"]) < (other["makespan"], other["flow"])


def write_best_known(scenario: Scenario, seed_set: str, rows: list[dict], path: str | Path | None = None) -> list[int]:
    """Merge ``rows`` into the file's block for ``scenario``, keeping per seed the better row; atomically.

    Every row, and every row already in the file (:func:`check_file`), is checked by :func:`check_row` first:
    nothing is written if one fails. A block of another map sha256 is replaced. Returns the seeds whose row
    changed.
    """
    bounds = seed_bounds(scenario)
    for row in rows:
        check_row(scenario, row, bounds)
    path = Path(path) if path is not None else best_known_path()
    check_file(scenario, path)  # a file that does not replay is refused, not merged into
    data = load_best_known(path)
    data["note"] = ("Per-seed best-known solutions with traffic: the least makespan found and the dispatch "
                    "sequence that replays to it (warehouse_marl.evaluation.best_known); improve with "
                    "`warehouse-marl best-known --write`.")
    block = data["scenarios"].get(scenario.id)
    if not block or block.get("map_sha256") != scenario.map_sha256:
        block = {"map_sha256": scenario.map_sha256, "config": repr(scenario.config), "seed_set": seed_set, "seeds": []}
    merged = {int(r["seed"]): r for r in block["seeds"]}
    changed = []
    for row in rows:
        if better(row, merged.get(int(row["seed"]))):
            merged[int(row["seed"])] = row
            changed.append(int(row["seed"]))
    block["seeds"] = [merged[s] for s in sorted(merged)]
    data["scenarios"][scenario.id] = block
    atomic_write(path, scenarios_file_text(data))
    return changed


# --------------------------------------------------------------------------- finding solutions
def recorded_sequence(scenario: Scenario, seed: int, policy) -> list[int]:
    """The task ids ``policy`` (a policy object) dispatches on the seed, in request order."""
    sequence: list[int] = []

    def recording(request):
        choice = policy(request)
        sequence.append(int(getattr(choice, "task", choice)))
        return choice

    recording.reset = getattr(policy, "reset", None) or (lambda rng: None)
    run_policy(scenario.simulation(seed), recording)
    return sequence


def follow(scenario: Scenario, seed: int, plan: Sequence[Sequence[int]], simulation=None) -> tuple[Metrics, list[int]]:
    """Dispatch the seed by a plan (each AMR's task list, :func:`warehouse_marl.core.plan_search.follow_plan`'s
    rule); the metrics and the dispatch sequence it gave."""
    run = open_replication(simulation if simulation is not None else scenario.simulation(seed))
    sequence = follow_plan(run, plan)
    return run.metrics(), sequence


def start_policy(name: str):
    """A fresh policy object of :data:`START_POLICIES`."""
    from warehouse_marl.policies import make_policy
    from warehouse_marl.policies.lookahead import Rollout

    if name == "rollout-of-rollout":
        return Rollout(base=make_policy("rollout"), candidates=6, name=name)
    return make_policy(name)


def search_seed(scenario: Scenario, seed: int, budget_s: float, starts: Sequence[Sequence[int]] | None = None,
                bound: int | None = None) -> dict:
    """A best-known row for one seed: the best of ``starts`` improved by simulated annealing.

    The search moves in the space of plans (each AMR's task list, dispatched by :func:`follow`): a move changes
    the work of one or two AMRs and leaves the others' as they were (but for traffic), which a change of the
    dispatch sequence itself does not. It anneals (:meth:`PlanSearch.anneal
    <warehouse_marl.core.plan_search.PlanSearch.anneal>`) on the makespan plus :data:`FLOW_WEIGHT` times the
    flow (which tells apart plans of equal makespan, and so leads off plateaus), from :data:`START_TEMPERATURE`
    down to 2% of it over the work the budget holds, and keeps the plan of least (makespan, flow) it met.

    Args:
        scenario: A batch (paper) scenario.
        seed: The replication seed; it also seeds the search's moves.
        budget_s: CPU seconds (process time) for the search, the starts' recording included. The result
            depends on the machine's speed through the number of candidates tried (recorded as ``evaluations``).
        starts: Dispatch sequences to start from; ``None``: those of :data:`START_POLICIES`.
        bound: The seed's proven lower bound: the search stops once it is reached (``None``: the shipped one).

    Returns:
        The row of the file layout (module docstring), ``source`` ``"search"``.

    Raises:
        ValueError: ``budget_s`` is not a number > 0.
    """
    if isinstance(budget_s, bool) or not (isinstance(budget_s, (int, float)) and math.isfinite(budget_s)
                                          and budget_s > 0):
        raise ValueError(f"budget_s must be a number of seconds > 0, got {budget_s!r}")
    clock = time.process_time
    start = clock()
    if bound is None:
        bound = seed_bounds(scenario).get(int(seed), {}).get("bound")
    if starts is None:
        starts = [recorded_sequence(scenario, seed, start_policy(name)) for name in START_POLICIES]
    sim = scenario.simulation(seed)
    plans = PlanSearch(sim)
    best = min((replay(scenario, seed, sequence, sim)[1] for sequence in starts), key=plans.evaluate)
    # The annealing's schedule runs over an amount of work: as much as the budget left holds at the speed of
    # a short probe run (the budget also stops it, should it run slower).
    rng_seed = int(seed) * 0x9E3779B1 + 0xBE57
    stop_at = -1 if bound is None else int(bound)
    evaluations = len(starts)
    probe = clock()
    best, (makespan, _), made, _ = plans.anneal(best, PROBE_WORK, rng_seed, START_TEMPERATURE, 1.0, FLOW_WEIGHT,
                                                stop_at)
    evaluations += made - 1  # its first evaluation is the best start's again
    per_unit = max(clock() - probe, 1e-6) / PROBE_WORK
    left = budget_s - (clock() - start)
    if left > 0 and makespan > stop_at:
        best, _, made, _ = plans.anneal(best, max(int(left / per_unit), 1), rng_seed + 1, START_TEMPERATURE, 0.02,
                                        FLOW_WEIGHT, stop_at, budget_s=left)
        evaluations += made - 1
    _, sequence = follow(scenario, seed, best, sim)
    metrics, orders = replay(scenario, seed, sequence, sim)
    return {"seed": int(seed), "makespan": int(metrics.makespan), "flow": _flow(metrics), "sequence": sequence,
            "amr_orders": orders, "source": "search", "budget_s": float(budget_s), "evaluations": evaluations}


def compute_best_known(scenario: Scenario, seeds, budget_s: float, workers: int = 1, progress: bool = True,
                       backend=None) -> list[dict]:
    """:func:`search_seed` for every seed, in order, over ``workers`` processes (or one Ray task per seed with
    ``backend="ray"``), with a progress bar on stderr."""
    from warehouse_marl.evaluation import backends

    jobs = [(scenario, int(s), budget_s) for s in seeds]
    labels = [(scenario.id, "best-known search", s) for _, s, _ in jobs]
    return backends.map_jobs(search_seed, jobs, labels, workers, progress, backend, desc=f"best-known {scenario.id}",
                             unit="seed")


def rows_from_entry(entry: dict, policy_file: Path, weights_file: Path | None, scenario: Scenario, seeds,
                    known: dict[int, dict], progress: bool = True) -> list[dict]:
    """Best-known rows from a paper-track entry (validated): its dispatch on every seed of ``seeds`` where its
    committed makespan beats ``known`` (``{seed: row}``), recorded from its policy file (and weights, the files
    the entry was scored from) under the harness.

    Raises:
        BestKnownError: The entry has no result for a seed, or its dispatch uses waypoints (a sequence of task
            ids cannot hold them).
    """
    from tqdm import tqdm

    from warehouse_marl.evaluation.replay import record_replication

    name = entry["name"]
    block = entry["scenarios"].get(scenario.id)
    results = {int(r["seed"]): int(r["makespan"]) for r in (block or {}).get("per_replication", [])}
    missing = [int(s) for s in seeds if int(s) not in results]
    if missing:
        raise BestKnownError(f"entry {name!r} has no {scenario.id} result for seed {missing[0]}")
    wanted = [int(s) for s in seeds if int(s) not in known or results[int(s)] < known[int(s)]["makespan"]]
    rows = []
    bar = tqdm(wanted, desc=f"entry {name} {scenario.id}", unit="seed", disable=not progress, dynamic_ncols=True)
    for seed in bar:
        choices = record_replication(policy_file, scenario, seed, weights_file)
        if any(not isinstance(c, int) for c in choices):
            raise BestKnownError(f"entry {name!r}, {scenario.id} seed {seed}: its dispatch uses waypoints, which a "
                                 "best-known sequence (task ids only) cannot hold")
        metrics, orders = replay(scenario, seed, choices)
        rows.append({"seed": seed, "makespan": int(metrics.makespan), "flow": _flow(metrics), "sequence": choices,
                     "amr_orders": orders, "source": f"entry {name}"})
    return rows
