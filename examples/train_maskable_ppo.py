"""Train one MaskablePPO policy shared by every AMR on the AEC env, then evaluate it like ``warehouse-marl evaluate``.

Usage::

    python examples/train_maskable_ppo.py --scenario S2A4 --timesteps 50000
    python examples/train_maskable_ppo.py --scenario S1A2 --obs-type image --timesteps 20000 --save ppo_s1a2.pt

Every AMR is an agent of the PettingZoo AEC env (``warehouse_marl.envs.aec``) and all of them use the same
network. PettingZoo's action-mask tutorial pattern connects the AEC env to sb3-contrib: :class:`SharedPolicyEnv`
is a Gymnasium env whose observation and ``action_masks()`` are those of the AMR whose dispatch request is
pending, so any AMR's decision is a step of one shared policy.

How transitions are cut (``--transitions``):

* ``amr`` (default): each AMR's transition runs from its decision to *its own* next decision (or the end of
  the replication), with the reward the AEC env accumulated for that AMR in between: the semi-MDP of each
  agent. A single Gymnasium stream cannot present transitions this way (the AMRs' decisions interleave), so
  :class:`PerAmrMaskablePPO` collects whole replications through the AEC env and writes each AMR's
  trajectory into the rollout buffer as one contiguous episode; GAE then bootstraps every transition from the
  same AMR's next decision. When the buffer fills in the middle of a replication, the trajectory that is cut
  is bootstrapped from its next decision's value and the rest of that replication is dropped (on-policy data
  only).
* ``fleet``: the tutorial's plain Gymnasium stream, ``MaskablePPO.learn`` unchanged: a transition runs from
  one decision to the next decision of any AMR, with the cost accrued in between. The rewards are
  cooperative, so with ``gamma = 1`` the return from every decision is the same as in ``amr`` mode.

The policy (``--policy``): ``slots`` (default for features) scores every task slot with one shared network
(:class:`SlotFeatures`), so what it learns about one slot holds for all; ``mlp`` is SB3's plain MLP over the
whole vector; image observations use SB3's CNN policy. Measured on S2A4 with the defaults (50,000 training
decisions, 100 s alone on one core of the 2-core dev machine, seed 0), on 20 dev seeds: ``slots`` MFT 194.0
vs STD 197.5 (paired Diff. 3.5, 95% CI [-2.8, 9.8]), makespan 367.6 vs 364.4; ``mlp`` with the same budget
stayed near random dispatching (MFT 235.8; random 241.6).

Discounting is per decision (``gamma`` per transition, not per time step); the AEC env's
``infos["elapsed"]`` would allow semi-MDP discounting, which SB3's buffer does not do.

After training, the policy dispatches (greedily, masked) through the AEC env on the scenario's *dev* seeds,
and STD runs on the same seeds (paired); the report has the layout of ``warehouse-marl evaluate`` (the paper's
Tables 2-5: traffic, distance, makespan, MFT). Training replications use training seeds (``>= 2**31``), never
evaluation seeds.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Sequence

import gymnasium
import numpy as np
import torch as th
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.buffers import MaskableRolloutBuffer
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.utils import obs_as_tensor
from torch import nn

from warehouse_marl.cli import format_report
from warehouse_marl.core.scenarios import Scenario, custom_scenario, get_scenario
from warehouse_marl.core.seeds import TRAINING_SEED_BASE
from warehouse_marl.envs.aec import (
    AMR_FEATURES,
    GLOBAL_FEATURES,
    OBS_TYPES,
    REWARD_TYPES,
    TASK_FEATURES,
    WarehouseAecEnv,
)
from warehouse_marl.evaluation import MEASURES, evaluate, seeds_for, summarize

TRANSITIONS = ("amr", "fleet")
POLICIES = ("slots", "mlp")


class SlotFeatures(BaseFeaturesExtractor):
    """Scores every task slot with one shared network: the inductive bias of task selection.

    The ``"features"`` vector is split into its documented blocks (global, one per AMR, one per task slot).
    A context network reads the global and AMR blocks (the observing AMR's first); a slot network reads each
    slot's features with that context and gives the slot a score, the same function for every slot, so what
    is learnt about one slot holds for all. The output is ``[scores (max_tasks), value features]``;
    :class:`SlotPolicy` uses the scores as the action logits.

    Args:
        observation_space: The ``"observation"`` space of the AEC env (``obs_type="features"``).
        num_amrs: AMR blocks in the vector.
        max_tasks: Task slots in the vector.
        hidden: Width of the hidden layers.
    """

    def __init__(self, observation_space, num_amrs: int, max_tasks: int, hidden: int = 64):
        self.num_amrs, self.max_tasks, self.hidden = num_amrs, max_tasks, hidden
        super().__init__(observation_space, features_dim=max_tasks + 2 * hidden)
        context = len(GLOBAL_FEATURES) + num_amrs * len(AMR_FEATURES)
        self.context = nn.Sequential(nn.Linear(context, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh())
        self.slot = nn.Sequential(nn.Linear(len(TASK_FEATURES) + hidden, hidden), nn.Tanh(),
                                  nn.Linear(hidden, hidden), nn.Tanh())
        self.score = nn.Linear(hidden, 1)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        split = len(GLOBAL_FEATURES) + self.num_amrs * len(AMR_FEATURES)
        context = self.context(observations[:, :split])  # (B, hidden)
        tasks = observations[:, split:].reshape(len(observations), self.max_tasks, len(TASK_FEATURES))
        joined = th.cat([tasks, context[:, None, :].expand(-1, self.max_tasks, -1)], dim=2)
        slots = self.slot(joined)  # (B, max_tasks, hidden)
        scores = self.score(slots)[:, :, 0]  # (B, max_tasks)
        valid = tasks[:, :, :1]  # the "valid" feature
        pooled = (slots * valid).sum(1) / valid.sum(1).clamp(min=1.0)
        return th.cat([scores, context, pooled], dim=1)


class SlotPolicy(MaskableActorCriticPolicy):
    """Actor-critic whose action logits are :class:`SlotFeatures`' slot scores; the critic is an MLP on the rest."""

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor):
        return self.action_dist.proba_distribution(action_logits=latent_pi[:, : self.action_space.n])


class SharedPolicyEnv(gymnasium.Env):
    """A Gymnasium view of the AEC env for one policy shared by all AMRs (PettingZoo's action-mask tutorial).

    The observation is that of the AMR whose request is pending (``agent_selection``) and
    :meth:`action_masks` is its mask, which is what sb3-contrib's ``MaskablePPO`` looks for. ``step`` applies
    the action for that AMR and returns the next pending AMR's observation, with the reward the acting AMR
    received in that AEC step (the cost accrued until the next decision, plus any invalid-action penalty).
    When the replication ends, the done agents are stepped with ``None`` here, so the episode ends cleanly.

    Args:
        aec_env: A :class:`~warehouse_marl.envs.aec.WarehouseAecEnv` (bare, not wrapped).
    """

    metadata = {"render_modes": []}

    def __init__(self, aec_env: WarehouseAecEnv):
        super().__init__()
        self.aec = aec_env
        first = aec_env.possible_agents[0]
        self.observation_space = aec_env.observation_space(first)["observation"]
        self.action_space = aec_env.action_space(first)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a training replication: seed ``s`` maps to training seed ``2**31 + s``; ``None`` draws the next one."""
        super().reset(seed=seed)
        self.aec.reset(seed=None if seed is None else TRAINING_SEED_BASE + int(seed))
        return self.aec.observe(self.aec.agent_selection)["observation"], {}

    def step(self, action):
        """Dispatch for the pending AMR; returns the next pending AMR's observation."""
        aec = self.aec
        agent = aec.agent_selection
        aec.step(int(np.asarray(action).reshape(())))
        reward = float(aec.rewards[agent])
        info = dict(aec.infos[agent])
        if aec.terminations[agent] or aec.truncations[agent]:
            terminated = bool(aec.terminations[agent])
            obs = aec.observe(agent)["observation"]
            while aec.agents:  # the dead-agent steps; they carry no reward
                aec.step(None)
            return obs, reward, terminated, not terminated, info
        return aec.observe(aec.agent_selection)["observation"], reward, False, False, info

    def action_masks(self) -> np.ndarray:
        """``(max_tasks,) bool``: the pending AMR's valid task slots."""
        return self.aec.action_mask().astype(bool)


class PerAmrMaskablePPO(MaskablePPO):
    """MaskablePPO whose transitions run from each AMR's decision to that AMR's next one.

    Only ``collect_rollouts`` changes: it plays whole replications through the AEC env behind the training
    env (a :class:`SharedPolicyEnv` in a one-env ``DummyVecEnv``) and writes each AMR's trajectory into the
    rollout buffer as a contiguous episode. ``num_timesteps`` counts decisions.
    """

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps, use_masking=True) -> bool:
        """Fill ``rollout_buffer`` with per-AMR trajectories of whole replications (see the module docstring)."""
        assert isinstance(rollout_buffer, MaskableRolloutBuffer) and env.num_envs == 1
        aec = env.envs[0].unwrapped.aec
        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        callback.on_rollout_start()
        filled, last_value, last_done = 0, None, True
        while filled < n_rollout_steps:
            trajectories = self._play_replication(aec, callback)
            if trajectories is None:
                return False
            for steps in trajectories:
                for k, step in enumerate(steps):
                    if filled == n_rollout_steps:
                        break
                    rollout_buffer.add(
                        step["obs"][None], np.array([[step["action"]]]), np.array([step["reward"]], np.float32),
                        np.array([k == 0]), step["value"], step["log_prob"], action_masks=step["mask"][None],
                    )
                    filled += 1
                    last_done = k + 1 == len(steps)
                    last_value = None if last_done else steps[k + 1]["value"]
        if last_value is None:
            last_value = th.zeros((1, 1), device=self.device)
        rollout_buffer.compute_returns_and_advantage(last_values=last_value, dones=np.array([last_done]))
        callback.on_rollout_end()
        return True

    def _play_replication(self, aec: WarehouseAecEnv, callback) -> list[list[dict]] | None:
        """One replication under the current policy: per AMR, its decisions with their rewards.

        Returns ``None`` if a callback asked to stop.
        """
        aec.reset()
        steps: dict[str, list[dict]] = {agent: [] for agent in aec.possible_agents}
        pending: dict[str, dict] = {}
        started = time.time()
        episode_return, decisions = 0.0, 0
        for agent in aec.agent_iter():
            obs, reward, terminated, truncated, _ = aec.last()
            if agent in pending:  # the AMR's previous transition ends here
                step = pending.pop(agent)
                step["reward"] = reward
                steps[agent].append(step)
            if agent == aec.possible_agents[0]:
                episode_return += reward
            if terminated or truncated:
                if truncated and steps[agent]:  # time limit: bootstrap from the state it was cut in
                    with th.no_grad():
                        value = self.policy.predict_values(obs_as_tensor(obs["observation"][None], self.device))
                    steps[agent][-1]["reward"] += self.gamma * float(value.item())
                aec.step(None)
                continue
            mask = obs["action_mask"].astype(bool)
            with th.no_grad():
                tensor = obs_as_tensor(obs["observation"][None], self.device)
                action, value, log_prob = self.policy(tensor, action_masks=mask[None])
            action = int(action.cpu().numpy().reshape(()))
            pending[agent] = {"obs": obs["observation"], "mask": mask, "action": action, "value": value,
                              "log_prob": log_prob}
            aec.step(action)
            decisions += 1
            self.num_timesteps += 1
            callback.update_locals(locals())
            if not callback.on_step():
                return None
        self.ep_info_buffer.extend([{"r": episode_return, "l": decisions, "t": time.time() - started}])
        return [steps[agent] for agent in aec.possible_agents]


def make_aec(scenario: Scenario, obs_type: str, reward: str) -> WarehouseAecEnv:
    """The bare AEC env of ``scenario``."""
    return WarehouseAecEnv(scenario, obs_type=obs_type, reward=reward)


def run_policy(model, scenario: Scenario, seeds: Sequence[int], obs_type: str) -> list[dict]:
    """Dispatch greedily with ``model`` (masked) through the AEC env; one metrics dict per seed."""
    aec = make_aec(scenario, obs_type, "flow_time")
    rows = []
    for seed in seeds:
        aec.reset(seed=int(seed))
        for agent in aec.agent_iter():
            obs, _, terminated, truncated, _ = aec.last()
            if terminated or truncated:
                aec.step(None)
                continue
            action, _ = model.predict(obs["observation"], action_masks=obs["action_mask"].astype(bool),
                                      deterministic=True)
            aec.step(int(np.asarray(action).reshape(())))
        rows.append({"seed": int(seed), **aec.final_metrics()})
    return rows


def build_parser() -> argparse.ArgumentParser:
    """The command-line flags (each documented in ``--help``)."""
    parser = argparse.ArgumentParser(
        description="Train one MaskablePPO policy shared by every AMR on the warehouse_marl AEC env, then "
        "compare it with STD on the scenario's dev seeds (the layout of `warehouse-marl evaluate`).",
    )
    add = parser.add_argument
    add("--scenario", default="S2A4", help="registered scenario id or name (default: S2A4)")
    add("--map", default=None, help="a custom map file instead of --scenario (needs --num-amrs)")
    add("--num-amrs", type=int, default=None, help="fleet size of the custom map")
    add("--obs-type", choices=OBS_TYPES, default="features",
        help="observation: 'features' (MLP policy) or 'image' (CNN policy; maps of at least 36x36 cells)")
    add("--reward", choices=REWARD_TYPES, default="flow_time", help="training reward of the AEC env")
    add("--policy", choices=POLICIES, default="slots",
        help="for features: 'slots' scores each task slot with one shared network (SlotFeatures); 'mlp' is "
        "SB3's plain MLP over the whole vector (--net-arch). Image observations always use SB3's CNN policy")
    add("--transitions", choices=TRANSITIONS, default="amr",
        help="'amr': each AMR's transition runs to its own next decision; 'fleet': to the next decision of "
        "any AMR (the plain tutorial stream)")
    add("--timesteps", type=int, default=50_000, help="training decisions (environment steps)")
    add("--n-steps", type=int, default=1024, help="decisions per PPO rollout")
    add("--batch-size", type=int, default=128, help="PPO minibatch size")
    add("--n-epochs", type=int, default=10, help="PPO epochs per rollout")
    add("--learning-rate", type=float, default=3e-4, help="Adam learning rate")
    add("--gamma", type=float, default=0.99, help="discount per decision")
    add("--gae-lambda", type=float, default=0.95, help="GAE lambda")
    add("--ent-coef", type=float, default=0.01, help="entropy bonus")
    add("--net-arch", default="128,128", help="hidden layer sizes of the 'mlp' policy and of the CNN policy's heads")
    add("--hidden", type=int, default=64, help="hidden width of the 'slots' policy")
    add("--seed", type=int, default=0, help="seed of the network, the sampling and the training replications")
    add("--eval-seeds", type=int, default=20, help="dev seeds to evaluate on (PPO and STD, paired)")
    add("--torch-threads", type=int, default=1, help="torch CPU threads (1 is fastest for batch-1 inference)")
    add("--save", default=None, help="write the trained policy's weights (a torch state dict) to this path")
    add("--verbose", type=int, default=0, help="SB3 verbosity (1 prints training statistics)")
    return parser


def resolve_scenario(args: argparse.Namespace) -> Scenario:
    """The scenario the flags name."""
    if args.map is not None:
        if args.num_amrs is None:
            raise SystemExit("--map needs --num-amrs")
        return custom_scenario(args.map, args.num_amrs)
    return get_scenario(args.scenario)


def main(argv: Sequence[str] | None = None) -> dict:
    """Train, evaluate on dev seeds, print the report.

    Returns:
        ``{"results": [...], "timesteps": int, "model": model}``: ``results`` in the format of
        :func:`warehouse_marl.evaluation.evaluate` with policies ``"std"`` and ``"ppo"`` (the PPO rows also
        carry ``delivered``, ``truncated`` and ``fallbacks``); ``timesteps`` the decisions trained on.
    """
    args = build_parser().parse_args(argv)
    for name in ("timesteps", "n_steps", "batch_size", "n_epochs", "eval_seeds", "torch_threads", "hidden"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    th.set_num_threads(args.torch_threads)
    scenario = resolve_scenario(args)
    train_env = SharedPolicyEnv(make_aec(scenario, args.obs_type, args.reward))
    algo = PerAmrMaskablePPO if args.transitions == "amr" else MaskablePPO
    arch = [int(v) for v in args.net_arch.split(",") if v]
    if args.obs_type == "image":
        policy, policy_kwargs = "CnnPolicy", {"net_arch": arch}
    elif args.policy == "mlp":
        policy, policy_kwargs = "MlpPolicy", {"net_arch": arch}
    else:
        aec = train_env.aec
        policy = SlotPolicy
        policy_kwargs = {
            "features_extractor_class": SlotFeatures,
            "features_extractor_kwargs": {"num_amrs": aec.num_amrs, "max_tasks": aec.max_tasks, "hidden": args.hidden},
            "net_arch": {"pi": [], "vf": [args.hidden]},
        }
    model = algo(
        policy,
        train_env,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        learning_rate=args.learning_rate,
        gamma=args.gamma,
        gae_lambda=args.gae_lambda,
        ent_coef=args.ent_coef,
        policy_kwargs=policy_kwargs,
        seed=args.seed,
        verbose=args.verbose,
        device="cpu",
    )
    started = time.time()
    model.learn(total_timesteps=args.timesteps)
    train_seconds = time.time() - started
    if args.save:
        th.save(model.policy.state_dict(), args.save)

    seeds = seeds_for(scenario.id, "dev", args.eval_seeds)
    results = evaluate([scenario], ["std"], args.eval_seeds, seed_set="dev", progress=False)
    ppo_rows = run_policy(model, scenario, seeds, args.obs_type)
    results[0]["policies"]["ppo"] = {
        **{m: summarize([row[m] for row in ppo_rows]) for m in MEASURES},
        "per_replication": ppo_rows,
    }
    print(
        f"MaskablePPO ({policy if isinstance(policy, str) else 'slots policy'}, {args.transitions} transitions, "
        f"{args.obs_type} observations, {args.reward} reward) on "
        f"{scenario.id}: {model.num_timesteps} decisions in {train_seconds:.1f} s "
        f"({model.num_timesteps / max(train_seconds, 1e-9):.0f} decisions/s); "
        f"fallbacks to STD in evaluation: {sum(r['fallbacks'] for r in ppo_rows)}"
    )
    print(format_report(results), end="")
    return {"results": results, "timesteps": int(model.num_timesteps), "model": model}


if __name__ == "__main__":
    main(sys.argv[1:])
