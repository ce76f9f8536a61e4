"""IPPO and MAPPO from reward (``warehouse-marl train-marl``): :func:`train_marl`.

One network, shared by every AMR, dispatches through the PettingZoo AEC env of each scenario of the recipe
(:class:`~warehouse_marl.rl.marl_config.MarlConfig`); the learning signal is the env's reward alone (no
teacher, no look-ahead). sb3-contrib's ``MaskablePPO`` does the learning (:class:`~.marl_ppo.MarlPPO`), on
per-AMR semi-MDP transitions sampled from a vector of envs (:mod:`.marl_collect`).

A run's folder (``--out``) holds:

* ``run.json``: the recipe, the training seed, the package and torch versions;
* ``curve.csv``: one row per evaluation: decisions trained, wall seconds, per scenario the greedy policy's mean
  primary measure (makespan; lifelong: mean flow time, or throughput for a pool) on the first ``eval_seeds``
  dev seeds (batch: and its MFT) and its ratio to STD's on the same seeds (below 1: better than STD), their
  mean, and the training replications' mean makespan (lifelong: mean flow time);
* ``checkpoint.json`` (where the run stands: decisions, the next training seed, the curve) and the files it
  names in ``checkpoints/`` (the ``MaskablePPO`` model with its optimiser; the random states and the best
  actor): written after every evaluation, what ``--resume`` continues from. A resumed run is the run that was
  not interrupted (the same samples, minibatches and curve; tested);
* ``model.pt`` and ``config.json``: the actor of the evaluation with the least mean ratio, as a scorer folder
  that :class:`~warehouse_marl.policies.distilled.DistilledDispatch` runs (numpy, no torch).

Training seed ``s`` samples training seeds from ``2**31 + s * SEED_STRIDE`` on; the input standardisation
comes from ``stats_decisions`` decisions of random dispatching on training seeds from
``2**31 + s * SEED_STRIDE + STATS_OFFSET``. Dev seeds pick the shipped model; official seeds are never used.
"""

from __future__ import annotations

import csv
import io
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium
import numpy as np
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv

from warehouse_marl._version import __version__
from warehouse_marl.core import Simulation
from warehouse_marl.core.files import atomic_write
from warehouse_marl.core.measures import PRIMARY_MEASURES
from warehouse_marl.core.replication import run_policy
from warehouse_marl.core.scenarios import Scenario, get_scenario
from warehouse_marl.envs.aec import WarehouseAecEnv
from warehouse_marl.envs.candidates import CANDIDATE_FEATURES, CONTEXT_FEATURES, CandidateEncoder
from warehouse_marl.rl.distill import dev_split
from warehouse_marl.rl.distill_data import ScorerPolicy
from warehouse_marl.rl.marl_collect import Replication, ShardedSampler, VectorSampler
from warehouse_marl.rl.marl_config import MarlConfig
from warehouse_marl.rl.marl_policy import CRITICS, CandidatePolicy, ObservationLayout, policy_kwargs, scorer_state
from warehouse_marl.rl.marl_ppo import MarlPPO
from warehouse_marl.rl.scorer import ARCH, NumpyScorer

SEED_STRIDE = 10**9
"""Training seed ``s`` of a recipe samples its replications from training seed ``2**31 + s * SEED_STRIDE``."""
STATS_OFFSET = SEED_STRIDE // 2
"""Where, past a run's first training seed, the replications of the input standardisation start."""
MAX_RUN_SEED = 999
"""The largest training seed (a run's seeds stay far below ``2**63``)."""


def _scenarios(config: MarlConfig) -> list[Scenario]:
    scenarios = []
    for sid in config.scenarios:
        try:
            scenarios.append(get_scenario(sid))
        except (KeyError, ValueError) as exc:
            raise ValueError(f"scenarios: {exc}") from None
    kinds = {s.config.lifelong for s in scenarios}
    if len(kinds) > 1:
        raise ValueError(f"scenarios mix batch and lifelong scenarios ({', '.join(config.scenarios)}); train one "
                         "track at a time")
    if kinds == {True} and config.reward != "flow_time":
        raise ValueError(f"reward {config.reward!r} does not apply to the lifelong scenarios; use 'flow_time'")
    return scenarios


def ratio_to(value: float, baseline: float, measure: str) -> float:
    """``value`` against ``baseline`` on ``measure``, below 1 when better (throughput: ``baseline / value``)."""
    return baseline / value if PRIMARY_MEASURES[measure] == "higher" else value / baseline


def _state_amrs(config: MarlConfig, scenarios: list[Scenario]) -> int:
    """The AMR blocks of the observations' global state: the largest fleet for MAPPO, none for IPPO."""
    return max(s.config.num_amrs for s in scenarios) if CRITICS[config.algo] == "state" else 0


def make_sampler(config: MarlConfig, scenarios: list[Scenario], seed_start: int) -> VectorSampler:
    """The recipe's vector of AEC envs (``num_envs``, the scenarios in turn)."""
    makers = [lambda s=s: WarehouseAecEnv(s, reward=config.reward) for s in scenarios]
    return VectorSampler(makers, CandidateEncoder(), _state_amrs(config, scenarios), config.num_envs, seed_start)


def make_sharded_sampler(config: MarlConfig, scenarios: list[Scenario], seed_base: int,
                         mapper: Callable | None = None) -> ShardedSampler:
    """The recipe's rollouts as ``config.shards`` shards of the same envs (:class:`ShardedSampler`)."""
    ids = [scenarios[k % len(scenarios)].id for k in range(config.num_envs)]
    return ShardedSampler(ids, config.reward, _state_amrs(config, scenarios), config.shards, seed_base, mapper)


def _uniform(rng: np.random.Generator):
    def policy(obs, masks):
        actions = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        return actions, np.zeros(len(actions)), np.zeros(len(actions))
    return policy


def input_stats(sampler: VectorSampler, decisions: int, seed: int) -> dict[str, np.ndarray]:
    """Mean and standard deviation of the candidate inputs (valid rows) and of the global state, over
    ``decisions`` decisions of random dispatching (the network's standardisation)."""
    replications = sampler.collect(_uniform(np.random.default_rng(seed)), decisions)
    obs = np.stack([step[0] for rep in replications for steps in rep.steps for step in steps])
    valid, rows, state = (part.numpy() for part in sampler.layout.split(th.as_tensor(obs)))
    rows = rows[valid.astype(bool)]
    stats = {"in_mean": rows.mean(axis=0), "in_std": rows.std(axis=0) + 1e-3}
    if sampler.layout.state_size:
        stats.update(state_mean=state.mean(axis=0), state_std=state.std(axis=0) + 1e-3)
    return stats


class _Spaces(gymnasium.Env):
    """A stand-in env that only carries the spaces: ``MaskablePPO`` needs one; :class:`MarlPPO` samples elsewhere."""

    def __init__(self, layout: ObservationLayout):
        self.observation_space = layout.space()
        self.action_space = gymnasium.spaces.Discrete(layout.slots)
        self._zero = np.zeros(layout.size, np.float32)

    def reset(self, *, seed=None, options=None):
        return self._zero, {}

    def step(self, action):
        raise RuntimeError("MarlPPO samples through its VectorSampler; this env only carries the spaces")

    def action_masks(self) -> np.ndarray:
        return np.ones(self.action_space.n, bool)


def _dev_runs(policy, scenario: Scenario, seeds: int) -> list[dict]:
    """The measures of ``policy`` (``None``: STD) on the first ``seeds`` dev seeds of ``scenario``."""
    wmap = scenario.load_map()
    sims = [Simulation(wmap, scenario.config, s) for s in dev_split(scenario.id, seeds)[0]]
    return [(sim.run_std() if policy is None else run_policy(sim, policy)).summary() for sim in sims]


def dev_evaluation(scorer: NumpyScorer, scenarios: list[Scenario], seeds: int, baseline: dict) -> dict:
    """The greedy scorer on the first ``seeds`` dev seeds of each scenario: per scenario its mean primary
    measure (``Scenario.primary``: makespan, lifelong flow_mean or throughput; batch scenarios also MFT) and its ratio to ``baseline`` (STD's mean of the
    measure, :func:`ratio_to`), and the mean ratio."""
    policy = ScorerPolicy(scorer, CandidateEncoder(), name="marl")
    row: dict = {}
    for scenario in scenarios:
        measure = scenario.primary
        runs = _dev_runs(policy, scenario, seeds)
        mine = float(np.mean([r[measure] for r in runs]))
        row[f"{scenario.id}_{measure}"] = round(mine, 3)
        if not scenario.config.lifelong:
            row[f"{scenario.id}_mft"] = round(float(np.mean([r["mft"] for r in runs])), 3)
        row[f"{scenario.id}_ratio"] = round(ratio_to(mine, baseline[scenario.id], measure), 5)
    row["mean_ratio"] = round(float(np.mean([row[f"{s.id}_ratio"] for s in scenarios])), 5)
    return row


def std_baseline(scenarios: list[Scenario], seeds: int) -> dict[str, float]:
    """STD's mean primary measure (``Scenario.primary``) on the first ``seeds`` dev seeds of each scenario."""
    return {s.id: float(np.mean([r[s.primary] for r in _dev_runs(None, s, seeds)]))
            for s in scenarios}


def write_scorer(folder: Path, state: dict, config: MarlConfig, seed: int, extra: dict) -> None:
    """The actor as a scorer folder: ``model.pt`` and ``config.json`` (:func:`~.scorer_files.load_scorer`)."""
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write(folder / "model.pt", _torch_bytes(state))
    meta = {"arch": ARCH, "name": config.algo, "learning": "reward (no teacher, no look-ahead)",
            "candidate_features": list(CANDIDATE_FEATURES), "context_features": list(CONTEXT_FEATURES),
            "recipe": config.to_dict(), "training_seed": seed, **extra}
    _write_json(folder / "config.json", meta)


def _torch_bytes(obj) -> bytes:
    buffer = io.BytesIO()
    th.save(obj, buffer)
    return buffer.getvalue()


def _write_json(path: Path, data) -> None:
    atomic_write(path, json.dumps(data, indent=2) + "\n")


def _summary(replications: list[Replication], scenarios: list[Scenario]) -> float | None:
    """The training replications' mean makespan (lifelong: mean flow time, what the reward prices); ``None``
    before any."""
    if not replications:
        return None
    measure = "flow_mean" if scenarios[0].config.lifelong else "makespan"
    return round(float(np.mean([rep.metrics[measure] for rep in replications])), 3)


def train_marl(config: MarlConfig, out: str | os.PathLike, seed: int = 0, *, resume: bool = False,
               progress: bool = True, mapper: Callable | None = None) -> dict:
    """Train ``config.algo`` on ``config.scenarios`` with training seed ``seed``; write the run's folder.

    Args:
        config: The recipe.
        out: The run's folder (module docstring).
        seed: The training seed, 0 to :data:`MAX_RUN_SEED` (it seeds the network, the minibatches and the
            replications).
        resume: Continue the run in ``out`` from its last checkpoint; its recipe and seed must be these (only
            ``decisions`` may grow).
        progress: A tqdm bar of the decisions on stderr.
        mapper: With ``config.shards``: runs each rollout's shards, ``mapper(fn, jobs)`` giving
            ``[fn(*job) for job in jobs]`` in order (over processes or Ray tasks; default: in this process).

    Returns:
        The ``run.json`` contents with ``"best"`` (the shipped evaluation's row) and ``"curve"`` (every row).

    Raises:
        ValueError: A bad seed or scenario, a folder that holds a run without ``resume``, or a resume of a run
            with another recipe or seed (the message names the file and the key).
    """
    from tqdm.auto import tqdm

    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_RUN_SEED:
        raise ValueError(f"seed must be an integer in [0, {MAX_RUN_SEED}], got {seed!r}")
    if mapper is not None and not config.shards:
        raise ValueError("sampling over processes or Ray needs a recipe with shards >= 1")
    scenarios = _scenarios(config)
    out = Path(out)
    run_file, ckpt_file = out / "run.json", out / "checkpoint.json"
    run = {"recipe": config.to_dict(), "training_seed": seed, "warehouse_marl": __version__,
           "torch": th.__version__}
    if resume:
        if not ckpt_file.is_file():
            raise ValueError(f"{ckpt_file}: no checkpoint to resume from")
        _check_resumable(json.loads(run_file.read_text()), run, run_file)
    elif run_file.exists():
        raise ValueError(f"{out}: already holds a run (run.json); pass --resume to continue it or pick another --out")
    sampler = make_sampler(config, scenarios, seed * SEED_STRIDE + STATS_OFFSET)  # checks the scenarios fit one net
    layout = sampler.layout
    if config.shards:
        sharded = make_sharded_sampler(config, scenarios, seed * SEED_STRIDE, mapper)
    out.mkdir(parents=True, exist_ok=True)
    _write_json(run_file, run)
    th.set_num_threads(config.torch_threads)

    vec = DummyVecEnv([lambda: _Spaces(layout)])
    if resume:
        state = json.loads(ckpt_file.read_text())
        model = MarlPPO.load(out / state["model"], env=vec, device="cpu")
        saved = th.load(out / state["state"], weights_only=False)
        th.set_rng_state(saved["torch"])
        np.random.set_state(saved["numpy"])
        (sharded if config.shards else sampler).next_seed = state["next_seed"]
        curve, wall, best_state = state["curve"], state["wall_s"], saved["best"]
    else:
        stats = input_stats(sampler, config.stats_decisions, seed)
        sampler.next_seed = seed * SEED_STRIDE
        model = MarlPPO(
            CandidatePolicy, vec, n_steps=config.n_steps, batch_size=config.batch_size, n_epochs=config.n_epochs,
            learning_rate=config.learning_rate, gamma=config.gamma, gae_lambda=config.gae_lambda,
            clip_range=config.clip_range, ent_coef=config.ent_coef, vf_coef=config.vf_coef,
            max_grad_norm=config.max_grad_norm, policy_kwargs=policy_kwargs(layout, config.hidden, config.algo, stats),
            seed=seed, device="cpu",
        )
        curve, wall, best_state = [], 0.0, None
    model.sampler = sharded if config.shards else sampler
    baseline = std_baseline(scenarios, config.eval_seeds)
    best = min(curve, key=lambda r: r["mean_ratio"]) if curve else None

    def publish() -> None:
        """The curve and the best evaluation's scorer, from what the last checkpoint holds."""
        _write_curve(out / "curve.csv", curve)
        write_scorer(out, best_state, config, seed, {"best": best, "std_dev": baseline})

    def evaluate(train_measure: float | None) -> None:
        """A point of the curve, then a checkpoint: the model, the random states and the best scorer under new
        names, committed by ``checkpoint.json`` (written atomically), the older ones removed after."""
        nonlocal best, best_state
        scorer = scorer_state(model.policy)
        row = {"decisions": int(model.num_timesteps), "wall_s": round(wall, 1),
               **dev_evaluation(NumpyScorer(scorer), scenarios, config.eval_seeds, baseline),
               "train_measure": train_measure}
        curve.append(row)
        if best is None or row["mean_ratio"] < best["mean_ratio"]:
            best, best_state = row, scorer
        name = f"checkpoints/{row['decisions']}"
        (out / "checkpoints").mkdir(exist_ok=True)
        zipped = io.BytesIO()
        model.save(zipped)
        atomic_write(out / f"{name}.zip", zipped.getvalue())
        atomic_write(out / f"{name}.pt", _torch_bytes({"torch": th.get_rng_state(), "numpy": np.random.get_state(),
                                                        "best": best_state}))
        _write_json(ckpt_file, {"decisions": row["decisions"], "model": f"{name}.zip", "state": f"{name}.pt",
                                "next_seed": model.sampler.next_seed, "wall_s": round(wall, 1), "curve": curve})
        for old in (out / "checkpoints").iterdir():
            if old.name not in (f"{row['decisions']}.zip", f"{row['decisions']}.pt"):
                old.unlink()
        publish()

    if resume:
        publish()  # what an interruption after the checkpoint may have left unwritten
    if not curve:
        evaluate(None)
    bar = tqdm(total=config.decisions, initial=min(model.num_timesteps, config.decisions), unit="decision",
               disable=not progress, desc=f"{config.algo} seed {seed}")
    next_eval = (model.num_timesteps // config.eval_every + 1) * config.eval_every
    recent: list[Replication] = []
    while model.num_timesteps < config.decisions:
        started, before = time.perf_counter(), model.num_timesteps
        model.learn(total_timesteps=config.n_steps, reset_num_timesteps=False, progress_bar=False)
        wall += time.perf_counter() - started
        recent += model.last_replications
        bar.update(model.num_timesteps - before)
        bar.set_postfix(dev_ratio=best["mean_ratio"] if best else None)
        if model.num_timesteps >= next_eval or model.num_timesteps >= config.decisions:
            evaluate(_summary(recent, scenarios))
            recent = []
            next_eval += config.eval_every
    bar.close()
    return {**run, "best": best, "curve": curve}


def _check_resumable(saved: dict, now: dict, path: Path) -> None:
    """Refuse a resume whose recipe or seed differs from the run's (``decisions`` may grow)."""
    if saved.get("training_seed") != now["training_seed"]:
        raise ValueError(f"{path}: the run has training seed {saved.get('training_seed')}, not {now['training_seed']}")
    old, new = {**MarlConfig().to_dict(), **saved.get("recipe", {})}, now["recipe"]  # a key added since: default
    for key in sorted(set(old) | set(new)):
        if key != "decisions" and old.get(key) != new.get(key):
            raise ValueError(f"{path}: the run's recipe has {key}={json.dumps(old.get(key))}, this one "
                             f"{json.dumps(new.get(key))}; resume with the run's recipe")


def _write_curve(path: Path, curve: list[dict]) -> None:
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(curve[0]))
    writer.writeheader()
    writer.writerows(curve)
    atomic_write(path, text.getvalue())


__all__ = ["MAX_RUN_SEED", "SEED_STRIDE", "STATS_OFFSET", "dev_evaluation", "input_stats", "make_sampler",
           "make_sharded_sampler", "ratio_to", "std_baseline", "train_marl", "write_scorer"]
