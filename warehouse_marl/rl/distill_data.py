"""Labelled states for distilling a look-ahead teacher, and dev-seed scoring of a scorer (numpy only).

:func:`label_replications` runs replications under a mix of the teacher and the learner (DAgger: the
learner's own states get labelled) and, at every request with a choice, asks the teacher for every
candidate's value. The teacher is anything with the method and counters of
:class:`~warehouse_marl.policies.lookahead.Rollout` used here (the rl layer never imports policies; the
command line passes ``Rollout(jitter=..., samples=...)`` as the run's config says):

* ``candidate_values(request) -> {task: (objective, tie-breaker)}``: every candidate's value, lower is better,
  in the teacher's order of preference on ties;
* ``forks`` and ``continuation_steps``: counters of the forks made and the time steps simulated (the run's cost).

:func:`evaluate_scorer` runs the learner alone on given seeds. Both are plain functions of picklable
arguments, for a process pool.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from warehouse_marl.core import DispatchRequest
from warehouse_marl.core.replication import run_policy
from warehouse_marl.core.scenarios import Scenario
from warehouse_marl.envs.candidates import CANDIDATE_FEATURES, CONTEXT_FEATURES, CandidateEncoder
from warehouse_marl.rl.scorer import NumpyScorer


class ScorerPolicy:
    """A dispatch policy that takes the candidate the scorer ranks highest (ties to the lower task id).

    Args:
        scorer: The forward pass.
        encoder: The candidate encoder (default: a new :class:`CandidateEncoder`).
        name: The policy's name in results.

    Attributes:
        decisions: Requests answered this replication.
    """

    def __init__(self, scorer: NumpyScorer, encoder: CandidateEncoder | None = None, name: str = "distilled"):
        self.scorer = scorer
        self.encoder = encoder or CandidateEncoder()
        if scorer.num_inputs != self.encoder.num_features + self.encoder.num_context:
            raise ValueError(f"the scorer takes {scorer.num_inputs} inputs, the encoder gives "
                             f"{self.encoder.num_features + self.encoder.num_context}")
        self.name = name
        self.decisions = 0

    def reset(self, rng: np.random.Generator) -> None:
        """Start a replication (the policy is deterministic; only the counter resets)."""
        self.decisions = 0

    def __call__(self, request: DispatchRequest) -> int:
        self.decisions += 1
        ids, rows, context = self.encoder.encode(request)
        if len(ids) == 1:
            return int(ids[0])
        return int(ids[int(np.argmax(self.scorer.scores(rows, context)))])


@dataclass
class Labels:
    """Labelled requests of some replications (ragged: request ``k`` owns rows ``offsets[k]:offsets[k+1]``).

    Attributes:
        rows: ``(R, F) float32`` candidate features of every request, concatenated.
        contexts: ``(K, C) float32`` one context per request.
        costs: ``(R, 2) float64`` the teacher's ``(objective, tie-breaker)`` of each candidate.
        choices: ``(K,) int64`` the teacher's choice, as an index into the request's rows.
        offsets: ``(K + 1,) int64`` where each request's rows start.
        scenario: ``(K,) int64`` index of each request's scenario in the run's list.
        num_tasks: ``(K,) int64`` the scenario's task count (to scale the tie-breaker).
        stats: Counts: ``replications``, ``decisions``, ``labelled``, ``forks``, ``sim_steps`` (time steps
            simulated in the teacher's continuations plus the replications themselves), ``makespan`` (sum).
    """

    rows: np.ndarray
    contexts: np.ndarray
    costs: np.ndarray
    choices: np.ndarray
    offsets: np.ndarray
    scenario: np.ndarray
    num_tasks: np.ndarray
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.choices)

    @staticmethod
    def concat(parts: Sequence[Labels]) -> Labels:
        """One :class:`Labels` of several (stats summed)."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return empty_labels()
        sizes = np.array([0] + [len(p.rows) for p in parts[:-1]]).cumsum()
        offsets = np.concatenate([p.offsets[:-1] + s for p, s in zip(parts, sizes)] + [[sizes[-1] + len(parts[-1].rows)]])
        stats: dict = {}
        for p in parts:
            for k, v in p.stats.items():
                stats[k] = stats.get(k, 0) + v
        return Labels(np.concatenate([p.rows for p in parts]), np.concatenate([p.contexts for p in parts]),
                      np.concatenate([p.costs for p in parts]), np.concatenate([p.choices for p in parts]),
                      offsets.astype(np.int64), np.concatenate([p.scenario for p in parts]),
                      np.concatenate([p.num_tasks for p in parts]), stats)

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays, by field name (``np.savez``)."""
        return {k: getattr(self, k) for k in ("rows", "contexts", "costs", "choices", "offsets", "scenario",
                                              "num_tasks")}

    def save(self, path: str | os.PathLike) -> None:
        """Write the labels to an ``.npz`` file (the arrays, and ``stats`` as JSON); its folder is made."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **self.arrays(), stats=json.dumps(self.stats))

    @classmethod
    def load(cls, path: str | os.PathLike) -> Labels:
        """The labels :meth:`save` wrote to ``path``."""
        with np.load(path) as data:
            return cls(**{k: data[k] for k in data.files if k != "stats"}, stats=json.loads(str(data["stats"])))


def empty_labels(num_features: int = len(CANDIDATE_FEATURES)) -> Labels:
    """No labelled requests (rows of ``num_features`` candidate features)."""
    return Labels(np.zeros((0, num_features), np.float32), np.zeros((0, len(CONTEXT_FEATURES)), np.float32),
                  np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(1, np.int64), np.zeros(0, np.int64),
                  np.zeros(0, np.int64), {})


def label_replications(
    scenario: Scenario,
    scenario_index: int,
    seeds: Sequence[int],
    teacher,
    state: Mapping[str, np.ndarray] | None,
    beta: float,
    rng_seed: int,
    features: Sequence[str] | None = None,
) -> Labels:
    """Run replications, labelling every request that has a choice with the teacher's outcome per candidate.

    Args:
        scenario: The scenario.
        scenario_index: Its index in the run's scenario list (stored with each label).
        seeds: The replications' seeds (training seeds).
        teacher: The look-ahead teacher (module docstring).
        state: The learner's tensors (:class:`NumpyScorer`); ``None``: the teacher drives every decision.
        beta: Probability that the teacher's choice, not the learner's, is dispatched (DAgger's mixing).
        rng_seed: Seed of the mixing draws.
        features: The candidate features of the labels and the learner (default: all of
            :data:`~warehouse_marl.envs.candidates.CANDIDATE_FEATURES`).

    Returns:
        The labels; ``stats`` counts the work done.
    """
    encoder = CandidateEncoder(features)
    learner = ScorerPolicy(NumpyScorer(state), encoder) if state is not None else None
    rng = np.random.default_rng(rng_seed)
    rows, contexts, costs, choices, sizes = [], [], [], [], []
    decisions = forks = sim_steps = makespans = 0
    for seed in seeds:
        sim = scenario.simulation(seed)
        while sim.request is not None:
            request = sim.request
            decisions += 1
            ids, features, context = encoder.encode(request)
            if len(ids) == 1:
                sim.dispatch(int(ids[0]))
                continue
            forks_before, steps_before = teacher.forks, teacher.continuation_steps
            by_task = teacher.candidate_values(request)
            forks += teacher.forks - forks_before
            sim_steps += teacher.continuation_steps - steps_before
            best = min(by_task, key=lambda task: by_task[task])  # the first minimum in the teacher's order
            position = {int(t): k for k, t in enumerate(ids)}
            rows.append(features)
            contexts.append(context)
            costs.append(np.array([by_task[int(t)] for t in ids], np.float64))
            choices.append(position[best])
            sizes.append(len(ids))
            if learner is None or rng.random() < beta:
                sim.dispatch(best)
            else:
                sim.dispatch(learner(request))
        metrics = sim.metrics()
        sim_steps += metrics.makespan
        makespans += metrics.makespan
    k = len(choices)
    if not k:
        labels = empty_labels(encoder.num_features)
    else:
        labels = Labels(np.concatenate(rows).astype(np.float32), np.stack(contexts).astype(np.float32),
                        np.concatenate(costs), np.array(choices, np.int64),
                        np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
                        np.full(k, scenario_index, np.int64), np.full(k, scenario.config.num_tasks, np.int64))
    labels.stats = {"replications": len(seeds), "decisions": decisions, "labelled": k, "forks": forks,
                    "sim_steps": int(sim_steps), "makespan": int(makespans)}
    return labels


def evaluate_scorer(scenario: Scenario, seeds: Sequence[int], state: Mapping[str, np.ndarray] | None,
                    features: Sequence[str] | None = None) -> list[dict]:
    """Per-seed metrics of the learner alone (``state``, on the candidate ``features``; default: all), or of
    STD when ``state`` is ``None``.

    Returns:
        One ``{"seed", "makespan", "mft", "traffic", "distance"}`` per seed.
    """
    policy = ScorerPolicy(NumpyScorer(state), CandidateEncoder(features)) if state is not None else None
    out = []
    for seed in seeds:
        sim = scenario.simulation(seed)
        metrics = sim.run_std() if policy is None else run_policy(sim, policy)  # it resets the policy
        out.append({"seed": int(seed), "makespan": metrics.makespan, "mft": metrics.mft, "traffic": metrics.traffic,
                    "distance": metrics.distance})
    return out


__all__ = ["Labels", "ScorerPolicy", "empty_labels", "evaluate_scorer", "label_replications"]
