"""AgileRL: IPPO on the Parallel env, one actor and critic shared by every AMR.

What it shows: AgileRL's ``IPPO`` on the native Parallel env (``warehouse_marl.parallel_env``), with the
rollout loop of AgileRL's multi-agent on-policy training (``get_action(obs, infos)``, then ``learn`` on the
collected ``(states, actions, log_probs, rewards, dones, values, next_obs, next_done)``). AgileRL groups
agents by the name before the last ``_``, so ``amr_0 .. amr_{n-1}`` are one homogeneous group that shares its
networks. AgileRL reads the action mask from ``infos[agent]["action_mask"]`` only (it rejects an observation
that holds one), so the env is built with ``obs_format="box"``. An AMR that is not asking for a task has only
the "wait" action (the last one) in its mask.

What AgileRL 2.58 needs, and what this script does about it:

* **pettingzoo < 1.27.** AgileRL pins it; our package asks for >= 1.27 only for PettingZoo's env registry
  (``pettingzoo.make``), and runs without it. Install AgileRL first, then the package without its
  dependency on PettingZoo (see the install lines below).
* **The mask as a list of Python ints.** IPPO checks ``None in masks`` over the group's masks, which raises
  for NumPy arrays, and its ``coerce_action_mask`` turns a list of NumPy integers into "no mask".
  :class:`AgileRLInfos` hands it ``mask.tolist()``. A batch of masks (a vector env of several copies) cannot
  pass that check at all, so the script runs one env.
* **Infos after a replication's end.** AgileRL's ``PzDummyVecEnv`` resets on its own at the end of a
  replication but returns the last step's infos, not the reset's, so the first decision of every new
  replication would be made with the old replication's masks. The loop below resets the env itself and
  uses the reset's infos (and adds AgileRL's leading batch dimension of 1).
* IPPO's ``learn`` recomputes the log-probabilities without the mask (AgileRL's choice), so its PPO ratio is
  not that of the masked policy that acted; acting is masked, which is what keeps actions valid.

:class:`AgileRLInfos` also checks every action against the mask it was chosen on and reads the env's own
``infos[agent]["invalid_action"]`` flags. The script asserts that no action fell outside its mask and that
every invalid action was a *clash*: AMRs that ask at the same epoch choose together, so two can pick the same
task, and the Parallel env gives the later one (in AMR order) STD's choice, flagged invalid and penalised;
masks cannot rule that out, so the count is printed.

Install (its own venv; AgileRL imports ``peft`` without declaring it)::

    pip install torch==2.13.0 && pip install "agilerl==2.58.0" peft "stable-baselines3>=2.3" "sb3-contrib>=2.3" \\
        "matplotlib>=3.7" "tqdm>=4.60" "numba>=0.59" && pip install --no-deps .

Run::

    python examples/agilerl_ippo.py --steps 300
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np
import torch
from agilerl.algorithms import IPPO
from pettingzoo.utils import BaseParallelWrapper

import warehouse_marl
from warehouse_marl.core.seeds import TRAINING_SEED_BASE


class AgileRLInfos(BaseParallelWrapper):
    """Gives AgileRL each mask as a list of Python ints; checks every action against its mask and counts.

    The env flags an acting agent ``invalid_action`` when its action was outside its mask or when an AMR
    served earlier at the same epoch took that task (a *clash*), counted apart (see the module docstring).
    """

    def __init__(self, env):
        super().__init__(env)
        self.decisions = 0  # actions of acting agents
        self.outside_mask = 0  # actions (of any agent) that their own mask did not allow
        self.invalid = 0  # acting agents the env flagged invalid_action (replaced by STD's choice)
        self.clashes = 0  # ... of which the action was in the agent's mask: an earlier AMR took that task
        self._masks: dict = {}
        self._acting: list[str] = []

    def _note(self, infos) -> None:
        self._masks = {agent: np.asarray(info["action_mask"]) for agent, info in infos.items()}
        self._acting = [agent for agent, info in infos.items() if info["acting"]]

    def _count(self, actions, infos) -> None:
        for agent, mask in self._masks.items():
            action = actions.get(agent)
            inside = action is not None and bool(mask[int(action)])
            self.outside_mask += not inside
            if agent in self._acting:
                self.decisions += 1
                if infos[agent]["invalid_action"]:  # it stays up until the agent acts again: read only now
                    self.invalid += 1
                    self.clashes += inside

    def reset(self, seed=None, options=None):
        """Reset the env; infos with list masks."""
        obs, infos = self.env.reset(seed=seed, options=options)
        self._note(infos)
        return obs, self._convert(infos)

    def step(self, actions):
        """Step the env, count against the previous masks, and hand back infos with list masks."""
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        self._count(actions, infos)
        self._note(infos)
        return obs, rewards, terminations, truncations, self._convert(infos)

    @staticmethod
    def _convert(infos):
        return {agent: {**info, "action_mask": np.asarray(info["action_mask"]).tolist()}
                for agent, info in infos.items()}


def batched(values: dict) -> dict:
    """Add the leading batch dimension of 1 that AgileRL's vector envs give every per-agent value."""
    return {agent: np.asarray(value)[None] for agent, value in values.items()}


def main(argv: Sequence[str] | None = None) -> dict:
    """Train IPPO for ``--steps`` env steps; returns the counts (the smoke test reads them)."""
    parser = argparse.ArgumentParser(description="AgileRL IPPO on the warehouse_marl Parallel env.")
    parser.add_argument("--scenario", default="S1A2", help="scenario id or name (default: S1A2, the smallest)")
    parser.add_argument("--steps", type=int, default=300, help="env steps to train for")
    parser.add_argument("--learn-step", type=int, default=100, help="env steps per rollout (one learn call each)")
    parser.add_argument("--seed", type=int, default=0, help="torch seed; the training replication seeds start from it")
    args = parser.parse_args(argv)
    torch.manual_seed(args.seed)

    env = AgileRLInfos(warehouse_marl.parallel_env(scenario=args.scenario, obs_format="box"))
    agents = list(env.possible_agents)
    agent = IPPO(
        observation_spaces=[env.observation_space(a) for a in agents],
        action_spaces=[env.action_space(a) for a in agents],
        agent_ids=agents,
        learn_step=args.learn_step,
        batch_size=64,
        lr=3e-4,
        update_epochs=2,
        device="cpu",
    )

    obs, infos = env.reset(seed=TRAINING_SEED_BASE + 1000 * args.seed)  # the training range; later resets follow it
    done = {a: np.zeros(1) for a in agents}
    steps = learn_steps = episodes = 0
    while steps < args.steps:
        rollout = {field: {a: [] for a in agents} for field in ("states", "actions", "log_probs", "rewards",
                                                                 "dones", "values")}
        for _ in range(args.learn_step):
            action, log_prob, _, value = agent.get_action(obs=batched(obs), infos=infos)
            next_obs, rewards, terminations, truncations, infos = env.step(
                {a: int(np.asarray(action[a]).reshape(-1)[0]) for a in agents}
            )
            for a in agents:
                rollout["states"][a].append(np.asarray(obs[a])[None])
                rollout["actions"][a].append(action[a])
                rollout["log_probs"][a].append(log_prob[a])
                rollout["rewards"][a].append(np.array([rewards[a]], np.float32))
                rollout["dones"][a].append(done[a])
                rollout["values"][a].append(value[a])
            done = {a: np.array([float(terminations[a] or truncations[a])]) for a in agents}
            steps += 1
            if all(d[0] for d in done.values()):  # reset here, with the reset's infos (see the docstring)
                episodes += 1
                next_obs, infos = env.reset()
            obs = next_obs
        agent.learn((rollout["states"], rollout["actions"], rollout["log_probs"], rollout["rewards"],
                     rollout["dones"], rollout["values"], batched(obs), done))
        learn_steps += 1
    env.close()
    counts = {key: getattr(env, key) for key in ("decisions", "outside_mask", "invalid", "clashes")}
    print(f"AgileRL IPPO on {args.scenario}: {steps} env steps, {episodes} replications finished, "
          f"{learn_steps} learn calls; {counts['decisions']} AMR decisions, {counts['outside_mask']} actions "
          f"outside their mask, {counts['invalid']} invalid, all clashes: {counts['invalid'] == counts['clashes']}")
    assert counts["decisions"] > 0, "no AMR decision was taken"
    assert counts["outside_mask"] == 0, f"{counts['outside_mask']} actions outside their mask"
    assert counts["invalid"] == counts["clashes"], "an invalid action that was not a clash"
    return {"steps": steps, "episodes": episodes, "learn_steps": learn_steps, **counts}


if __name__ == "__main__":
    main(sys.argv[1:])
