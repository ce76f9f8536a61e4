"""Tianshou: DQN for every AMR of the AEC env through Tianshou's multi-agent manager.

What it shows: the PettingZoo AEC env (``warehouse_marl.env``) in Tianshou's own multi-agent path, as its
tic-tac-toe tutorial does it: ``tianshou.env.PettingZooEnv`` turns each AEC turn into a step whose observation
is ``{"agent_id", "obs", "mask"}`` (the mask taken from ``observation["action_mask"]``), a ``DummyVectorEnv``
holds the envs, and ``MultiAgentOffPolicyAlgorithm`` (Tianshou 2's name for ``MultiAgentPolicyManager``: it
routes each transition to the algorithm of the agent that acted) trains a DQN. Every AMR maps to the *same*
DQN (parameter sharing: the AMRs are identical), which Tianshou allows. The DQN masks its Q-values and its
epsilon-greedy exploration with ``obs.mask``, so no invalid action should ever reach the env; the script
counts the env's own ``infos[agent]["invalid_action"]`` flags to check it.

A caveat of Tianshou's AEC path (not of this env): the stored ``obs_next`` of a transition is the observation
of the *next agent to act*, not of the same AMR at its next decision. It runs; for learning per-AMR values,
the semi-MDP transitions of ``examples/train_maskable_ppo.py`` are the better model.

Install (Tianshou 2.1 installs beside the package's pins; about half a minute on top of the base install)::

    pip install torch==2.13.0 && pip install "warehouse-marl[rl]" tianshou

Run::

    python examples/tianshou_dqn.py --steps 300
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

import numpy as np
import torch
from pettingzoo.utils.wrappers import BaseWrapper
from tianshou.algorithm import DQN
from tianshou.algorithm.modelfree.dqn import DiscreteQLearningPolicy
from tianshou.algorithm.multiagent.marl import MultiAgentOffPolicyAlgorithm
from tianshou.algorithm.optim import AdamOptimizerFactory
from tianshou.data import Collector, VectorReplayBuffer
from tianshou.env import DummyVectorEnv, PettingZooEnv
from tianshou.trainer import OffPolicyTrainerParams
from tianshou.utils.net.common import Net

import warehouse_marl
from warehouse_marl.core.seeds import training_seeds


class InvalidActionCounter(BaseWrapper):
    """Counts the decisions taken and how many of them the env flagged ``invalid_action`` (replaced by STD's)."""

    def __init__(self, env):
        super().__init__(env)
        self.decisions = 0
        self.invalid = 0

    def step(self, action) -> None:
        """Step the env; a live agent's step is a decision, counted with its ``invalid_action`` flag."""
        agent = self.env.agent_selection
        live = not (self.env.terminations[agent] or self.env.truncations[agent])
        self.env.step(action)
        if live:
            self.decisions += 1
            self.invalid += bool(self.env.infos[agent]["invalid_action"])


def make_env(scenario: str) -> PettingZooEnv:
    """The AEC env with the counter, in Tianshou's PettingZoo adapter."""
    return PettingZooEnv(InvalidActionCounter(warehouse_marl.env(scenario=scenario)))


def main(argv: Sequence[str] | None = None) -> dict:
    """Train for ``--steps`` env steps; returns the counts (the smoke test reads them)."""
    parser = argparse.ArgumentParser(description="Tianshou DQN (one shared by all AMRs) on the warehouse_marl AEC env.")
    parser.add_argument("--scenario", default="S1A2", help="scenario id or name (default: S1A2, the smallest)")
    parser.add_argument("--steps", type=int, default=300, help="env steps (AMR decisions) to train for")
    parser.add_argument("--num-envs", type=int, default=2, help="envs in the DummyVectorEnv")
    parser.add_argument("--seed", type=int, default=0, help="torch/numpy seed; training replication seeds from it")
    args = parser.parse_args(argv)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)  # Tianshou's epsilon-greedy draws from NumPy's global generator

    envs = [make_env(args.scenario) for _ in range(args.num_envs)]
    train_envs = DummyVectorEnv([lambda e=e: e for e in envs])
    train_envs.seed(list(training_seeds(args.num_envs, start=1000 * args.seed)))  # training range, never eval seeds
    spec = envs[0]
    obs_space = spec.observation_space["observation"]
    net = Net(state_shape=obs_space.shape, action_shape=spec.action_space.n, hidden_sizes=[64, 64])
    policy = DiscreteQLearningPolicy(model=net, action_space=spec.action_space, eps_training=0.2, eps_inference=0.0)
    dqn = DQN(policy=policy, optim=AdamOptimizerFactory(lr=1e-3), gamma=0.99, target_update_freq=50)
    algorithm = MultiAgentOffPolicyAlgorithm(algorithms=[dqn] * len(spec.agents), env=spec)

    collector = Collector(algorithm, train_envs, VectorReplayBuffer(10_000, args.num_envs), exploration_noise=True)
    collector.reset()
    stats = algorithm.run_training(
        OffPolicyTrainerParams(
            training_collector=collector,
            max_epochs=1,
            epoch_num_steps=args.steps,
            collection_step_num_env_steps=10,
            batch_size=32,
            update_step_num_gradient_steps_per_sample=0.1,
            test_collector=None,
            show_progress=True,
            verbose=False,
        )
    )
    decisions = sum(e.env.decisions for e in envs)
    invalid = sum(e.env.invalid for e in envs)
    print(f"Tianshou DQN on {args.scenario}: {stats.train_step} env steps ({stats.train_episode} replications "
          f"finished), {stats.update_step} updates; {decisions} AMR decisions, {invalid} invalid")
    assert decisions >= args.steps, f"the loop took {decisions} decisions, fewer than --steps {args.steps}"
    assert invalid == 0, f"{invalid} invalid actions reached the env"
    return {"decisions": decisions, "invalid": invalid, "updates": int(stats.update_step),
            "episodes": int(stats.train_episode)}


if __name__ == "__main__":
    main(sys.argv[1:])
