"""Tianshou: DQN for every AMR of the AEC env through Tianshou's multi-agent manager.

What it shows: the PettingZoo AEC env (``warehouse_marl.env``) in Tianshou's own multi-agent path, as its
tic-tac-toe tutorial does it: ``tianshou.env.PettingZooEnv`` turns each AEC turn into a step whose observation
is ``{"agent_id", "obs", "mask"}`` (the mask taken from ``observation["action_mask"]``), a ``DummyVectorEnv``
holds the envs, and ``MultiAgentOffPolicyAlgorithm`` (Tianshou 2's name for ``MultiAgentPolicyManager``: it
routes each transition to the algorithm of the agent that acted) trains a DQN. Every AMR maps to the *same*
DQN (parameter sharing: the AMRs are identical), which Tianshou allows. The DQN masks its Q-values and its
epsilon-greedy exploration with ``obs.mask``, so no invalid action should ever reach the env; the script
checks it two ways: :class:`InvalidActionCounter` reads the acting AMR's ``infos[agent]["invalid_action"]``
after each step (in this process), and at the end of every replication the env's own count,
``infos[agent]["metrics_fallbacks"]``, is read from the transitions in the replay buffer (which works for a
``SubprocVectorEnv`` too).

A caveat of Tianshou's AEC path (not of this env): the stored ``obs_next`` of a transition is the observation
of the *next agent to act*, not of the same AMR at its next decision. It runs; for learning per-AMR values,
the semi-MDP transitions of ``examples/train_maskable_ppo.py`` are the better model.

Install (beside the package's pins; the ``ecosystem`` extra, ``pip install ".[ecosystem]"``, has it, and CI
installs that)::

    pip install torch==2.13.0 && pip install ".[rl]" tianshou

Run::

    python examples/tianshou_dqn.py --steps 300
    python examples/tianshou_dqn.py --steps 300 --subproc --render   # SubprocVectorEnv; a rendered replication
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np
import torch
from pettingzoo.utils.wrappers import BaseWrapper
from tianshou.algorithm import DQN
from tianshou.algorithm.modelfree.dqn import DiscreteQLearningPolicy
from tianshou.algorithm.multiagent.marl import MultiAgentOffPolicyAlgorithm
from tianshou.algorithm.optim import AdamOptimizerFactory
from tianshou.data import Collector, VectorReplayBuffer
from tianshou.env import DummyVectorEnv, PettingZooEnv, SubprocVectorEnv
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


def make_env(scenario: str, render_mode: str | None = None) -> PettingZooEnv:
    """The AEC env with the counter, in Tianshou's PettingZoo adapter."""
    return PettingZooEnv(InvalidActionCounter(warehouse_marl.env(scenario=scenario, render_mode=render_mode)))


def fallbacks_in(buffer) -> tuple[int, int]:
    """``(replications, invalid actions)`` of the replications that ended in ``buffer``.

    Read from the env's own count, ``infos[agent]["metrics_fallbacks"]``, at each episode's last transition
    (-1 before the end); it works for envs in other processes too.
    """
    data = buffer[buffer.sample_indices(0)]  # every stored transition, of every env's sub-buffer
    ended = np.asarray(data.done, bool)
    counts = np.asarray(data.info["metrics_fallbacks"])[ended]
    return int(ended.sum()), int(counts.sum())


def main(argv: Sequence[str] | None = None) -> dict:
    """Train for ``--steps`` env steps; returns the counts (the smoke test reads them)."""
    parser = argparse.ArgumentParser(description="Tianshou DQN (one shared by all AMRs) on the warehouse_marl AEC env.")
    parser.add_argument("--scenario", default="S1A2", help="scenario id or name (default: S1A2, the smallest)")
    parser.add_argument("--steps", type=int, default=300, help="env steps (AMR decisions) to train for")
    parser.add_argument("--num-envs", type=int, default=2, help="envs in the vector env")
    parser.add_argument("--subproc", action="store_true", help="a SubprocVectorEnv (one process per env)")
    parser.add_argument("--render", action="store_true",
                        help="after training, one greedy replication rendered (rgb_array) through a test collector")
    parser.add_argument("--seed", type=int, default=0, help="torch/numpy seed; training replication seeds from it")
    args = parser.parse_args(argv)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)  # Tianshou's epsilon-greedy draws from NumPy's global generator

    envs = [make_env(args.scenario) for _ in range(args.num_envs)]
    if args.subproc:  # each process builds its own env; the counters then live there
        train_envs = SubprocVectorEnv([lambda s=args.scenario: make_env(s) for _ in range(args.num_envs)])
    else:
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
    replications, fallbacks = fallbacks_in(collector.buffer)
    frames = 0
    if args.render:
        test_envs = DummyVectorEnv([lambda: make_env(args.scenario, render_mode="rgb_array")])
        test_envs.seed(list(training_seeds(1, start=1000 * args.seed + 999)))
        test = Collector(algorithm, test_envs).collect(n_episode=1, reset_before_collect=True, render=1e-6)
        frames = int(test.n_collected_steps)
        frame = test_envs.render()[0]
        print(f"rendered {frames} frames of {frame.shape} {frame.dtype}")
    train_envs.close()
    decisions = sum(e.env.decisions for e in envs)  # in-process counters (zero with --subproc)
    invalid = sum(e.env.invalid for e in envs)
    print(f"Tianshou DQN on {args.scenario} ({type(train_envs).__name__} of {args.num_envs}): {stats.train_step} "
          f"env steps, {replications} replications finished, {stats.update_step} updates; invalid actions in the "
          f"finished replications (the env's metrics_fallbacks): {fallbacks}"
          + ("" if args.subproc else f"; counted here: {decisions} AMR decisions, {invalid} invalid"))
    assert stats.train_step >= args.steps, f"the loop took {stats.train_step} steps, fewer than --steps {args.steps}"
    assert replications > 0, "no replication finished"
    assert fallbacks == 0 and invalid == 0, "an invalid action reached the env"
    if not args.subproc:
        assert decisions >= args.steps, f"counted {decisions} decisions, fewer than --steps {args.steps}"
    return {"decisions": decisions, "invalid": invalid, "fallbacks": fallbacks, "updates": int(stats.update_step),
            "episodes": int(stats.train_episode), "replications": replications, "frames": frames}

if __name__ == "__main__":
    main(sys.argv[1:])
