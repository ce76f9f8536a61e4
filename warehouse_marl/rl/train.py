"""Training the paper's DQN on the dispatching-agent env: ``warehouse-marl train``.

A run, in the order :func:`train` takes it:

1. Set-up: the run's folder, or the state of the run it resumes
   (``--resume``), or the model whose weights it starts from (``--init-from``).
2. The env (:func:`~warehouse_marl.rl.wrappers.training_env`) and the model
   (:func:`~warehouse_marl.rl.qrdqn.make_model`), as the config says
   (:class:`~warehouse_marl.rl.recipes.TrainConfig`, whose module describes the
   ``paper`` and ``cpu`` recipes).
3. Demonstrations: the expert's episodes stored in the replay buffer, if the
   recipe has them.
4. The learning loop (sb3's ``learn``); :class:`Monitor` logs every episode,
   evaluates the greedy net every ``eval_every`` steps and checkpoints every
   ``checkpoint_every``.
5. Finish: a last evaluation, the shipped weights, ``config.json`` and the plot.

A run writes into its folder: ``config.json`` (everything needed to rebuild
and reproduce the model, the command, budget and wall time), ``model.pt`` (the
online net's weights, tensors only), ``checkpoint.pt`` + ``state.json`` (for
``--resume``), ``episodes.csv`` (every training episode's outcome),
``eval.csv`` (periodic held-out evaluations), ``best.pt`` (the weights of the
best of them) and ``figure3.png`` (success, obstacle, conflict and traffic
rates per 1000 episodes, like the paper's Figure 3).

Held-out evaluation (:mod:`warehouse_marl.rl.held_out`): the greedy DQN answers
the live dispatch requests of STD replications on ``dev`` seeds (never
official ones); its success rate there is what ``paper-dqn`` will meet in the
simulator.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Callable

import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

from warehouse_marl._version import __version__
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.rl.greedy import GreedyDQN
from warehouse_marl.rl.held_out import evaluate_on_requests, rounded_rates
from warehouse_marl.rl.logs import EPISODE_FIELDS, EVAL_FIELDS, append_csv, figure3
from warehouse_marl.rl.qrdqn import PaperQRDQN, make_model, prefill_demonstrations
from warehouse_marl.rl.recipes import TrainConfig
from warehouse_marl.rl.weights import load_weights, read_weights, save_weights, warm_start_weights
from warehouse_marl.rl.wrappers import expert_for, training_env

__all__ = ["Monitor", "TrainConfig", "evaluate_on_requests", "train", "warm_start_steps"]

RUN_FILES = ("episodes.csv", "eval.csv", "state.json", "checkpoint.pt", "best.pt")  # what a fresh run clears


def train(config: TrainConfig, out: str | Path, *, resume: bool = False, init_from: str | Path | None = None,
          keep_best: bool = False, progress: bool = True, command: str | None = None) -> dict:
    """Train a model as ``config`` says, writing everything into ``out`` (module docstring).

    Args:
        config: The run.
        out: The run's folder (created).
        resume: Continue from ``out/checkpoint.pt``. The config must equal the
            saved one but for ``timesteps``, which may grow to extend a
            finished run (epsilon follows the new budget: with the cpu
            recipe it has long reached 0). The replay buffer and optimizer
            state are not saved: a resumed run refills the demonstrations
            and starts with a fresh optimizer.
        init_from: A trained model's folder (``model.pt`` + ``config.json``)
            whose weights start this run (a warm start; see
            :func:`~warehouse_marl.rl.weights.warm_start_weights`: an input
            channel this run adds, such as the route channel, starts with zero
            weights, so the first greedy actions are the old model's). Recorded
            in ``config.json`` as ``init_from``, with the folder's own
            ``init_from`` inside it; not with ``resume``.
        keep_best: Ship the weights of the best held-out evaluation (highest
            success, the earliest on ties) as ``model.pt`` instead of the last
            ones. The best is kept in ``best.pt`` either way, and
            ``config.json`` says which was shipped. The choice is made on the
            evaluation's dev seeds, so their success rate flatters it; judge it
            on other seeds (``benchmarks/expert_success.py --skip``).
        progress: A progress bar on stderr.
        command: The command line to record in ``config.json``.

    Returns:
        The shipped model's held-out evaluation, with the ``timesteps`` its weights had trained.
    """

    # 1. Set-up: a new run, a resumed one, or a warm start (checked before anything is written).
    out = Path(out)
    if init_from is not None and resume:
        raise ValueError("--init-from starts a new run; it cannot be combined with --resume")
    init_record = _init_record(Path(init_from)) if init_from is not None else None
    out.mkdir(parents=True, exist_ok=True)
    th.set_num_threads(config.threads)
    if resume:
        run = _resumed_run(config, out)
        init_record = run["init_from"]
    else:
        run = {"timesteps": 0, "episodes": 0, "wall_s": 0.0, "best": None, "commands": []}
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
    done_steps = run["timesteps"]

    # 2. The env and the model.
    env = training_env(config, labels=config.label_transitions)
    env.reset(seed=config.seed + done_steps)
    inner = env.unwrapped  # the DispatchEnv under any training wrapper
    model = make_model(env, config.dqn, seed=config.seed)
    if resume:
        load_weights(model, out / "checkpoint.pt")
        model.num_timesteps = done_steps
    elif init_from is not None:
        warm_start_weights(model, Path(init_from) / "model.pt")

    # 3. Demonstrations, kept in the replay buffer (refilled on resume: the buffer is not saved).
    demo_counts = {}
    if config.demo_transitions:
        expert = expert_for(config)
        demo_counts = prefill_demonstrations(model.replay_buffer, training_env(config),
                                             lambda env, obs, info: expert(env), config.demo_transitions,
                                             seed=config.seed + 10_000)

    # 4. Learn, with periodic held-out evaluations and checkpoints.
    greedy = GreedyDQN(model.policy, {"view": config.view, "route_horizon": config.route_horizon,
                                      "distance_channel": config.distance_channel})
    eval_seeds = seeds_for(inner.scenario_id, "dev", config.eval_seeds)
    meta = {
        "train": config.to_dict(),
        "dqn": config.dqn.to_dict(),
        "scenario": inner.scenario_id,
        "map": inner.map.name,
        "map_sha256": inner.map.sha256,
        "view": config.view,
        "route_horizon": config.route_horizon,
        "distance_channel": config.distance_channel,
        "num_frames": inner.num_frames,
        "frame_shape": list(inner.frame_shape),
        "max_steps": inner.max_steps,
        "package_version": __version__,
        "commands": run["commands"] + [command or ""],
        "demonstrations": demo_counts,
        "aids": config.aids(),
        "init_from": init_record,
    }
    (out / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    monitor = Monitor(model, lambda: evaluate_on_requests(greedy, inner.scenario_id, eval_seeds), out,
                      config, run, progress)
    remaining = config.timesteps - done_steps
    if remaining > 0:
        model.learn(remaining, callback=monitor, reset_num_timesteps=not resume)
    monitor.bar.close()

    # 5. Finish: the last evaluation (unless the loop just made it), the shipped weights, config.json, the plot.
    final = monitor.last_result if monitor.evaluated_now() else monitor.evaluate()
    monitor.save()  # after the final evaluation, which may be the best
    if keep_best:
        shutil.copyfile(out / "best.pt", out / "model.pt")
        shipped = monitor.best
    else:
        save_weights(model, out / "model.pt")
        shipped = {"timesteps": int(model.num_timesteps), **rounded_rates(final)}
    meta.update(wall_s=round(monitor.wall_s(), 1), timesteps=int(model.num_timesteps), episodes=monitor.episodes,
                final_eval=rounded_rates(final), best_eval=monitor.best, model="best" if keep_best else "last",
                model_eval=shipped)
    (out / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    prior = warm_start_steps(init_record)
    warm = f"; warm start: {prior:,} steps" if prior else ""
    figure3(out / "episodes.csv", out / "figure3.png",
            f"DQN training, {inner.scenario_id} ({config.recipe} recipe, {config.view} view{warm})")
    return shipped


class Monitor(BaseCallback):
    """The learning loop's bookkeeping: episode log, periodic held-out evaluation, checkpoints, progress bar.

    Writes ``episodes.csv`` (at each checkpoint), ``eval.csv``, ``best.pt``, ``checkpoint.pt`` and
    ``state.json`` into the run's folder.

    Args:
        model: The model being trained.
        evaluate: Runs one held-out evaluation of the model's current weights; its result.
        out: The run's folder.
        config: The run (``timesteps``, ``eval_every``, ``checkpoint_every``).
        run: Where the run stands (a new run: zeros): ``timesteps`` and ``episodes`` done, ``wall_s`` spent,
            and the ``best`` evaluation so far, as ``state.json`` holds them.
        progress: Show a progress bar on stderr.

    Attributes:
        episodes: Training episodes finished, over the whole run.
        best: ``{"timesteps", **rates}`` of the best evaluation so far (``None`` before the first).
        last_eval: The step of the last evaluation (or of the start).
        last_result: The last evaluation's result (``None`` before the first).
    """

    def __init__(self, model: PaperQRDQN, evaluate: Callable[[], dict], out: Path, config: TrainConfig,
                 run: dict, progress: bool):
        super().__init__()
        self.model = model  # learn() sets it too; a resumed run with no steps left evaluates without learn()
        self.run_evaluation = evaluate
        self.out = out
        self.eval_every, self.checkpoint_every = config.eval_every, config.checkpoint_every
        self.rows = []  # episodes.csv rows since the last checkpoint
        self.episodes, self.best = run["episodes"], run["best"]
        self.last_eval = self.last_ckpt = run["timesteps"]
        self.last_result = None
        self.bar = tqdm(total=config.timesteps, initial=run["timesteps"], unit="step", desc="train",
                        disable=not progress, file=sys.stderr)
        self.wall_before, self.started = run["wall_s"], time.perf_counter()

    def wall_s(self) -> float:
        """The run's wall time so far, the runs it resumes included."""
        return self.wall_before + time.perf_counter() - self.started

    def _on_step(self) -> bool:
        self.bar.update(1)
        for info, finished in zip(self.locals["infos"], self.locals["dones"]):
            if finished and "outcome" in info:
                self.episodes += 1
                self.rows.append({"episode": self.episodes, "timesteps": self.num_timesteps,
                                  "outcome": info["outcome"], "steps": info["steps"],
                                  "obstacle_hits": info["obstacle_hits"], "traffic": info["traffic"]})
        if self.eval_every and self.num_timesteps - self.last_eval >= self.eval_every:
            self.last_eval = self.num_timesteps
            self.evaluate()
        if self.num_timesteps - self.last_ckpt >= self.checkpoint_every:
            self.last_ckpt = self.num_timesteps
            self.save()
        return True

    def evaluated_now(self) -> bool:
        """Whether the last evaluation was of the model's current weights."""
        return bool(self.last_eval == self.model.num_timesteps and self.last_result)

    def evaluate(self) -> dict:
        """Evaluate the current weights: a row of ``eval.csv``, and ``best.pt`` if they are the best so far."""
        result = self.run_evaluation()
        rounded = rounded_rates(result)
        append_csv(self.out / "eval.csv", EVAL_FIELDS,
                   [{"timesteps": self.model.num_timesteps, "episodes": self.episodes, **rounded}])
        self.bar.set_postfix(success=f"{result['success']:.2f}", conflict=f"{result['conflict']:.2f}")
        self.last_eval, self.last_result = self.model.num_timesteps, result
        if self.best is None or rounded["success"] > self.best["success"]:  # as eval.csv has it
            self.best = {"timesteps": int(self.model.num_timesteps), **rounded}
            save_weights(self.model, self.out / "best.pt")
        return result

    def save(self) -> None:
        """A checkpoint: the new ``episodes.csv`` rows, ``checkpoint.pt`` and ``state.json``."""
        append_csv(self.out / "episodes.csv", EPISODE_FIELDS, self.rows)
        self.rows = []
        save_weights(self.model, self.out / "checkpoint.pt")
        (self.out / "state.json").write_text(json.dumps({"timesteps": self.model.num_timesteps,
                                                         "episodes": self.episodes, "wall_s": self.wall_s(),
                                                         "best": self.best}) + "\n")


def _init_record(init_from: Path) -> dict:
    """What ``config.json`` records of the run whose weights start this one; fails before anything is written."""
    try:
        init_config = json.loads((init_from / "config.json").read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"--init-from {init_from}: cannot read config.json ({exc})") from None
    try:
        read_weights(init_from / "model.pt")  # a corrupt file fails here, before the run's folder is touched
    except ValueError as exc:
        raise ValueError(f"--init-from {init_from}: {exc}") from None
    return {"folder": str(init_from), **{name: init_config.get(name) for name in (
        "scenario", "timesteps", "episodes", "wall_s", "aids", "commands", "init_from")}}


def _resumed_run(config: TrainConfig, out: Path) -> dict:
    """Where the run in ``out`` stands (``state.json``), checked against ``config``; its commands and warm start."""
    if not (out / "checkpoint.pt").is_file():
        raise FileNotFoundError(f"--resume: no checkpoint in {out}")
    saved = json.loads((out / "config.json").read_text())
    previous = TrainConfig.from_dict(saved["train"])
    if dataclasses.replace(previous, timesteps=config.timesteps) != config:
        raise ValueError(f"--resume: the arguments differ from the run in {out} (see its config.json); "
                         "only --timesteps may grow")
    state = json.loads((out / "state.json").read_text())
    if config.timesteps < state["timesteps"]:
        raise ValueError(f"--resume: --timesteps {config.timesteps} is below the {state['timesteps']} steps "
                         "already done")
    commands = list(saved.get("commands") or ([saved["command"]] if saved.get("command") else []))
    return {"timesteps": state["timesteps"], "episodes": state["episodes"], "wall_s": state["wall_s"],
            "best": state.get("best"), "commands": commands, "init_from": saved.get("init_from")}


def warm_start_steps(record: dict | None) -> int:
    """Env steps behind a run's starting weights: the ``init_from`` record's steps plus those of its own warm start.

    ``config.json`` nests the records when a warm-started run starts another; a record from before the nesting
    counts its own steps only.
    """
    total = 0
    while record:
        total += int(record.get("timesteps") or 0)
        record = record.get("init_from")
    return total
