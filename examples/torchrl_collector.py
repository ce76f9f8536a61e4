"""TorchRL: a collector over the warehouse envs with a masked categorical policy shared by all AMRs.

What it shows: TorchRL's own path for a third-party PettingZoo env, ``torchrl.envs.PettingZooWrapper`` (its
``PettingZooEnv(task=...)`` only knows PettingZoo's built-in tasks), on either API:

* ``--api parallel`` (default): the native Parallel env (``warehouse_marl.parallel_env``); every AMR acts at
  every step, and an AMR that is not asking for a task has only the "wait" action in its mask.
* ``--api aec``: the AEC env (``warehouse_marl.env``) with ``use_mask=True``, which TorchRL requires for AEC
  envs: its ``("agents", "mask")`` marks the one AMR that acts.

Both use ``obs_format="box"``: the observation is the feature vector and the action mask lives in
``infos[agent]["action_mask"]``, where TorchRL reads it into ``("agents", "action_mask")`` and updates the
action spec's mask. (With the mask in both the observation dict and the infos, TorchRL 0.15's wrapper fails
at the first reset: it removes only one of the two copies.) All AMRs are one group
(``MarlGroupMapType.ALL_IN_ONE_GROUP``), so one MLP scores every AMR's actions (parameter sharing). The policy
is a ``ProbabilisticActor`` with TorchRL's ``MaskedCategorical``, the envs a ``SerialEnv`` (``--workers K``:
a ``ParallelEnv`` of K processes), driven by ``torchrl.collectors.Collector``. On every batch the script
checks that each acting AMR's sampled action is allowed by the mask it was sampled under, reads the env's own
``invalid_action`` info, and takes one policy-gradient step on the masked log-probabilities weighted by the
reward (a smoke test of the gradient path, not a tuned learner). In the AEC env no invalid action may
occur. In the Parallel env the AMRs that ask at the same epoch choose together, so two can pick the same
task (a *clash*): the env gives the later one (in AMR order) STD's choice, flagged invalid and penalised.
Masks cannot rule that out; the script asserts that every invalid action was a clash and prints the count.

Install (beside the package's pins; the ``ecosystem`` extra, ``pip install ".[ecosystem]"``, has it, and CI
installs that)::

    pip install torch==2.13.0 && pip install ".[rl]" torchrl

Run::

    python examples/torchrl_collector.py --steps 300
    python examples/torchrl_collector.py --steps 300 --api aec
    python examples/torchrl_collector.py --steps 300 --workers 2   # a TorchRL ParallelEnv of 2 processes
"""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector
from torchrl.envs import ParallelEnv, PettingZooWrapper, SerialEnv
from torchrl.envs.utils import MarlGroupMapType
from torchrl.modules import MLP, MaskedCategorical, ProbabilisticActor

import warehouse_marl
from warehouse_marl.core.seeds import training_seeds

GROUP = "agents"
"""The TorchRL group holding every AMR (the name ``ALL_IN_ONE_GROUP`` gives it)."""


def make_env(scenario: str, api: str, seed: int) -> PettingZooWrapper:
    """One warehouse env in TorchRL's PettingZoo wrapper, reset first on training seed ``seed``."""
    if api == "parallel":
        env = warehouse_marl.parallel_env(scenario=scenario, obs_format="box")
    else:
        env = warehouse_marl.env(scenario=scenario, obs_format="box")
    return PettingZooWrapper(
        env,
        use_mask=api == "aec",  # compulsory for AEC envs: which AMR acts
        group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
        categorical_actions=True,
        seed=seed,
    )


def make_policy(env) -> ProbabilisticActor:
    """A shared MLP over each AMR's features, sampled through ``MaskedCategorical`` with the env's action mask."""
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    num_actions = env.full_action_spec[GROUP, "action"].space.n
    net = TensorDictModule(
        MLP(in_features=obs_dim, out_features=num_actions, num_cells=[64, 64]),
        in_keys=[(GROUP, "observation")],
        out_keys=[(GROUP, "logits")],
    )
    return ProbabilisticActor(
        net,
        in_keys={"logits": (GROUP, "logits"), "mask": (GROUP, "action_mask")},
        out_keys=[(GROUP, "action")],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        log_prob_key=(GROUP, "log_prob"),
    )


def main(argv: Sequence[str] | None = None) -> dict:
    """Collect ``--steps`` frames; returns the counts (the smoke test reads them)."""
    parser = argparse.ArgumentParser(
        description="TorchRL collector with a masked categorical policy on warehouse_marl.")
    parser.add_argument("--scenario", default="S1A2", help="scenario id or name (default: S1A2, the smallest)")
    parser.add_argument("--api", choices=("parallel", "aec"), default="parallel", help="which PettingZoo env to wrap")
    parser.add_argument("--steps", type=int, default=300, help="frames (env steps, all envs together) to collect")
    parser.add_argument("--num-envs", type=int, default=2, help="envs in the batched env")
    parser.add_argument("--workers", type=int, default=0,
                        help="0: a SerialEnv in this process; K > 0: a TorchRL ParallelEnv of K processes")
    parser.add_argument("--frames-per-batch", type=int, default=100, help="frames per collector batch")
    parser.add_argument("--seed", type=int, default=0, help="torch seed; the envs' training seeds start from it")
    args = parser.parse_args(argv)
    torch.manual_seed(args.seed)

    num_envs = args.workers or args.num_envs
    seeds = training_seeds(num_envs, start=1000 * args.seed)  # the training range, never evaluation seeds
    factories = [functools.partial(make_env, args.scenario, args.api, seed) for seed in seeds]
    batched = ParallelEnv(num_envs, factories) if args.workers else SerialEnv(num_envs, factories)
    policy = make_policy(batched)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    collector = Collector(batched, policy, frames_per_batch=args.frames_per_batch, total_frames=args.steps,
                          auto_register_policy_transforms=True)

    frames = decisions = invalid = clashes = episodes = 0
    for batch in collector:
        frames += batch.numel()
        mask = batch[GROUP, "action_mask"]  # what each action was sampled under
        if args.api == "parallel":
            acting = mask[..., :-1].any(-1)  # asked for a task: more than "wait" allowed
        else:
            acting = batch[GROUP, "mask"]  # TorchRL's AEC marker of the one AMR that acts
        action = batch[GROUP, "action"]
        inside = mask.gather(-1, action.unsqueeze(-1)).squeeze(-1)
        assert inside[acting].all(), "an acting AMR sampled an action outside its mask"
        flagged = batch["next", GROUP, "info", "invalid_action"].bool() & acting  # the flag stays up: read acting only
        decisions += int(acting.sum())
        invalid += int(flagged.sum())
        clashes += int((flagged & inside).sum())
        episodes += int(batch["next", "done"].sum())
        # One policy-gradient step on the batch (log-probabilities recomputed under the same masks).
        dist = policy.get_dist(batch.select(*policy.in_keys).clone())
        log_prob = dist.log_prob(action)
        assert torch.isfinite(log_prob[acting]).all(), "a masked-out action has a finite log-probability"
        reward = batch["next", GROUP, "reward"].squeeze(-1)
        loss = -(log_prob * reward * acting).sum() / acting.sum().clamp(min=1)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        collector.update_policy_weights_()
    collector.shutdown()
    if not batched.is_closed:
        batched.close()
    print(f"TorchRL collector ({args.api} env, {'ParallelEnv' if args.workers else 'SerialEnv'} of {num_envs}) "
          f"on {args.scenario}: {frames} frames, {episodes} replications finished; {decisions} AMR decisions, "
          f"0 outside their mask, {invalid} invalid ({clashes} clashes)")
    assert frames >= args.steps, f"collected {frames} frames, fewer than --steps {args.steps}"
    assert decisions > 0, "no AMR decision in the collected frames"
    assert invalid == clashes, f"{invalid - clashes} invalid actions that were not clashes"
    if args.api == "aec":
        assert invalid == 0, f"{invalid} invalid actions in the AEC env (one AMR at a time: no clash possible)"
    return {"frames": frames, "decisions": decisions, "outside_mask": 0, "invalid": invalid, "clashes": clashes,
            "episodes": episodes}


if __name__ == "__main__":
    main(sys.argv[1:])
