"""The distilled scorer's fit to the teacher's labels: the loss, :func:`fit`, and the refit's members.

:func:`fit` runs passes of Adam over labelled requests, grouped by candidate count (no padding); its targets
are the teacher's per-candidate values, as soft targets (``loss="soft"``) or centred values
(``loss="regression"``). :func:`refit_member` is one member of the refit ensemble: a fresh scorer fitted to
every round's labels at once, read from the run's folder (:func:`round_path`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch as th

from warehouse_marl.rl.distill_config import DistillConfig
from warehouse_marl.rl.distill_data import Labels
from warehouse_marl.rl.scorer_model import CandidateScorer, numpy_state

REGRESSION_SCALE = 10.0
"""Makespan steps per unit of the regression targets (``loss="regression"``)."""


def _targets(costs: np.ndarray, num_tasks: int, config: DistillConfig) -> np.ndarray:
    """Soft targets of one request's candidates: softmax of ``-(objective + tie_weight * tie / num_tasks) / T``."""
    value = costs[:, 0] + config.tie_weight * costs[:, 1] / num_tasks
    logits = -(value - value.min()) / config.temperature
    p = np.exp(logits)
    return p / p.sum()


def _advantages(costs: np.ndarray, num_tasks: int, config: DistillConfig, clip: float | None = None) -> np.ndarray:
    """Regression targets of one request's candidates: minus each value's difference to their mean, scaled;
    with ``clip``, each value first clipped at the best value plus ``clip`` steps."""
    value = costs[:, 0] + config.tie_weight * costs[:, 1] / num_tasks
    if clip is not None:
        value = np.minimum(value, value.min() + clip)
    return -(value - value.mean()) / REGRESSION_SCALE


def _groups(labels: Labels, config: DistillConfig,
            clip: float | None = None) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The labels grouped by candidate count: ``{M: (inputs (K, M, D), targets (K, M), choices (K,))}``.

    The targets are the soft targets (:func:`_targets`) or, for ``loss="regression"``, the advantages
    (:func:`_advantages`, values clipped at ``clip`` steps above the best when given).
    """
    sizes = np.diff(labels.offsets)
    out = {}
    for m in np.unique(sizes).tolist():
        ks = np.flatnonzero(sizes == m)
        index = labels.offsets[ks][:, None] + np.arange(m)[None, :]  # (K, M) row numbers
        rows = labels.rows[index]  # (K, M, F)
        context = np.broadcast_to(labels.contexts[ks][:, None, :], (len(ks), m, labels.contexts.shape[1]))
        inputs = np.concatenate([rows, context], axis=2).astype(np.float32)
        if config.loss == "soft":
            targets = [_targets(labels.costs[labels.offsets[k]: labels.offsets[k] + m], int(labels.num_tasks[k]),
                                config) for k in ks]
        else:
            targets = [_advantages(labels.costs[labels.offsets[k]: labels.offsets[k] + m], int(labels.num_tasks[k]),
                                   config, clip) for k in ks]
        targets = np.stack(targets).astype(np.float32)
        out[m] = (inputs, targets, labels.choices[ks])
    return out


def standardise(model: CandidateScorer, labels: Labels) -> None:
    """Set the input standardisation from the labels' rows (once, after round 0)."""
    context = np.repeat(labels.contexts, np.diff(labels.offsets), axis=0)
    x = np.concatenate([labels.rows, context], axis=1).astype(np.float64)
    model.in_mean.copy_(th.as_tensor(x.mean(axis=0), dtype=th.float32))
    model.in_std.copy_(th.as_tensor(np.maximum(x.std(axis=0), 1e-3), dtype=th.float32))


def fit(model: CandidateScorer, optimiser: th.optim.Optimizer, labels: Labels, config: DistillConfig,
        rng: np.random.Generator, *, epochs: int | None = None, clip: float | None = None,
        one_cycle: bool = False) -> tuple[float, float]:
    """``epochs`` (default: ``config.epochs``) passes over ``labels``; (mean loss, agreement).

    The loss is the soft targets' cross-entropy (``config.loss == "soft"``) or, for ``"regression"``, the
    mean squared error between the scores and the advantages, both centred over the candidates (the score
    then estimates a candidate's value, up to a constant, rather than its odds of being the teacher's argmin);
    ``clip`` clips the values of the regression's targets (:func:`_advantages`). With ``one_cycle`` the step
    size follows a one-cycle schedule over the passes, peaking at ``config.learning_rate`` (the refit).
    The agreement is the share of requests, in the last pass, where the scorer's top candidate is the
    teacher's choice or ties with it in the teacher's values.
    """
    epochs = config.epochs if epochs is None else epochs
    groups = {m: tuple(th.as_tensor(a) for a in g) for m, g in _groups(labels, config, clip).items()}
    batches = [(m, idx) for m, (inputs, _, _) in groups.items()
               for idx in np.array_split(np.arange(len(inputs)), max(1, len(inputs) // config.batch_size))]
    schedule = th.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=config.learning_rate, pct_start=0.05,
                                                total_steps=epochs * len(batches)) if one_cycle else None
    model.train()
    loss_sum = agree = seen = 0.0
    for epoch in range(epochs):
        order = rng.permutation(len(batches))
        last = epoch == epochs - 1
        for b in order:
            m, idx = batches[b]
            perm = groups[m]
            shuffled = th.as_tensor(rng.permutation(idx))
            x, p = perm[0][shuffled], perm[1][shuffled]
            logits = model(x)
            if config.loss == "soft":
                loss = -(p * th.log_softmax(logits, dim=-1)).sum(-1).mean()
            else:
                loss = ((logits - logits.mean(-1, keepdim=True) - p) ** 2).mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            if schedule is not None:
                schedule.step()
            if last:
                with th.no_grad():
                    top = logits.argmax(-1)
                    agree += float((p.gather(1, top[:, None]).squeeze(1) >= p.max(-1).values - 1e-6).sum())
                    loss_sum += float(loss) * len(idx)
                    seen += len(idx)
    model.eval()
    return loss_sum / max(seen, 1), agree / max(seen, 1)


def round_path(out: str | os.PathLike, r: int) -> Path:
    """Where a run in ``out`` keeps round ``r``'s labels: ``data/round_<r>.npz`` (:meth:`Labels.save`)."""
    return Path(out) / "data" / f"round_{r}.npz"


def refit_member(out: str, rounds: int, config: dict, member: int) -> dict[str, np.ndarray]:
    """One member of the refit ensemble (a worker's job): a fresh scorer, seeded by the run's seed and
    ``member``, fitted for ``refit_epochs`` one-cycle passes to the clipped values of rounds ``0..rounds-1``'s
    labels in ``out/data``. Returns its tensors."""
    config = DistillConfig.from_dict(config)
    th.set_num_threads(config.threads)
    th.manual_seed(config.seed * 1_000_003 + 7_919 * (member + 1))
    labels = Labels.concat([Labels.load(round_path(out, r)) for r in range(rounds)])
    model = CandidateScorer(labels.rows.shape[1] + labels.contexts.shape[1], config.hidden)
    standardise(model, labels)
    optimiser = th.optim.Adam(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    fit(model, optimiser, labels, config, np.random.default_rng([config.seed, rounds, member]),
        epochs=config.refit_epochs, clip=config.refit_clip, one_cycle=True)
    return numpy_state(model)


__all__ = ["REGRESSION_SCALE", "fit", "refit_member", "round_path", "standardise"]
