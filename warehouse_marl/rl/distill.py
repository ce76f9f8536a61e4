"""``warehouse-marl train-dispatcher``: distil a look-ahead teacher into a candidate scorer, by DAgger.

Read top to bottom, a run (:func:`train_dispatcher`) is:

1. round 0 labels the teacher's own replications: at every request with a choice, the teacher (the
   ``rollout`` dispatcher) tries every unassigned task in a fork, finishes the replication under STD and
   reports each candidate's makespan and flow time, or with ``teacher_jitter`` their means over
   timing-perturbed continuations (:func:`~warehouse_marl.rl.distill_data.label_replications`);
2. the scorer (:class:`CandidateScorer`, permutation-equivariant over the tasks) is fitted to the teacher's
   per-candidate values, not only its choice, on every label so far: ``loss="regression"`` (the default)
   to their centred values, ``"soft"`` to a softmax over the candidates of
   ``-(makespan + tie_weight * MFT) / temperature``;
3. it is scored on dev seeds (the learning curve: mean makespan over STD's, per scenario);
4. each later round runs the *learner* on new training seeds (the teacher's choice with probability
   ``beta``) and labels the states it visits, so the scorer learns to recover from its own mistakes;
   steps 2-3 follow;
5. the *refit* (``refit_members > 0``, the default): after the last round, ``refit_members`` fresh scorers,
   each from its own initialisation, are fitted to every round's labels at once
   (:func:`refit_member`: a one-cycle step size, the regression's values clipped ``refit_clip`` steps above
   the best), and their ensemble, the mean of their scores, is what ships. A scorer warm-started round
   after round has fitted each round's labels a few passes at a time, the early rounds' most; a fresh fit
   to all of them at the end weighs them alike.

After every round the run writes ``checkpoint.pt`` (weights, optimiser, round, timings; read back with
``weights_only=True``) and the round's labels (``data/round_<k>.npz``), appends ``rounds.csv`` and redraws
``learning_curve.png``; ``resume=True`` continues from the last finished round, or runs only the refit of a
run whose rounds are done. The shipped files are ``model.pt`` (the refit ensemble's tensors, stacked on a
leading member axis, :func:`~warehouse_marl.rl.scorer.stack_members`; without the refit, the weights of the
round best on the dev seeds; either a ``state_dict`` of tensors) and ``config.json`` (this config, the
feature names, the run's cost and the shipped model's dev results).

Cost: labelling is the teacher's continuations (about 1 ms of CPU per request in the paper's scenarios with
exact labels, compiled: :class:`~warehouse_marl.core.compiled.StdContinuations`; ``teacher_samples`` times
that with jitter) and runs in ``workers`` processes (it scales with cores); fitting is a small MLP on one
thread (a GPU would not help: the batches are tiny), and it grows with the labels, so it is most of a long run.
The refit members run in ``workers`` processes, one member each.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch as th
from torch import nn

from warehouse_marl.core.scenarios import Scenario, get_scenario
from warehouse_marl.core.seeds import all_seeds, training_seeds
from warehouse_marl.envs.candidates import CANDIDATE_FEATURES, CONTEXT_FEATURES, LEGACY_FEATURES, CandidateEncoder
from warehouse_marl.rl.distill_data import Labels, evaluate_scorer, label_replications
from warehouse_marl.rl.logs import append_csv
from warehouse_marl.rl.scorer import SCORER_TENSORS, NumpyScorer, stack_members
from warehouse_marl.rl.weights import read_weights

ARCH = "candidate-deepset-v1"
"""The architecture id written in ``config.json`` (:class:`CandidateScorer`)."""

ROUND_FIELDS = ("round", "wall_s", "replications", "decisions", "labels", "forks", "sim_steps", "train_loss",
                "train_agreement", "dev_ratio", "dev_ratios")
"""Columns of ``rounds.csv``: per round, the cumulative cost, the fit and the dev-seed makespan ratio to STD."""

LOSSES = ("soft", "regression")
"""The fit's losses (:func:`fit`)."""

SEED_STRIDE = 10_000
"""Round ``r`` labels training seeds ``r * SEED_STRIDE + k`` (:func:`training_seeds`): never the same twice."""


@dataclass(frozen=True)
class DistillConfig:
    """A distillation run.

    Attributes:
        scenarios: Scenario ids trained on together (one scorer for all).
        rounds: DAgger rounds (round 0 labels the teacher's replications, later ones the learner's).
        seeds_per_round: Training seeds per scenario per round.
        beta: Probability of dispatching the teacher's choice in rounds after the first.
        epochs: Passes over all the labels so far, per round.
        batch_size: Requests per gradient step (grouped by candidate count, no padding).
        learning_rate: Adam's step size.
        weight_decay: Adam's L2 weight decay.
        hidden: Width of the scorer's layers.
        temperature: Makespan steps per unit of the soft targets' logits (smaller: closer to the teacher's argmin).
        tie_weight: Weight of the teacher's tie-breaker (flow time / num_tasks, i.e. MFT) next to the makespan.
        loss: ``"soft"``: cross-entropy to the soft targets; ``"regression"``: squared error to the
            candidates' centred values (:func:`fit`).
        teacher_jitter: The teacher's ``Rollout(jitter=...)``: 0, each candidate valued by its exact STD
            continuation; ``J > 0``, by its mean over ``teacher_samples`` continuations with every AMR held 0 to
            ``J`` steps at the request's time (labels that do not hinge on one exact future).
        teacher_samples: The teacher's ``Rollout(samples=...)``: continuations per candidate with jitter.
        features: The candidate features the scorer sees, by name (default: all of
            :data:`~warehouse_marl.envs.candidates.CANDIDATE_FEATURES`; a run checkpointed before this field
            existed reads back as :data:`~warehouse_marl.envs.candidates.LEGACY_FEATURES`).
        eval_seeds: Dev seeds per scenario for the learning curve and the choice of the best round.
        refit_members: After the last round, fit this many fresh scorers to every round's labels and ship
            their ensemble (the mean of their scores) instead of the best round (0: the best round ships).
        refit_epochs: Passes over all the labels per refit member, the step size following a one-cycle
            schedule that peaks at ``learning_rate``.
        refit_clip: The refit's regression targets clip each candidate's value at the request's best plus
            this many makespan steps: how much worse than that a poor candidate is does not matter to the
            choice, and its squared error would dominate the fit.
        seed: Seed of the scorer's initialisation, the batches and DAgger's draws.
        workers: Processes labelling and evaluating (1: in this process).
        threads: Torch CPU threads for the fit.
    """

    scenarios: tuple[str, ...] = ("S1A2-v0", "S2A3-v0", "S2A4-v0")
    rounds: int = 12
    seeds_per_round: int = 300
    beta: float = 0.0
    epochs: int = 8
    batch_size: int = 64
    learning_rate: float = 1e-3
    weight_decay: float = 1e-5
    hidden: int = 128
    temperature: float = 2.0
    tie_weight: float = 0.1
    loss: str = "regression"
    teacher_jitter: int = 2
    teacher_samples: int = 8
    features: tuple[str, ...] = CANDIDATE_FEATURES
    eval_seeds: int = 30
    refit_members: int = 4
    refit_epochs: int = 12
    refit_clip: float = 30.0
    seed: int = 0
    workers: int = 2
    threads: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        object.__setattr__(self, "features", tuple(self.features))
        try:
            CandidateEncoder(self.features)
        except ValueError as exc:
            raise ValueError(f"DistillConfig.features: {exc}") from None
        if not self.scenarios:
            raise ValueError("DistillConfig.scenarios must name at least one scenario")
        for name in ("rounds", "seeds_per_round", "epochs", "batch_size", "hidden", "eval_seeds", "refit_epochs",
                     "workers", "threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"DistillConfig.{name} must be an integer >= 1, got {value!r}")
        for name, low in (("teacher_jitter", 0), ("teacher_samples", 1), ("refit_members", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"DistillConfig.{name} must be an integer >= {low}, got {value!r}")
        if self.teacher_samples > 1 and not self.teacher_jitter:
            raise ValueError("DistillConfig.teacher_samples > 1 needs teacher_jitter > 0")
        if self.seeds_per_round >= SEED_STRIDE:
            raise ValueError(f"DistillConfig.seeds_per_round must be < {SEED_STRIDE}, got {self.seeds_per_round}")
        if not 0 <= self.beta <= 1:
            raise ValueError(f"DistillConfig.beta must be in [0, 1], got {self.beta!r}")
        for name in ("learning_rate", "temperature", "refit_clip"):
            if not getattr(self, name) > 0:
                raise ValueError(f"DistillConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("weight_decay", "tie_weight"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"DistillConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"DistillConfig.loss must be one of {LOSSES}, got {self.loss!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"DistillConfig.seed must be an integer >= 0, got {self.seed!r}")

    def to_dict(self) -> dict:
        """The config as JSON-ready values."""
        out = dataclasses.asdict(self)
        out["scenarios"] = list(self.scenarios)
        out["features"] = list(self.features)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> DistillConfig:
        """The config of :meth:`to_dict` (unknown keys are an error naming them; a config from before a field
        existed reads back as that run was: legacy features, no refit)."""
        unknown = set(data) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown DistillConfig fields {sorted(unknown)}")
        return cls(**{"features": LEGACY_FEATURES, "refit_members": 0, **data})


class CandidateScorer(nn.Module):
    """The scorer in torch (the numpy twin, :class:`~warehouse_marl.rl.scorer.NumpyScorer`, is the reference).

    Args:
        num_inputs: Candidate features plus context features.
        hidden: Layer width.
    """

    def __init__(self, num_inputs: int, hidden: int):
        super().__init__()
        self.register_buffer("in_mean", th.zeros(num_inputs))
        self.register_buffer("in_std", th.ones(num_inputs))
        self.enc = nn.Sequential(nn.Linear(num_inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(3 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, x: th.Tensor) -> th.Tensor:
        """``(B, M) scores`` of ``(B, M, num_inputs)`` inputs (every request of a batch has ``M`` candidates)."""
        h = self.enc((x - self.in_mean) / self.in_std)
        pool = th.cat([h.mean(dim=1), h.amax(dim=1)], dim=-1)
        z = th.cat([h, pool[:, None, :].expand(-1, h.shape[1], -1)], dim=-1)
        return self.head(z).squeeze(-1)


def numpy_state(model: CandidateScorer) -> dict[str, np.ndarray]:
    """The model's tensors as numpy arrays (for :class:`NumpyScorer` and the worker processes)."""
    return {k: v.detach().cpu().numpy().copy() for k, v in model.state_dict().items()}


def _atomic_save(obj: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    os.close(handle)
    try:
        th.save(obj, temporary)
        os.chmod(temporary, 0o644)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def load_scorer(folder: str | os.PathLike) -> tuple[NumpyScorer, dict]:
    """A shipped scorer: ``model.pt`` (``torch.load(weights_only=True)``) and ``config.json`` in ``folder``.

    Returns:
        The forward pass and the config's contents.

    Raises:
        FileNotFoundError: ``model.pt`` or ``config.json`` is missing (the message names the file).
        ValueError: A corrupt file, a config of another architecture or feature set, or tensors that do
            not fit (one line naming the file).
    """
    folder = Path(folder)
    config_path, weights_path = folder / "config.json", folder / "model.pt"
    for path in (config_path, weights_path):
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such file (a distilled model is a folder with model.pt and "
                                    "config.json; train one with 'warehouse-marl train-dispatcher')")
    try:
        config = json.loads(config_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{config_path}: not a JSON config ({exc})") from None
    if not isinstance(config, dict) or config.get("arch") != ARCH:
        found = config.get("arch") if isinstance(config, dict) else type(config).__name__
        raise ValueError(f"{config_path}: arch is {found!r}, this package reads {ARCH!r}")
    if tuple(config.get("context_features", ())) != CONTEXT_FEATURES:
        raise ValueError(f"{config_path}: context_features differ from this package's encoder (warehouse_marl.envs."
                         "candidates); the model was trained on other features")
    try:
        encoder = CandidateEncoder(config.get("candidate_features", ()))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{config_path}: candidate_features: {exc}") from None
    state = read_weights(weights_path)
    extra = sorted(set(state) - set(SCORER_TENSORS))
    if extra:
        raise ValueError(f"{weights_path}: unexpected tensors {extra}")
    try:
        scorer = NumpyScorer(state, num_inputs=encoder.num_features + encoder.num_context)
    except ValueError as exc:
        raise ValueError(f"{weights_path}: {exc}") from None
    return scorer, config


# --------------------------------------------------------------------------- the fit
def _targets(costs: np.ndarray, num_tasks: int, config: DistillConfig) -> np.ndarray:
    """Soft targets of one request's candidates: softmax of ``-(objective + tie_weight * tie / num_tasks) / T``."""
    value = costs[:, 0] + config.tie_weight * costs[:, 1] / num_tasks
    logits = -(value - value.min()) / config.temperature
    p = np.exp(logits)
    return p / p.sum()


REGRESSION_SCALE = 10.0
"""Makespan steps per unit of the regression targets (``loss="regression"``)."""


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


def _standardise(model: CandidateScorer, labels: Labels) -> None:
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


# --------------------------------------------------------------------------- the run
def _scenarios(config: DistillConfig) -> list[Scenario]:
    return [get_scenario(s) for s in config.scenarios]


def dev_split(scenario_id: str, n: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """A scenario's dev seeds split in two: the first ``n`` (the learning curve, the choice of the best round)
    and the rest (never used in a run: the held-out dev check)."""
    seeds = all_seeds(scenario_id, "dev")
    return seeds[:n], seeds[n:]


class _Pool:
    """``map`` over a process pool of ``workers`` (spawned: the workers import no torch state), or in-process."""

    def __init__(self, workers: int):
        self.executor = ProcessPoolExecutor(workers, mp_context=get_context("spawn")) if workers > 1 else None

    def map(self, fn: Callable, jobs: Sequence[tuple], progress=None) -> list:
        if self.executor is None:
            out = []
            for job in jobs:
                out.append(fn(*job))
                if progress is not None:
                    progress.update(1)
            return out
        futures = [self.executor.submit(fn, *job) for job in jobs]
        out = []
        for future in futures:
            out.append(future.result())
            if progress is not None:
                progress.update(1)
        return out

    def close(self) -> None:
        if self.executor is not None:
            self.executor.shutdown()


def _chunks(seeds: Sequence[int], size: int) -> list[list[int]]:
    return [list(seeds[k: k + size]) for k in range(0, len(seeds), size)]


def evaluate_dev(pool: _Pool, scenarios: list[Scenario], seeds: dict[str, Sequence[int]],
                 state: dict | None, progress=None, features: Sequence[str] | None = None) -> dict[str, list[dict]]:
    """Per-seed metrics of a scorer (``None``: STD) on the candidate ``features`` (default: all) on each
    scenario's given seeds."""
    jobs, keys = [], []
    for sc in scenarios:
        for chunk in _chunks(seeds[sc.id], 10):
            jobs.append((sc, chunk, state, features))
            keys.append(sc.id)
    results = pool.map(evaluate_scorer, jobs, progress)
    out: dict[str, list[dict]] = {sc.id: [] for sc in scenarios}
    for key, part in zip(keys, results):
        out[key].extend(part)
    return out


def _ratio(mine: list[dict], std: list[dict]) -> float:
    return float(np.mean([r["makespan"] for r in mine]) / np.mean([r["makespan"] for r in std]))


def learning_curve(rounds_csv: Path, out: Path, refit: dict | None = None) -> None:
    """Plot the dev-seed makespan ratio to STD (per scenario and mean) against training wall time, and the
    refit ensemble's (``refit``: its ``wall_s``, ``dev_ratio`` and ``dev_ratios``) as stars."""
    import matplotlib  # slow to import; only the plot needs it

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    with rounds_csv.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return
    wall = [float(r["wall_s"]) / 60 for r in rows]
    fig = Figure(figsize=(7, 4), dpi=110)
    ax = fig.add_subplot()
    per = [json.loads(r["dev_ratios"]) for r in rows]
    for sid in per[0]:
        line, = ax.plot(wall, [p[sid] for p in per], marker=".", alpha=0.6, label=sid)
        if refit is not None:
            ax.plot([refit["wall_s"] / 60], [refit["dev_ratios"][sid]], marker="*", ms=11, color=line.get_color())
    ax.plot(wall, [float(r["dev_ratio"]) for r in rows], marker="o", color="black", label="mean")
    if refit is not None:
        ax.plot([refit["wall_s"] / 60], [refit["dev_ratio"]], marker="*", ms=13, color="black", ls="",
                label=f"refit ensemble of {refit['members']} (stars)")
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("training wall time (min)")
    ax.set_ylabel("mean makespan / STD's (dev seeds)")
    ax.set_title("distilled dispatcher: DAgger rounds of the rollout's labels" + (", then the refit" if refit else ""),
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out)


def _resumable(config: dict) -> dict:
    """The settings a resumed run must share with its checkpoint (rounds may grow; workers and threads
    change only the speed; the refit comes after the rounds)."""
    return {k: v for k, v in config.items()
            if k not in ("rounds", "workers", "threads", "refit_members", "refit_epochs", "refit_clip")}


def _read_round(out: Path, r: int) -> Labels:
    """Round ``r``'s labels from the run's ``data/round_<r>.npz``."""
    with np.load(out / "data" / f"round_{r}.npz") as data:
        return Labels(**{k: data[k] for k in data.files if k != "stats"}, stats=json.loads(str(data["stats"])))


def refit_member(out: str, rounds: int, config: dict, member: int) -> dict[str, np.ndarray]:
    """One member of the refit ensemble (a worker's job): a fresh scorer, seeded by the run's seed and
    ``member``, fitted for ``refit_epochs`` one-cycle passes to the clipped values of rounds ``0..rounds-1``'s
    labels in ``out/data``. Returns its tensors."""
    config = DistillConfig.from_dict(config)
    th.set_num_threads(config.threads)
    th.manual_seed(config.seed * 1_000_003 + 7_919 * (member + 1))
    labels = Labels.concat([_read_round(Path(out), r) for r in range(rounds)])
    model = CandidateScorer(labels.rows.shape[1] + labels.contexts.shape[1], config.hidden)
    _standardise(model, labels)
    optimiser = th.optim.Adam(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    fit(model, optimiser, labels, config, np.random.default_rng([config.seed, rounds, member]),
        epochs=config.refit_epochs, clip=config.refit_clip, one_cycle=True)
    return numpy_state(model)


def train_dispatcher(
    config: DistillConfig,
    out: str | os.PathLike,
    teacher,
    *,
    resume: bool = False,
    progress: bool = True,
    command: str = "",
    teacher_name: str = "rollout",
) -> dict:
    """Run the distillation (module docstring) into ``out``; the best round's dev results.

    Args:
        config: The run.
        out: The run's folder (``model.pt``, ``config.json``, ``rounds.csv``, ``learning_curve.png``,
            ``checkpoint.pt``, ``data/``).
        teacher: The look-ahead teacher (:mod:`warehouse_marl.rl.distill_data`), e.g. ``make_policy("rollout")``.
        resume: Continue the run in ``out`` from its checkpoint, up to ``config.rounds`` (its config must
            equal ``config`` but for ``rounds``, ``workers`` and ``threads``).
        progress: A tqdm bar on stderr.
        command: The command line, recorded in ``config.json``.
        teacher_name: The teacher's name, recorded in ``config.json``.

    Raises:
        ValueError: ``out`` holds a run and ``resume`` is false, or ``resume`` finds no checkpoint or
            another config.
    """
    from tqdm.auto import tqdm

    settings = (getattr(teacher, "jitter", config.teacher_jitter), getattr(teacher, "samples", config.teacher_samples))
    if settings != (config.teacher_jitter, config.teacher_samples):
        raise ValueError(f"the teacher's jitter and samples {settings} are not the config's teacher_jitter and "
                         f"teacher_samples {(config.teacher_jitter, config.teacher_samples)}")
    out = Path(out)
    checkpoint_path = out / "checkpoint.pt"
    if checkpoint_path.exists() and not resume:
        raise ValueError(f"{out} holds a run (checkpoint.pt); pass resume=True (--resume) or another folder")
    if resume and not checkpoint_path.exists():
        raise ValueError(f"{checkpoint_path}: no checkpoint to resume from")
    out.mkdir(parents=True, exist_ok=True)
    th.set_num_threads(config.threads)
    scenarios = _scenarios(config)
    encoder = CandidateEncoder(config.features)
    th.manual_seed(config.seed)
    model = CandidateScorer(encoder.num_features + encoder.num_context, config.hidden)
    optimiser = th.optim.Adam(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    start_round, elapsed, best, refit = 0, 0.0, None, None
    parts: list[Labels] = []
    if resume:
        ckpt = th.load(checkpoint_path, weights_only=True)
        saved = DistillConfig.from_dict(json.loads(ckpt["config"])).to_dict()  # fields added since: defaults
        if _resumable(saved) != _resumable(config.to_dict()):
            raise ValueError(f"{checkpoint_path}: the run's config differs from this one in more than rounds, "
                             f"workers, threads and the refit ({ckpt['config']})")
        done = int(ckpt["round"]) + 1 >= config.rounds
        refit = json.loads(ckpt["refit"]) if done and ckpt.get("refit") else None
        if done and (refit is not None or not config.refit_members):
            raise ValueError(f"{checkpoint_path}: the run has done its {int(ckpt['round']) + 1} rounds"
                             f"{' and its refit' if refit else ''}; pass more rounds (--rounds) to go on")
        model.load_state_dict(ckpt["model"])
        optimiser.load_state_dict(ckpt["optimiser"])
        start_round, elapsed = int(ckpt["round"]) + 1, float(ckpt["elapsed"])
        best = json.loads(ckpt["best"]) if ckpt["best"] else None
        parts = [_read_round(out, r) for r in range(start_round)]
    eval_seeds = {sc.id: dev_split(sc.id, config.eval_seeds)[0] for sc in scenarios}
    pool = _Pool(config.workers)
    started = time.perf_counter() - elapsed
    try:
        std_dev = evaluate_dev(pool, scenarios, eval_seeds, None)
        dev_jobs = sum(-(-len(s) // 10) for s in eval_seeds.values())
        per_round = len(scenarios) * -(-config.seeds_per_round // 10) + dev_jobs
        refit_jobs = config.refit_members + dev_jobs if config.refit_members else 0
        bar = tqdm(total=(config.rounds - start_round) * per_round + refit_jobs, disable=not progress,
                   desc="train-dispatcher", unit="job", dynamic_ncols=True)
        for r in range(start_round, config.rounds):
            state = None if r == 0 else numpy_state(model)
            beta = 1.0 if r == 0 else config.beta
            seeds = training_seeds(config.seeds_per_round, start=r * SEED_STRIDE)
            jobs = [(sc, k, chunk, teacher, state, beta, config.seed * 1_000_003 + r * 1_009 + k * 101 + j,
                     config.features)
                    for k, sc in enumerate(scenarios) for j, chunk in enumerate(_chunks(seeds, 10))]
            bar.set_postfix_str(f"round {r}: labelling")
            new = Labels.concat(pool.map(label_replications, jobs, bar))
            (out / "data").mkdir(exist_ok=True)
            np.savez(out / "data" / f"round_{r}.npz", **new.arrays(), stats=json.dumps(new.stats))
            parts.append(new)
            labels = Labels.concat(parts)
            if r == 0 and not resume:
                _standardise(model, labels)
            bar.set_postfix_str(f"round {r}: fitting {len(labels)} labels")
            rng = np.random.default_rng([config.seed, r])
            loss, agreement = fit(model, optimiser, labels, config, rng)
            bar.set_postfix_str(f"round {r}: dev seeds")
            dev = evaluate_dev(pool, scenarios, eval_seeds, numpy_state(model), bar, config.features)
            ratios = {sid: round(_ratio(dev[sid], std_dev[sid]), 4) for sid in dev}
            ratio = round(float(np.mean(list(ratios.values()))), 4)
            wall = time.perf_counter() - started
            stats = labels.stats
            append_csv(out / "rounds.csv", ROUND_FIELDS, [{
                "round": r, "wall_s": round(wall, 1), "replications": stats["replications"],
                "decisions": stats["decisions"], "labels": stats["labelled"], "forks": stats["forks"],
                "sim_steps": stats["sim_steps"], "train_loss": round(loss, 4), "train_agreement": round(agreement, 4),
                "dev_ratio": ratio, "dev_ratios": json.dumps(ratios)}])
            learning_curve(out / "rounds.csv", out / "learning_curve.png")
            if best is None or ratio < best["dev_ratio"]:
                best = {"round": r, "dev_ratio": ratio, "dev_ratios": ratios}
                _atomic_save({k: v.detach().clone() for k, v in model.state_dict().items()}, out / "model.pt")
            bar.write(f"round {r}: {len(labels)} labels, loss {loss:.3f}, agreement {agreement:.1%}, "
                      f"dev makespan / STD {ratio:.4f} {ratios} ({wall / 60:.1f} min)")
            _atomic_save({"model": model.state_dict(), "optimiser": optimiser.state_dict(), "round": r,
                          "elapsed": wall, "best": json.dumps(best),
                          "config": json.dumps(config.to_dict(), sort_keys=True)}, checkpoint_path)
        if config.refit_members:
            bar.set_postfix_str(f"refit: {config.refit_members} members")
            states = pool.map(refit_member, [(str(out), config.rounds, config.to_dict(), k)
                                             for k in range(config.refit_members)], bar)
            ensemble = stack_members(states)
            bar.set_postfix_str("refit: dev seeds")
            dev = evaluate_dev(pool, scenarios, eval_seeds, ensemble, bar, config.features)
            ratios = {sid: round(_ratio(dev[sid], std_dev[sid]), 4) for sid in dev}
            refit = {"members": config.refit_members, "epochs": config.refit_epochs, "clip": config.refit_clip,
                     "labels": sum(len(p) for p in parts), "wall_s": round(time.perf_counter() - started, 1),
                     "dev_ratio": round(float(np.mean(list(ratios.values()))), 4), "dev_ratios": ratios}
            _atomic_save({k: th.as_tensor(v) for k, v in ensemble.items()}, out / "model.pt")
            ckpt = th.load(checkpoint_path, weights_only=True)
            _atomic_save({**ckpt, "refit": json.dumps(refit)}, checkpoint_path)
            learning_curve(out / "rounds.csv", out / "learning_curve.png", refit)
            bar.write(f"refit: an ensemble of {config.refit_members} fresh scorers on {refit['labels']} labels, dev "
                      f"makespan / STD {refit['dev_ratio']:.4f} {ratios} ({refit['wall_s'] / 60:.1f} min)")
        bar.close()
    finally:
        pool.close()
    stats = Labels.concat(parts).stats if parts else {}
    with (out / "rounds.csv").open(newline="") as handle:
        wall = float(list(csv.DictReader(handle))[-1]["wall_s"])
    shipped = best if refit is None else refit
    wall = wall if refit is None else refit["wall_s"]
    meta = {
        "arch": ARCH,
        "name": "distilled",
        "teacher": teacher_name,
        "candidate_features": list(config.features),
        "context_features": list(CONTEXT_FEATURES),
        "config": config.to_dict(),
        "best_round": best["round"],
        "shipped": "best round" if refit is None else f"refit ensemble of {refit['members']}",
        "refit": refit,
        "dev_eval": {"seeds_per_scenario": config.eval_seeds, "makespan_ratio_to_std": shipped["dev_ratios"],
                     "mean": shipped["dev_ratio"]},
        "training_cost": {"wall_s": wall, "workers": config.workers, "torch_threads": config.threads,
                          "replications": stats.get("replications", 0), "decisions": stats.get("decisions", 0),
                          "rollout_labels": stats.get("labelled", 0), "forks": stats.get("forks", 0),
                          "sim_steps": stats.get("sim_steps", 0)},
        "command": command,
        "torch_version": th.__version__,
    }
    (out / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    return meta


__all__ = ["ARCH", "ROUND_FIELDS", "SEED_STRIDE", "CandidateScorer", "DistillConfig", "dev_split", "evaluate_dev",
           "fit", "learning_curve", "load_scorer", "numpy_state", "train_dispatcher"]
