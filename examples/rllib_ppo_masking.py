"""RLlib: PPO with action masking on the Parallel env (or the AEC env), one RLModule shared by every AMR.

What it shows: RLlib's own multi-agent path for PettingZoo (new API stack):
``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv`` over the native Parallel env
(``warehouse_marl.parallel_env``; ``--api aec``: RLlib's ``PettingZooEnv`` over the AEC env
``warehouse_marl.env``), registered with ``ray.tune.registry.register_env``, every AMR mapped to
one policy (``"shared"``), and RLlib's example ``ActionMaskingTorchRLModule``, which masks PPO's action logits
with the observation's mask. That module reads ``obs["observations"]`` and ``obs["action_mask"]``, RLlib's
key names, so the env is built with ``obs_format="rllib"`` (the same content as the default
``{"observation", "action_mask"}``, under RLlib's keys; RLlib's default RLModule has no encoder for a Dict
observation). In the Parallel env an AMR that is not asking for a task has only the "wait" action (the last
one) in its mask; in the AEC env RLlib only sees the observation of the AMR whose turn it is.

The script checks, on every step that RLlib samples, that each AMR's action is allowed by the mask it was
chosen on, and reads the env's own count of invalid actions (:class:`MaskCheck`, an ``RLlibCallback``). In the
AEC env there must be none. In the Parallel env every invalid action must be a *clash*: AMRs that ask at the
same epoch choose together, so two can pick the same task, and the env gives the later one (in AMR order)
STD's choice, flagged invalid and penalised; masks cannot rule that out, so the count is printed. Sampling
runs in this process (``num_env_runners=0``), so the counts are this process's. (RLlib's wrappers call
``env.render(mode)``, which PettingZoo envs do not take; render through ``env.par_env.render()`` /
``env.env.render()``.)

Install: RLlib pins ``gymnasium==1.2.2`` (our package runs under it; the base install takes 1.4); ``ray[rllib]``
is not in the package's extras, so its pin never reaches the base install. In its own venv::

    pip install torch==2.13.0 && pip install ".[rl]" "ray[rllib]"

Run::

    python examples/rllib_ppo_masking.py --steps 400
    python examples/rllib_ppo_masking.py --steps 400 --api aec
"""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Sequence

import numpy as np
import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv, PettingZooEnv
from ray.rllib.examples.rl_modules.classes.action_masking_rlm import ActionMaskingTorchRLModule
from ray.tune.registry import register_env

import warehouse_marl

ENV_NAME = "warehouse_marl"
"""The name the env is registered under in RLlib."""

COUNTS = {"agent_steps": 0, "decisions": 0, "outside_mask": 0, "invalid": 0, "clashes": 0, "episodes": 0,
          "fallbacks": 0}
"""What :class:`MaskCheck` saw in this process (sampling is local: ``num_env_runners=0``)."""

TASK_SLOTS = {"parallel": slice(None, -1), "aec": slice(None)}
"""The mask entries that are tasks: the Parallel env's last action is "wait"; the AEC env has none."""


class MaskCheck(RLlibCallback):
    """Checks every sampled action against the mask it was chosen on and counts the env's invalid actions.

    Per step: an action outside its mask is counted in ``outside_mask``; in the Parallel env an acting AMR
    flagged ``invalid_action`` is counted in ``invalid``, and in ``clashes`` if its action was in its mask.
    Per replication: the env's own count of invalid actions, ``infos[agent]["metrics_fallbacks"]`` at the end
    (read for both APIs: in the AEC env an AMR's flag shows only at its next turn, which RLlib reports).
    """

    def __init__(self, api: str = "parallel"):
        super().__init__()
        self.slots = TASK_SLOTS[api]
        self.api = api

    def on_episode_step(self, *, episode, metrics_logger=None, **kwargs) -> None:
        """Compare the actions just taken with the masks they were chosen on; read ``invalid_action``."""
        observations = episode.get_observations(-2)  # what the actions were chosen on
        actions = episode.get_actions(-1)
        infos = episode.get_infos(-1)
        counts = dict.fromkeys(COUNTS, 0)
        for agent, action in actions.items():
            mask = np.asarray(observations[agent]["action_mask"])
            acting = bool(mask[self.slots].any())  # asked for a task
            inside = bool(mask[int(action)])
            counts["agent_steps"] += 1
            counts["outside_mask"] += not inside
            counts["decisions"] += acting
            # Parallel env: the acting AMR's flag is in this step's infos (it stays up until the AMR acts again).
            if self.api == "parallel" and acting and infos[agent]["invalid_action"]:
                counts["invalid"] += 1
                counts["clashes"] += inside  # a valid slot, but an AMR served earlier took it
        for key, value in counts.items():
            COUNTS[key] += int(value)
        if metrics_logger is not None:
            metrics_logger.log_value("actions_outside_mask", counts["outside_mask"], reduce="sum")

    def on_episode_end(self, *, episode, metrics_logger=None, **kwargs) -> None:
        """Add the replication's invalid actions as the env counted them (``metrics_fallbacks``)."""
        final = [info for info in episode.get_infos(-1).values() if "metrics_fallbacks" in info]
        if final and final[0]["metrics_fallbacks"] >= 0:  # -1.0 until the replication ended
            COUNTS["episodes"] += 1
            COUNTS["fallbacks"] += int(final[0]["metrics_fallbacks"])


def make_env(env_config: dict):
    """The env with RLlib's observation keys, in RLlib's PettingZoo wrapper for its API."""
    if env_config["api"] == "parallel":
        return ParallelPettingZooEnv(warehouse_marl.parallel_env(scenario=env_config["scenario"], obs_format="rllib"))
    return PettingZooEnv(warehouse_marl.env(scenario=env_config["scenario"], obs_format="rllib"))


def main(argv: Sequence[str] | None = None) -> dict:
    """Train PPO until ``--steps`` agent steps were sampled; returns the counts (the smoke test reads them)."""
    parser = argparse.ArgumentParser(description="RLlib PPO with action masking on the warehouse_marl envs.")
    parser.add_argument("--scenario", default="S1A2", help="scenario id or name (default: S1A2, the smallest)")
    parser.add_argument("--api", choices=("parallel", "aec"), default="parallel",
                        help="the Parallel env (ParallelPettingZooEnv) or the AEC env (PettingZooEnv)")
    parser.add_argument("--steps", type=int, default=400,
                        help="agent steps to sample at least (whole PPO iterations of --batch)")
    parser.add_argument("--batch", type=int, default=200, help="train batch size per learner (env steps)")
    parser.add_argument("--seed", type=int, default=0, help="RLlib's seed")
    args = parser.parse_args(argv)
    COUNTS.update(dict.fromkeys(COUNTS, 0))

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    register_env(ENV_NAME, make_env)
    config = (
        PPOConfig()
        .environment(ENV_NAME, env_config={"scenario": args.scenario, "api": args.api})
        .env_runners(num_env_runners=0, rollout_fragment_length="auto")
        .learners(num_learners=0)
        .callbacks(functools.partial(MaskCheck, args.api))
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, episode, **kwargs: "shared")
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={
                    "shared": RLModuleSpec(module_class=ActionMaskingTorchRLModule,
                                           model_config={"head_fcnet_hiddens": [64, 64]}),
                }
            )
        )
        .training(train_batch_size_per_learner=args.batch, minibatch_size=64, num_epochs=1, lr=3e-4)
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    iterations = 0
    try:
        while COUNTS["agent_steps"] < args.steps or COUNTS["episodes"] == 0:
            algo.train()
            iterations += 1
    finally:
        algo.stop()
        ray.shutdown()
    print(f"RLlib PPO (ActionMaskingTorchRLModule, {args.api} env) on {args.scenario}: {iterations} iterations, "
          f"{COUNTS['agent_steps']} agent steps, {COUNTS['decisions']} AMR decisions, {COUNTS['episodes']} "
          f"replications finished; {COUNTS['outside_mask']} actions outside their mask, {COUNTS['fallbacks']} "
          f"invalid in the finished replications" + (f" ({COUNTS['invalid']} flagged, {COUNTS['clashes']} of them "
                                                      "clashes)" if args.api == "parallel" else ""))
    assert COUNTS["decisions"] > 0 and COUNTS["episodes"] > 0, "no AMR decision or no finished replication"
    assert COUNTS["outside_mask"] == 0, f"{COUNTS['outside_mask']} sampled actions were outside their mask"
    if args.api == "parallel":
        assert COUNTS["invalid"] == COUNTS["clashes"], "an invalid action that was not a clash"
    else:
        assert COUNTS["fallbacks"] == 0, "an invalid action in the AEC env (one AMR at a time: nothing to clash with)"
    return {"iterations": iterations, **COUNTS}


if __name__ == "__main__":
    main(sys.argv[1:])
