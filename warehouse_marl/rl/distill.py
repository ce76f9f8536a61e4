"""``warehouse-marl train-dispatcher``: distil a look-ahead teacher into a candidate scorer, by DAgger.

Read top to bottom, a run (:func:`train_dispatcher`) is:

1. round 0 labels the teacher's own replications: at every request with a choice, the teacher (the
   ``rollout`` dispatcher) tries every unassigned task in a fork, finishes the replication under STD and
   reports each candidate's makespan and flow time, or with ``teacher_jitter`` their means over
   timing-perturbed continuations (:func:`~warehouse_marl.rl.distill_data.label_replications`);
2. the scorer (:class:`~warehouse_marl.rl.scorer_model.CandidateScorer`, permutation-equivariant over the
   tasks) is fitted to the teacher's per-candidate values, not only its choice, on every label so far:
   ``loss="regression"`` (the default) to their centred values, ``"soft"`` to a softmax over the candidates
   of ``-(makespan + tie_weight * MFT) / temperature``;
3. it is scored on dev seeds (the learning curve: mean makespan over STD's, per scenario);
4. each later round runs the *learner* on new training seeds (the teacher's choice with probability
   ``beta``) and labels the states it visits, so the scorer learns to recover from its own mistakes;
   steps 2-3 follow;
5. the *refit* (``refit_members > 0``, the default): after the last round, ``refit_members`` fresh scorers,
   each from its own initialisation, are fitted to every round's labels at once
   (:func:`~warehouse_marl.rl.distill_fit.refit_member`: a one-cycle step size, the regression's values
   clipped ``refit_clip`` steps above the best), and their ensemble, the mean of their scores, is what
   ships. A scorer warm-started round after round has fitted each round's labels a few passes at a time,
   the early rounds' most; a fresh fit to all of them at the end weighs them alike.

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

The pieces: the config (:mod:`~warehouse_marl.rl.distill_config`), the labels and dev scoring
(:mod:`~warehouse_marl.rl.distill_data`), the torch network (:mod:`~warehouse_marl.rl.scorer_model`), the fit
and the refit (:mod:`~warehouse_marl.rl.distill_fit`), the worker processes (:mod:`~warehouse_marl.rl.distill_pool`),
the plot (:mod:`~warehouse_marl.rl.distill_plot`); a shipped model is read back, with numpy alone, by
:func:`~warehouse_marl.rl.scorer_files.load_scorer`.
"""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path

import numpy as np
import torch as th

from warehouse_marl.core.scenarios import Scenario, get_scenario
from warehouse_marl.core.seeds import all_seeds, training_seeds
from warehouse_marl.envs.candidates import CONTEXT_FEATURES, CandidateEncoder
from warehouse_marl.rl.distill_config import SEED_STRIDE, DistillConfig
from warehouse_marl.rl.distill_data import Labels, label_replications
from warehouse_marl.rl.distill_fit import fit, refit_member, round_path, standardise
from warehouse_marl.rl.distill_plot import learning_curve
from warehouse_marl.rl.distill_pool import WorkerPool, chunks, evaluate_dev
from warehouse_marl.rl.logs import append_csv
from warehouse_marl.rl.scorer import ARCH, stack_members
from warehouse_marl.rl.scorer_model import CandidateScorer, numpy_state
from warehouse_marl.rl.weights import atomic_torch_save

ROUND_FIELDS = ("round", "wall_s", "replications", "decisions", "labels", "forks", "sim_steps", "train_loss",
                "train_agreement", "dev_ratio", "dev_ratios")
"""Columns of ``rounds.csv``: per round, the cumulative cost, the fit and the dev-seed makespan ratio to STD."""


def _scenarios(config: DistillConfig) -> list[Scenario]:
    return [get_scenario(s) for s in config.scenarios]


def dev_split(scenario_id: str, n: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """A scenario's dev seeds split in two: the first ``n`` (the learning curve, the choice of the best round)
    and the rest (never used in a run: the held-out dev check)."""
    seeds = all_seeds(scenario_id, "dev")
    return seeds[:n], seeds[n:]


def _ratio(mine: list[dict], std: list[dict]) -> float:
    return float(np.mean([r["makespan"] for r in mine]) / np.mean([r["makespan"] for r in std]))


def _resumable(config: dict) -> dict:
    """The settings a resumed run must share with its checkpoint (rounds may grow; workers and threads
    change only the speed; the refit comes after the rounds)."""
    return {k: v for k, v in config.items()
            if k not in ("rounds", "workers", "threads", "refit_members", "refit_epochs", "refit_clip")}


def train_dispatcher(
    config: DistillConfig,
    out: str | os.PathLike,
    teacher,
    *,
    resume: bool = False,
    progress: bool = True,
    command: str = "",
    teacher_name: str = "rollout",
    pool=None,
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
        pool: What runs the labelling and scoring jobs, an object with :class:`WorkerPool`'s ``map`` and
            ``close`` (e.g. :class:`~warehouse_marl.evaluation.backends.RayPool`; default: a ``WorkerPool`` of
            ``config.workers`` processes). The labels do not depend on it.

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
        try:
            saved = DistillConfig.from_dict(json.loads(ckpt["config"])).to_dict()  # fields added since: defaults
        except ValueError as exc:
            raise ValueError(f"{checkpoint_path}: {exc}") from None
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
        parts = [Labels.load(round_path(out, r)) for r in range(start_round)]
    eval_seeds = {sc.id: dev_split(sc.id, config.eval_seeds)[0] for sc in scenarios}
    pool = WorkerPool(config.workers) if pool is None else pool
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
                    for k, sc in enumerate(scenarios) for j, chunk in enumerate(chunks(seeds, 10))]
            bar.set_postfix_str(f"round {r}: labelling")
            new = Labels.concat(pool.map(label_replications, jobs, bar))
            new.save(round_path(out, r))
            parts.append(new)
            labels = Labels.concat(parts)
            if r == 0 and not resume:
                standardise(model, labels)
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
                atomic_torch_save({k: v.detach().clone() for k, v in model.state_dict().items()}, out / "model.pt")
            bar.write(f"round {r}: {len(labels)} labels, loss {loss:.3f}, agreement {agreement:.1%}, "
                      f"dev makespan / STD {ratio:.4f} {ratios} ({wall / 60:.1f} min)")
            atomic_torch_save({"model": model.state_dict(), "optimiser": optimiser.state_dict(), "round": r,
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
            atomic_torch_save({k: th.as_tensor(v) for k, v in ensemble.items()}, out / "model.pt")
            ckpt = th.load(checkpoint_path, weights_only=True)
            atomic_torch_save({**ckpt, "refit": json.dumps(refit)}, checkpoint_path)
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


__all__ = ["ROUND_FIELDS", "dev_split", "train_dispatcher"]
