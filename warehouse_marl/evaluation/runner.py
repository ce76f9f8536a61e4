"""Run replications of (scenario, policy, seed) and collect the paper's measures.

:func:`evaluate` runs every policy on the same seeds of each scenario (paired
replications), optionally over several worker processes or on a Ray cluster
(``backend="ray"``, :mod:`warehouse_marl.evaluation.backends`), and returns
plain dicts and lists, ready for ``json.dumps``. Results are ordered by seed
and do not depend on the number of workers or on the backend: a replication is
a pure function of (scenario, policy, seed), and each starts from a fresh
policy (a new instance, or one reused after its ``reset``).

Every replication also records its **look-ahead**: the forks of the simulator
(:func:`warehouse_marl.core.fork_count`) made inside the policy's calls, and
the number of calls (decisions). A rule or a learned policy makes none; a
policy that plans through the simulator (``rollout``) uses a model of the
future that a deployed dispatcher does not have, and the count tells them apart.
:func:`attach_lower_bounds` adds the shipped per-seed lower bounds on makespan
(:mod:`warehouse_marl.evaluation.bounds`) to the results, where there are any.
"""

from __future__ import annotations

import concurrent.futures
import math
import sys
import warnings
from pathlib import Path
from typing import Iterable, Sequence

from warehouse_marl import policies as _policies
from warehouse_marl.core import fork_count
from warehouse_marl.core.scenarios import Scenario, get_scenario, scenario_ids
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.evaluation import backends as _backends
from warehouse_marl.evaluation import bounds as _bounds
from warehouse_marl.evaluation.stats import summarize
from warehouse_marl.policies import registry as _registry

MEASURES = ("traffic", "distance", "makespan", "mft")
"""The paper's four performance measures, in the order of its Tables 2-5."""

LIFELONG_MEASURES = ("throughput", "flow_mean", "flow_p95", "wait_mean", "backlog", "utilisation", "lost_steps")
"""The lifelong measures summarised for a lifelong scenario, after :data:`MEASURES`
(:mod:`warehouse_marl.core.measures` defines them)."""


def measures_of(scenario: Scenario) -> tuple[str, ...]:
    """The measures summarised for a scenario: :data:`MEASURES`, and for a lifelong one
    :data:`LIFELONG_MEASURES` after them."""
    return MEASURES + LIFELONG_MEASURES if scenario.track == "lifelong" else MEASURES

# Chunks per worker: enough to balance the load, few enough to keep IPC small.
_CHUNKS_PER_WORKER = 4


class CountedPolicy:
    """A policy wrapper that counts its decisions and the simulator forks made inside them.

    ``fork_count()`` is read just before and after every ``policy(request)``
    call, as the submission sandbox does, so both paths count the same forks.
    ``reset`` is passed on (when the policy has one).

    Attributes:
        policy: The wrapped policy.
        forks: Forks made inside the policy's calls since the wrapper was made.
        decisions: Calls since the wrapper was made.
    """

    def __init__(self, policy) -> None:
        self.policy = policy
        self.forks = 0
        self.decisions = 0

    def reset(self, rng) -> None:
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset(rng)

    def __call__(self, request):
        before = fork_count()
        choice = self.policy(request)
        self.forks += fork_count() - before
        self.decisions += 1
        return choice


def forks_per_decision(forks: int, decisions: int) -> float:
    """Look-ahead: ``forks / decisions`` (0.0 when there were no decisions)."""
    return forks / decisions if decisions else 0.0


def run_replication(scenario: Scenario, policy_name: str, seed: int, policy=None) -> tuple[dict[str, float], bool]:
    """One replication under a registered policy.

    Args:
        scenario: The scenario.
        policy_name: A name from :func:`warehouse_marl.policies.policy_names`.
        seed: The replication seed.
        policy: An instance of that policy to reuse (its ``reset`` starts the
            replication afresh); default a new one.

    Returns:
        ``({"seed", "traffic", "distance", "makespan", "mft", "forks", "decisions"}, truncated)``:
        the measures, the simulator forks made inside the policy's calls and
        the number of calls (:class:`CountedPolicy`). A policy that counts
        fallbacks to another rule (``fallbacks`` and ``decisions`` attributes,
        like ``paper-dqn``) adds ``fallbacks``.
    """
    policy = policy if policy is not None else _policies.make_policy(policy_name)
    counted = CountedPolicy(policy)
    metrics = scenario.run(counted, seed)
    row = {"seed": int(seed), **metrics.summary(), "forks": counted.forks, "decisions": counted.decisions}
    if hasattr(policy, "fallbacks") and hasattr(policy, "decisions"):
        row["fallbacks"] = int(policy.fallbacks)
    return row, bool(metrics.truncated)


def _run_chunk(scenario: Scenario, policy_name: str, seeds: Sequence[int]) -> list[tuple[dict[str, float], bool]]:
    """Replications of one (scenario, policy) over consecutive seeds; the unit of work of a worker.

    One policy instance serves the chunk (a learned policy loads its model once); ``reset`` separates replications.
    """
    policy = _policies.make_policy(policy_name)
    return [run_replication(scenario, policy_name, seed, policy) for seed in seeds]


def _replication_task(scenario: Scenario, policy_name: str, entry: tuple, seed: int) -> tuple[dict, bool]:
    """One replication as a Ray task (:func:`warehouse_marl.evaluation.backends.run_tasks`).

    ``entry`` is the driver's registration of the policy
    (:func:`warehouse_marl.policies.registry.policy_entry`); it is registered on this node where the node's own
    registry differs, so a policy registered at run time on the driver is the same policy here.
    """
    try:
        same = _registry.policy_entry(policy_name) == entry
    except KeyError:
        same = False
    if not same:
        factory, kwargs = entry
        _registry.register_policy(policy_name, factory, **kwargs)
    return run_replication(scenario, policy_name, seed)


def _resolve(scenario: str | Scenario) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else get_scenario(scenario)


def _chunks(seeds: Sequence[int], size: int) -> list[tuple[int, Sequence[int]]]:
    """``(offset, seeds)`` pieces of at most ``size`` seeds."""
    return [(i, seeds[i : i + size]) for i in range(0, len(seeds), size)]


def evaluate(
    scenario_ids: Iterable[str | Scenario],
    policy_names: Iterable[str],
    replications: int,
    seed_set: str = "official",
    workers: int = 1,
    progress: bool = True,
    backend: str | _backends.RayBackend = "process",
) -> list[dict]:
    """Run each policy on the first ``replications`` seeds of each scenario's seed set.

    Args:
        scenario_ids: Registered scenario ids or names (``"S2A4-v0"``, ``"S2A4"``)
            or :class:`~warehouse_marl.core.scenarios.Scenario` objects (custom ones).
        policy_names: Registered policy names; the first is the baseline of
            paired comparisons (see :mod:`warehouse_marl.evaluation.stats`).
        replications: Seeds per scenario, ``>= 1`` and at most the seed set's size.
        seed_set: ``"official"`` (reporting) or ``"dev"`` (development).
        workers: Worker processes; 1 runs everything in this process. Workers
            start by the platform's default method; a policy registered at run
            time (not on import of its module) is only seen by forked workers.
        progress: Show a tqdm progress bar on stderr.
        backend: ``"process"``: this process or a pool of ``workers`` processes. ``"ray"`` or a
            :class:`~warehouse_marl.evaluation.backends.RayBackend` (its cluster address and retries): one Ray
            task per (scenario, policy, seed) on every CPU of the cluster (``workers`` is not used), with the
            same results.

    Returns:
        One dict per scenario, in the given order::

            {"scenario": "S2A4-v0", "seed_set": "official", "replications": 100,
             "policies": {"std": {"traffic": {"mean": .., "std": ..}, "distance": {..},
                                  "makespan": {..}, "mft": {..}, "lookahead": 0.0,
                                  "per_replication": [{"seed": .., "traffic": .., "distance": ..,
                                                       "makespan": .., "mft": .., "forks": 0,
                                                       "decisions": ..}, ..]}}}

        ``per_replication`` is in seed-set order; std is the sample std (``ddof=1``).
        A lifelong scenario's entry also has ``"track": "lifelong"`` and ``"primary"`` (the measure it is
        ranked by), and its policies summarise :data:`LIFELONG_MEASURES` too (:func:`measures_of`; every
        replication's row has them, with ``arrivals`` and ``deliveries``).
        ``lookahead`` is the policy's forks of the simulator per decision over
        all replications (0.0 for a rule or a learned policy), from the
        per-replication ``forks`` and ``decisions``.
        A policy that falls back to another rule (``paper-dqn``) also gets
        ``"fallback_rate"`` (fallbacks / decisions over all replications) and
        per-replication ``"fallbacks"``.
        A :class:`RuntimeWarning` is issued for replications that hit the
        scenario's ``max_steps`` cap (their measures are those at the cap).

    Raises:
        KeyError: Unknown scenario or policy.
        ValueError: ``replications`` or ``workers`` below 1, ``replications``
            more than the seed set holds, an unknown seed set or an unknown backend.
        warehouse_marl.core.MapError: A scenario's map is missing or invalid.
        warehouse_marl.evaluation.backends.ReplicationFailed: On Ray, a replication failed (its scenario,
            policy and seed named).
        warehouse_marl.evaluation.backends.BackendError: On Ray, Ray is missing or unreachable, or a node runs
            another version of the package.
    """
    ray_backend = _backends.resolve_backend(backend)
    scenarios = [_resolve(s) for s in scenario_ids]
    policies = list(dict.fromkeys(policy_names))
    known = set(_policies.policy_names())
    for name in policies:
        if name not in known:
            raise KeyError(f"unknown policy {name!r}; known: {', '.join(sorted(known))}")
    if not scenarios or not policies:
        raise ValueError("evaluate needs at least one scenario and one policy")
    if replications < 1:
        raise ValueError(f"replications must be >= 1, got {replications}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    seeds = {s.id: seeds_for(s.id, seed_set, replications) for s in scenarios}
    for scenario in scenarios:
        scenario.load_map()  # fail fast, here, on a missing or changed map

    size = max(1, math.ceil(replications * len(scenarios) * len(policies) / (workers * _CHUNKS_PER_WORKER)))
    size = min(size, replications)
    jobs = [
        (k, name, offset, chunk)
        for k, scenario in enumerate(scenarios)
        for name in policies
        for offset, chunk in _chunks(seeds[scenario.id], size)
    ]
    rows: dict[tuple[int, str], list] = {
        (k, name): [None] * replications for k in range(len(scenarios)) for name in policies
    }

    def store(job, results) -> None:
        k, name, offset, _ = job
        rows[k, name][offset : offset + len(results)] = results

    total = replications * len(scenarios) * len(policies)
    if ray_backend is not None:
        entries = {name: _registry.policy_entry(name) for name in policies}
        tasks = [(k, name, i, seed) for k, scenario in enumerate(scenarios) for name in policies
                 for i, seed in enumerate(seeds[scenario.id])]
        outputs = _backends.run_tasks(
            ray_backend, _replication_task,
            [(scenarios[k], name, entries[name], int(seed)) for k, name, _, seed in tasks],
            [(scenarios[k].id, name, int(seed)) for k, name, _, seed in tasks],
            progress,
        )
        for (k, name, i, _), output in zip(tasks, outputs):
            rows[k, name][i] = output
    elif workers == 1 or len(jobs) == 1:
        with _progress_bar(total, progress) as bar:
            for job in jobs:
                k, name, _, chunk = job
                store(job, _run_chunk(scenarios[k], name, chunk))
                bar.update(len(chunk))
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
            # Submit before the progress bar exists: forked workers then start before its monitor thread.
            futures = {pool.submit(_run_chunk, scenarios[job[0]], job[1], job[3]): job for job in jobs}
            try:
                with _progress_bar(total, progress) as bar:
                    for future in concurrent.futures.as_completed(futures):
                        job = futures[future]
                        store(job, future.result())
                        bar.update(len(job[3]))
            except BaseException:  # a failed replication or Ctrl-C: drop the queued work, do not wait for it
                pool.shutdown(wait=True, cancel_futures=True)
                raise

    results = []
    truncated = 0
    for k, scenario in enumerate(scenarios):
        entry = {"scenario": scenario.id, "seed_set": seed_set, "replications": replications, "policies": {}}
        if scenario.track == "lifelong":  # the paper's entries keep their keys
            entry.update(track=scenario.track, primary=scenario.primary)
        for name in policies:
            reps = [summary for summary, _ in rows[k, name]]
            truncated += sum(flag for _, flag in rows[k, name])
            stats = {m: summarize([r[m] for r in reps]) for m in measures_of(scenario)}
            decisions = sum(r["decisions"] for r in reps)
            stats["lookahead"] = forks_per_decision(sum(r["forks"] for r in reps), decisions)
            if reps and "fallbacks" in reps[0]:
                stats["fallback_rate"] = sum(r["fallbacks"] for r in reps) / max(decisions, 1)
            entry["policies"][name] = {**stats, "per_replication": reps}
        results.append(entry)
    if truncated:
        warnings.warn(
            f"{truncated} replication(s) hit max_steps before delivering every task; "
            "their measures are those at the cap",
            RuntimeWarning,
            stacklevel=2,
        )
    return results


def lower_bound(scenario_id: str, seeds: Sequence[int], path: str | Path | None = None) -> dict | None:
    """The shipped lower bounds on makespan of ``seeds``: ``{"mean", "per_seed"}``, or ``None``.

    ``per_seed`` is in the order of ``seeds``. ``None`` when the bounds file
    (default :func:`warehouse_marl.evaluation.bounds.bounds_path`) is missing,
    has no bound for one of the seeds, was computed on another map, or the
    scenario is not registered.

    Raises:
        ValueError: The bounds file exists but is malformed (names the file).
    """
    if scenario_id not in scenario_ids() or not seeds:
        return None
    table = _bounds.seed_bounds(scenario_id, path)
    if any(int(s) not in table for s in seeds):
        return None
    per_seed = [table[int(s)]["bound"] for s in seeds]
    return {"mean": math.fsum(per_seed) / len(per_seed), "per_seed": per_seed}


def attach_lower_bounds(results: Sequence[dict], path: str | Path | None = None) -> list[dict]:
    """:func:`evaluate` results with ``"lower_bound"`` (:func:`lower_bound`) added per scenario, where shipped.

    The seeds are those of the scenario's replications. A scenario without
    bounds for all of them is returned unchanged (no ``"lower_bound"`` key).

    Raises:
        ValueError: The bounds file exists but is malformed (names the file).
    """
    out = []
    for result in results:
        first = next(iter(result["policies"].values()))
        bound = lower_bound(result["scenario"], [r["seed"] for r in first["per_replication"]], path)
        out.append(dict(result) if bound is None else {**result, "lower_bound": bound})
    return out


def gap_closed(reference_mean: float, policy_mean: float, bound_mean: float) -> float:
    """The share of the gap between a reference and the lower bound that a policy closes.

    ``(reference - policy) / (reference - bound)`` on mean makespans: 0 for the
    reference itself, 1 for a policy that reaches the bound, negative for one
    worse than the reference. NaN when the reference is at (or below) the bound.
    """
    gap = reference_mean - bound_mean
    if not gap > 0 or any(math.isnan(v) for v in (reference_mean, policy_mean, bound_mean)):
        return math.nan
    return (reference_mean - policy_mean) / gap


def _progress_bar(total: int, enabled: bool):
    """A tqdm bar on stderr (imported lazily; a no-op bar when disabled)."""
    from tqdm import tqdm

    return tqdm(total=total, desc="replications", unit="rep", file=sys.stderr, disable=not enabled, dynamic_ncols=True)


__all__ = [
    "LIFELONG_MEASURES", "MEASURES", "CountedPolicy", "attach_lower_bounds", "evaluate", "forks_per_decision", "gap_closed",
    "lower_bound", "measures_of", "run_replication",
]
