"""Training the paper's DQN on the dispatching-agent env: ``warehouse-marl train``.

Two recipes:

- ``paper``: the paper's setup as far as it is stated: the Table 1 network, the
  global 110 x 110 view, paper-mode episodes, epsilon linear from 1 to 0 over
  1,000,000 steps (or the whole run if shorter), no aids. Out of reach on 2
  CPU cores (``benchmarks/train_speed.py``: about 16 env steps per second on one core).
- ``cpu`` (ours, the shipped models): the compact network, the egocentric view
  (the same 110 x 110 input re-centred on the dispatching AMR), ``des``
  episodes (real dispatch requests of the simulator under STD), demonstrations
  of the space-time planner (the best conflict-free path, which knows the
  active AMRs' routes) kept in the replay buffer, the planner's action as a
  label on every agent transition too (DAgger-style), a DQfD large-margin loss
  on the labels, a traffic penalty of 0.15 per step within 4 ft of an active
  AMR (which the planner optimises too), 3-step returns, and epsilon from 1 to
  0 over the first 20% of training. Every aid is a field of the saved config.

A run writes into its folder: ``config.json`` (everything needed to rebuild
and reproduce the model, the command, budget and wall time), ``model.pt`` (the
online net's weights, tensors only), ``checkpoint.pt`` + ``state.json`` (for
``--resume``), ``episodes.csv`` (every training episode's outcome),
``eval.csv`` (periodic held-out evaluations), ``best.pt`` (the weights of the
best of them) and ``figure3.png`` (success, obstacle, conflict and traffic
rates per 1000 episodes, like the paper's Figure 3).

Held-out evaluation: the greedy DQN answers the live dispatch requests of STD
replications on ``dev`` seeds (never official ones); its success rate there is
what ``paper-dqn`` will meet in the simulator.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import gymnasium as gym
import numpy as np

from warehouse_marl.envs.dispatch import REWARD_MOVE
from warehouse_marl.envs.dispatch_state import nearest_pickup_field
from warehouse_marl.rl.qrdqn import DQNConfig

EPISODE_FIELDS = ("episode", "timesteps", "outcome", "steps", "obstacle_hits", "traffic")
EVAL_FIELDS = ("timesteps", "episodes", "requests", "success", "conflict", "timeout", "mean_steps", "passes")


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        scenario: Scenario whose map and fleet the episodes come from.
        recipe: ``"cpu"`` or ``"paper"`` (module docstring); sets the defaults below.
        timesteps: Environment steps to train.
        view: ``"global"`` or ``"egocentric"``.
        mode: Episode generator, ``"paper"`` or ``"des"``.
        demo_transitions: Expert transitions stored as demonstrations before training (0: none).
        expert: The demonstrator: ``"planner"`` (the best conflict-free path
            in space-time, :meth:`DispatchEnv.planner_action`), ``"safe"``
            (shortest path that never steps into a conflict) or ``"shortest"``.
        label_transitions: Label every agent transition with the expert's
            action in its state (``info["expert_action"]``, DAgger-style;
            ours), so the large-margin loss also applies to the states the
            agent itself visits, not only to the demonstrations'.
        traffic_penalty: Reward subtracted for each step that ends within 4 ft
            of an active AMR (ours; 0 = the paper's rewards; the env's
            ``near_penalty``). The planner expert optimises the same return.
        route_horizon: Steps of the active AMRs' routes shown in an extra
            observation channel (ours; 0 = the paper's frames only; the env's
            ``route_horizon``).
        distance_channel: Show the grid steps to the nearest candidate pickup
            in an extra observation channel (ours; the env's ``distance_channel``).
        eval_every: Env steps between held-out evaluations (0: only at the end).
        eval_seeds: Dev seeds whose live requests each evaluation answers.
        checkpoint_every: Env steps between checkpoints.
        seed: Seeds the env, the model and the demonstrations.
        threads: Torch CPU threads (1 is fastest on a shared 2-core machine).
        shaping: Potential-based reward shaping (ours; 0 = off): each step adds
            ``gamma * phi(s') - phi(s)`` with ``phi = -shaping * (grid steps to
            the nearest candidate pickup)`` and ``phi = 0`` once the episode
            ends, which leaves the optimal policy unchanged (Ng et al. 1999).
        dqn: The network and learning settings.
    """

    scenario: str = "S2A3"
    recipe: Literal["cpu", "paper"] = "cpu"
    timesteps: int = 100_000
    view: Literal["global", "egocentric"] = "egocentric"
    mode: Literal["paper", "des"] = "des"
    demo_transitions: int = 20_000
    expert: Literal["planner", "safe", "shortest"] = "safe"
    label_transitions: bool = False
    traffic_penalty: float = 0.0
    route_horizon: int = 0
    distance_channel: bool = False
    eval_every: int = 10_000
    eval_seeds: int = 10
    checkpoint_every: int = 10_000
    seed: int = 0
    threads: int = 1
    shaping: float = 0.0
    dqn: DQNConfig = field(default_factory=DQNConfig)

    def __post_init__(self) -> None:
        if self.recipe not in ("cpu", "paper"):
            raise ValueError(f"TrainConfig.recipe must be 'cpu' or 'paper', got {self.recipe!r}")
        if self.view not in ("global", "egocentric"):
            raise ValueError(f"TrainConfig.view must be 'global' or 'egocentric', got {self.view!r}")
        if self.mode not in ("paper", "des"):
            raise ValueError(f"TrainConfig.mode must be 'paper' or 'des', got {self.mode!r}")
        if self.expert not in ("planner", "safe", "shortest"):
            raise ValueError(f"TrainConfig.expert must be 'planner', 'safe' or 'shortest', got {self.expert!r}")
        if not isinstance(self.distance_channel, bool):
            raise ValueError(f"TrainConfig.distance_channel must be a bool, got {self.distance_channel!r}")
        if not isinstance(self.label_transitions, bool):
            raise ValueError(f"TrainConfig.label_transitions must be a bool, got {self.label_transitions!r}")
        if not 0 <= self.traffic_penalty <= 10:
            raise ValueError(f"TrainConfig.traffic_penalty must be in [0, 10], got {self.traffic_penalty!r}")
        for name, lo in (("timesteps", 1), ("demo_transitions", 0), ("route_horizon", 0), ("eval_every", 0),
                         ("eval_seeds", 1), ("checkpoint_every", 1), ("threads", 1)):
            value = getattr(self, name)
            if not isinstance(value, int) or value < lo:
                raise ValueError(f"TrainConfig.{name} must be an integer >= {lo}, got {value!r}")
        if self.route_horizon > 31:
            raise ValueError(f"TrainConfig.route_horizon must be at most 31, got {self.route_horizon!r}")
        if not 0 <= self.shaping <= 10:
            raise ValueError(f"TrainConfig.shaping must be in [0, 10], got {self.shaping!r}")

    @classmethod
    def for_recipe(cls, recipe: str, **changes) -> TrainConfig:
        """The recipe's defaults with ``changes`` applied (``dqn`` changes as a dict of DQNConfig fields)."""
        dqn_changes = dict(changes.pop("dqn", {}) or {})
        timesteps = changes.get("timesteps", cls.timesteps)
        if recipe == "paper":
            base = dict(view="global", mode="paper", demo_transitions=0)
            dqn = DQNConfig(arch="paper", exploration_fraction=min(1.0, 1_000_000 / timesteps))
        elif recipe == "cpu":
            base = dict(view="egocentric", mode="des", demo_transitions=20_000, expert="planner",
                        label_transitions=True, traffic_penalty=0.15)
            dqn = DQNConfig(arch="compact", n_step=3, margin_loss_weight=1.0, demo_priority_bonus=1.0,
                            exploration_fraction=0.2, buffer_size=min(200_000, timesteps + 50_000))
        else:
            raise ValueError(f"recipe must be 'cpu' or 'paper', got {recipe!r}")
        base.update(changes)
        return cls(recipe=recipe, dqn=dqn.replace(**dqn_changes), **base)

    def to_dict(self) -> dict:
        """JSON-ready."""
        data = dataclasses.asdict(self)
        data["dqn"] = self.dqn.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        data = dict(data)
        data.setdefault("route_horizon", 0)  # runs from before the route and distance channels
        data.setdefault("distance_channel", False)
        data["dqn"] = DQNConfig.from_dict(data["dqn"])
        return cls(**data)


def _make_env(config: TrainConfig, render_mode=None, labels: bool = False):
    from warehouse_marl.envs.dispatch import DispatchEnv

    env = DispatchEnv(scenario=config.scenario, view=config.view, mode=config.mode, render_mode=render_mode,
                      near_penalty=config.traffic_penalty, route_horizon=config.route_horizon,
                      distance_channel=config.distance_channel)
    if config.shaping:
        env = PotentialShaping(env, config.shaping, config.dqn.gamma)
    return ExpertLabels(env, _expert(config)) if labels else env


class ExpertLabels(gym.Wrapper):
    """Puts the expert's action in the state before each step into ``info["expert_action"]`` (ours).

    The replay buffer stores it with the transition and the large-margin loss
    pulls the greedy action towards it in the states the agent visits
    (DAgger-style labelling; the expert sees the active AMRs' routes, the
    network only the frames). Rewards and observations are unchanged.

    Args:
        env: The dispatching-agent env (possibly wrapped).
        expert: ``expert(env) -> action`` for the current state.
    """

    def __init__(self, env, expert):
        super().__init__(env)
        self.expert = expert
        self._label = -1

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._label = self.expert(self.env)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = {**info, "expert_action": self._label}
        self._label = -1 if terminated or truncated else self.expert(self.env)
        return obs, reward, terminated, truncated, info


class PotentialShaping(gym.Wrapper):
    """Potential-based shaping (see ``TrainConfig.shaping``) for the dispatching-agent env.

    Adds ``gamma * phi(s') - phi(s)`` to each reward, with ``phi = -scale *
    grid steps to the nearest candidate pickup`` and ``phi = 0`` once the
    episode ends. A training aid only: the env itself keeps the paper's rewards.
    """

    def __init__(self, env, scale: float, gamma: float):
        super().__init__(env)
        self.scale, self.gamma = float(scale), float(gamma)
        self._field, self._phi = None, 0.0

    def _potential(self) -> float:
        steps = self._field[self.env.unwrapped.agent_cell]
        return -self.scale * float(max(steps, 0))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        inner = self.env.unwrapped
        self._field = nearest_pickup_field(inner.map, inner.state.pickups)
        self._phi = self._potential()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = 0.0 if terminated or truncated else self._potential()
        reward = float(reward) + self.gamma * phi - self._phi
        self._phi = phi
        return obs, reward, terminated, truncated, info


def _expert(config: TrainConfig):
    """``expert(env) -> action`` for the config's demonstrator."""
    if config.expert == "planner":
        near_cost = config.traffic_penalty / abs(REWARD_MOVE)  # the planner counts in moves
        return lambda env: env.unwrapped.planner_action(near_cost)
    if config.expert == "safe":
        return lambda env: env.unwrapped.safe_expert_action()
    return lambda env: env.unwrapped.expert_action()


def evaluate_on_requests(greedy, scenario_id: str, seeds) -> dict:
    """Answer the live requests of STD replications with the greedy DQN; outcome rates.

    The replications go on with STD's choices, so every policy is scored on
    the same requests. Requests whose AMR already stands on a pickup need no
    rollout and are not counted.
    """
    from warehouse_marl.policies import make_policy
    from warehouse_marl.policies.rollout import task_at_agent
    from warehouse_marl.scenarios import get_scenario

    scenario = get_scenario(scenario_id)
    counts = {"success": 0, "conflict": 0, "timeout": 0}
    steps = passes = 0
    std = make_policy("std")
    for seed in seeds:
        sim = scenario.simulation(seed)
        while sim.request is not None:
            request = sim.request
            if task_at_agent(request) is None:
                info = greedy.rollout(request)
                counts[info["outcome"]] += 1
                steps += info["steps"]
                passes += info["traffic"]
            sim.dispatch(std(request))
    total = sum(counts.values())
    rates = {k: v / max(total, 1) for k, v in counts.items()}
    return {"requests": total, **rates, "mean_steps": steps / max(total, 1), "passes": passes / max(total, 1)}


def figure3(episodes_csv: Path, out: Path, title: str, window: int | None = None) -> None:
    """Success, obstacle, conflict and traffic rates per ``window`` training episodes (the paper's Figure 3).

    ``window`` defaults to the paper's 1000 for runs of 20,000 episodes or more, else about a twentieth of the run.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    rows = list(csv.DictReader(episodes_csv.open()))
    if not rows:
        return
    outcome = np.array([r["outcome"] for r in rows])
    obstacle = np.array([int(r["obstacle_hits"]) > 0 for r in rows])
    traffic = np.array([int(r["traffic"]) > 0 for r in rows])
    if window is None:
        window = 1000 if len(rows) >= 20_000 else max(1, len(rows) // 20)
    n = len(rows) // window
    if n == 0:
        window, n = 1, len(rows)
    x = (np.arange(n) + 1) * window
    series = {
        "success": (outcome == "success"),
        "obstacle": obstacle,
        "conflict": (outcome == "conflict"),
        "traffic": traffic,
    }
    fig = Figure(figsize=(7, 4), dpi=110)
    ax = fig.add_subplot()
    for label, values in series.items():
        rates = values[: n * window].reshape(n, window).mean(axis=1) * 100
        ax.plot(x, rates, label=f"{label} rate")
    ax.set_xlabel("training episodes")
    ax.set_ylabel(f"% of episodes (per {window})")
    ax.set_ylim(0, 100)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="center right")
    fig.tight_layout()
    fig.savefig(out)


def _append_csv(path: Path, fields, rows) -> None:
    new = not path.exists()
    with path.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        if new:
            writer.writeheader()
        writer.writerows(rows)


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
            :func:`~warehouse_marl.rl.qrdqn.warm_start_weights`: an input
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
        The final held-out evaluation.
    """
    import torch as th
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    from warehouse_marl import __version__
    from warehouse_marl.evaluation.seeds import seeds_for
    from warehouse_marl.policies.paper_dqn import GreedyDQN
    from warehouse_marl.rl.qrdqn import (
        load_weights,
        make_model,
        prefill_demonstrations,
        read_weights,
        save_weights,
        warm_start_weights,
    )

    out = Path(out)
    init_config = None
    if init_from is not None:  # checked before anything is written
        if resume:
            raise ValueError("--init-from starts a new run; it cannot be combined with --resume")
        init_from = Path(init_from)
        try:
            init_config = json.loads((init_from / "config.json").read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"--init-from {init_from}: cannot read config.json ({exc})") from None
        try:
            read_weights(init_from / "model.pt")  # a corrupt file fails here, before the run's folder is touched
        except ValueError as exc:
            raise ValueError(f"--init-from {init_from}: {exc}") from None
    out.mkdir(parents=True, exist_ok=True)
    th.set_num_threads(config.threads)
    state_path, checkpoint, best_path = out / "state.json", out / "checkpoint.pt", out / "best.pt"
    done_steps, episodes, wall_before, best = 0, 0, 0.0, None
    if resume:
        if not checkpoint.is_file():
            raise FileNotFoundError(f"--resume: no checkpoint in {out}")
        saved = json.loads((out / "config.json").read_text())
        previous = TrainConfig.from_dict(saved["train"])
        if dataclasses.replace(previous, timesteps=config.timesteps) != config:
            raise ValueError(f"--resume: the arguments differ from the run in {out} (see its config.json); "
                             "only --timesteps may grow")
        state = json.loads(state_path.read_text())
        done_steps, episodes, wall_before = state["timesteps"], state["episodes"], state["wall_s"]
        best = state.get("best")
        init_record = saved.get("init_from")
        if config.timesteps < done_steps:
            raise ValueError(f"--resume: --timesteps {config.timesteps} is below the {done_steps} steps already done")
        commands = list(saved.get("commands") or ([saved["command"]] if saved.get("command") else []))
    else:
        commands, init_record = [], None
        if init_config is not None:
            init_record = {"folder": str(init_from), "scenario": init_config.get("scenario"),
                           "timesteps": init_config.get("timesteps"), "episodes": init_config.get("episodes"),
                           "wall_s": init_config.get("wall_s"), "aids": init_config.get("aids"),
                           "commands": init_config.get("commands"), "init_from": init_config.get("init_from")}
        for name in ("episodes.csv", "eval.csv", "state.json", "checkpoint.pt", "best.pt"):
            (out / name).unlink(missing_ok=True)

    env = _make_env(config, labels=config.label_transitions)
    env.reset(seed=config.seed + done_steps)
    inner = env.unwrapped  # the DispatchEnv under any training wrapper
    scenario_id = inner.scenario_id
    model = make_model(env, config.dqn, seed=config.seed)
    if resume:
        load_weights(model, checkpoint)
        model.num_timesteps = done_steps
    elif init_from is not None:
        warm_start_weights(model, init_from / "model.pt")
    if config.demo_transitions:
        demo_env = _make_env(config)
        expert = _expert(config)
        demo_counts = prefill_demonstrations(model.replay_buffer, demo_env, lambda env, obs, info: expert(env),
                                             config.demo_transitions, seed=config.seed + 10_000)
    else:
        demo_counts = {}
    eval_seeds = seeds_for(scenario_id, "dev", config.eval_seeds)
    greedy = GreedyDQN(model.policy, {"view": config.view, "route_horizon": config.route_horizon,
                                      "distance_channel": config.distance_channel})
    meta = {
        "train": config.to_dict(),
        "dqn": config.dqn.to_dict(),
        "scenario": scenario_id,
        "map": inner.map.name,
        "map_sha256": inner.map.sha256,
        "view": config.view,
        "route_horizon": config.route_horizon,
        "distance_channel": config.distance_channel,
        "num_frames": inner.num_frames,
        "frame_shape": list(inner.frame_shape),
        "max_steps": inner.max_steps,
        "package_version": __version__,
        "commands": commands + [command or ""],
        "demonstrations": demo_counts,
        "aids": _aids(config),
        "init_from": init_record,
    }
    (out / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    started = time.perf_counter()

    class Monitor(BaseCallback):
        """Episode log, periodic held-out evaluation, checkpoints and the progress bar."""

        def __init__(self):
            super().__init__()
            self.rows, self.episodes = [], episodes
            self.bar = tqdm(total=config.timesteps, initial=done_steps, unit="step", desc="train",
                            disable=not progress, file=sys.stderr)
            self.last_eval = self.last_ckpt = done_steps
            self.last_result = None
            self.best = best  # {"timesteps", "success"} of the best evaluation so far

        def _on_step(self) -> bool:
            self.bar.update(1)
            for info, finished in zip(self.locals["infos"], self.locals["dones"]):
                if finished and "outcome" in info:
                    self.episodes += 1
                    self.rows.append({"episode": self.episodes, "timesteps": self.num_timesteps,
                                      "outcome": info["outcome"], "steps": info["steps"],
                                      "obstacle_hits": info["obstacle_hits"], "traffic": info["traffic"]})
            if config.eval_every and self.num_timesteps - self.last_eval >= config.eval_every:
                self.last_eval = self.num_timesteps
                self.evaluate()
            if self.num_timesteps - self.last_ckpt >= config.checkpoint_every:
                self.last_ckpt = self.num_timesteps
                self.save()
            return True

        def evaluate(self) -> dict:
            result = evaluate_on_requests(greedy, scenario_id, eval_seeds)
            rounded = _rounded(result)
            _append_csv(out / "eval.csv", EVAL_FIELDS,
                        [{"timesteps": model.num_timesteps, "episodes": self.episodes, **rounded}])
            self.bar.set_postfix(success=f"{result['success']:.2f}", conflict=f"{result['conflict']:.2f}")
            self.last_eval, self.last_result = model.num_timesteps, result
            if self.best is None or rounded["success"] > self.best["success"]:  # as eval.csv has it
                self.best = {"timesteps": int(model.num_timesteps), **rounded}
                save_weights(model, best_path)
            return result

        def save(self) -> None:
            _append_csv(out / "episodes.csv", EPISODE_FIELDS, self.rows)
            self.rows = []
            save_weights(model, checkpoint)
            state_path.write_text(json.dumps({"timesteps": model.num_timesteps, "episodes": self.episodes,
                                              "wall_s": wall_before + time.perf_counter() - started,
                                              "best": self.best}) + "\n")

    monitor = Monitor()
    remaining = config.timesteps - done_steps
    if remaining > 0:
        model.learn(remaining, callback=monitor, reset_num_timesteps=not resume)
    monitor.bar.close()
    last_done = monitor.last_eval == model.num_timesteps and monitor.last_result
    final = monitor.last_result if last_done else monitor.evaluate()
    monitor.save()  # after the final evaluation, which may be the best
    if keep_best:
        shutil.copyfile(best_path, out / "model.pt")
        shipped = monitor.best
    else:
        save_weights(model, out / "model.pt")
        shipped = {"timesteps": int(model.num_timesteps), **_rounded(final)}
    wall = wall_before + time.perf_counter() - started
    meta.update(wall_s=round(wall, 1), timesteps=int(model.num_timesteps), episodes=monitor.episodes,
                final_eval=_rounded(final),
                best_eval=monitor.best, model="best" if keep_best else "last", model_eval=shipped)
    (out / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
    prior = warm_start_steps(init_record)
    warm = f"; warm start: {prior:,} steps" if prior else ""
    figure3(out / "episodes.csv", out / "figure3.png",
            f"DQN training, {scenario_id} ({config.recipe} recipe, {config.view} view{warm})")
    return shipped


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


def _rounded(result: dict) -> dict:
    """An evaluation's rates rounded to 4 places, as ``eval.csv`` and ``config.json`` hold them."""
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in result.items()}


def _aids(config: TrainConfig) -> list[str]:
    """The departures from the paper's recipe, named."""
    aids = []
    if config.dqn.arch != "paper":
        aids.append(f"{config.dqn.arch} network instead of Table 1")
    if config.view != "global":
        aids.append(f"{config.view} view")
    if config.mode != "paper":
        aids.append(f"{config.mode} episodes")
    if config.demo_transitions:
        aids.append(f"{config.demo_transitions} {config.expert}-expert demonstrations")
    if config.label_transitions:
        aids.append(f"{config.expert}-expert labels on every agent transition (DAgger-style)")
    if config.route_horizon:
        aids.append(f"route channel: the active AMRs' next {config.route_horizon} cells as an extra input")
    if config.distance_channel:
        aids.append("distance channel: grid steps to the nearest pickup as an extra input")
    if config.traffic_penalty:
        aids.append(f"traffic penalty {config.traffic_penalty} per step within 4 ft of an active AMR")
    if config.dqn.margin_loss_weight:
        aids.append(f"DQfD margin loss (weight {config.dqn.margin_loss_weight})")
    if config.dqn.n_step > 1:
        aids.append(f"{config.dqn.n_step}-step returns")
    if config.shaping:
        aids.append(f"potential-based shaping ({config.shaping} per grid step to the nearest pickup)")
    return aids
