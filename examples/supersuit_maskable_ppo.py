"""SuperSuit + SB3: MaskablePPO on SuperSuit's vector env of the Parallel env, one policy for every AMR.

What it shows: the parameter-sharing recipe of PettingZoo's SB3 tutorials on the native Parallel env
(``warehouse_marl.parallel_env``). ``supersuit.pettingzoo_env_to_vec_env_v1`` makes every AMR one slot of a
vector env (our env keeps every AMR in ``agents`` until the replication ends, which that wrapper requires),
``supersuit.concat_vec_envs_v1`` concatenates ``--num-envs`` copies into one Stable-Baselines3 ``VecEnv``, and
sb3-contrib's ``MaskablePPO`` trains one policy on all of them. SuperSuit's vector envs take a Box
observation, so the env is built with ``obs_format="box"``: the observation is the feature vector and the
mask sits in ``infos[agent]["action_mask"]``. MaskablePPO asks the ``VecEnv`` for ``action_masks()``;
:class:`VecActionMasks` answers from the infos of the last reset or step (after SuperSuit's automatic reset
at a replication's end, the infos are the new replication's, so the mask is too). An AMR that is not asking
for a task has only the "wait" action (the last one) in its mask.

:class:`InvalidActionCounter` (a PettingZoo ``BaseParallelWrapper`` under SuperSuit) checks every action
against the mask it was chosen on and reads the env's own ``infos[agent]["invalid_action"]`` flags. The
script asserts that no action fell outside its mask and that every invalid action was a *clash*: the AMRs
that ask at the same epoch choose together, so two of them can pick the same task; the Parallel env gives
the later one (in AMR order) STD's choice, flagged invalid and penalised. Masks cannot rule that out; the
count is printed. It counts in this process, so the script keeps SuperSuit's concatenation in-process
(``num_cpus=0``).

Install (beside the package's pins; the ``ecosystem`` extra, ``pip install ".[ecosystem]"``, has it, and CI
installs that)::

    pip install torch==2.13.0 && pip install ".[rl]" supersuit

Run::

    python examples/supersuit_maskable_ppo.py --steps 512
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np
import supersuit as ss
from pettingzoo.utils import BaseParallelWrapper
from sb3_contrib import MaskablePPO
from stable_baselines3.common.vec_env import VecEnvWrapper

import warehouse_marl
from warehouse_marl.core.seeds import TRAINING_SEED_BASE


class InvalidActionCounter(BaseParallelWrapper):
    """Checks every action against the mask it was chosen on, and counts the env's invalid actions.

    The env flags an acting agent ``invalid_action`` when its action was not a valid slot (outside its mask)
    or when an AMR served earlier at the same epoch took that task (a *clash*: the agents choose together,
    and the Parallel env gives the later one STD's choice). A policy that honours the masks takes no action
    outside them; clashes are what remains, and they are counted apart.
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
        """Reset the env; note the masks and the acting agents."""
        obs, infos = self.env.reset(seed=seed, options=options)
        self._note(infos)
        return obs, infos

    def step(self, actions):
        """Step the env; count against the masks of the previous step's infos."""
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        self._count(actions, infos)
        self._note(infos)
        return obs, rewards, terminations, truncations, infos


class VecActionMasks(VecEnvWrapper):
    """Gives an SB3 ``VecEnv`` over SuperSuit's vector env the ``action_masks()`` that MaskablePPO asks for.

    The masks are those of ``infos[i]["action_mask"]`` from the latest reset or step, one row per slot. It
    also gives the ``seed`` that SB3 calls and SuperSuit's ``SB3VecEnvWrapper`` lacks (SuperSuit 3.11 forwards
    it to its ``ConcatVecEnv``, which has none): the seed goes to the next reset of the ``ConcatVecEnv``, which
    resets copy ``i`` with ``seed + i``.

    Args:
        venv: ``supersuit.concat_vec_envs_v1(..., base_class="stable_baselines3")``.
    """

    def __init__(self, venv):
        super().__init__(venv)
        self._masks: np.ndarray | None = None
        self._seed: int | None = None

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next reset: copy ``i`` of the env starts from replication seed ``seed + i``."""
        self._seed = seed
        return [None if seed is None else seed + i for i in range(len(self.venv.venv.vec_envs))]

    def reset(self):
        """Reset every env (seeded if :meth:`seed` was called); keep the masks of the reset infos."""
        if self._seed is None:
            obs = self.venv.reset()
            infos = self.venv.reset_infos
        else:
            obs, infos = self.venv.venv.reset(seed=self._seed)  # SuperSuit's ConcatVecEnv
            self.venv.reset_infos, self._seed = infos, None
        self._masks = np.stack([info["action_mask"] for info in infos]).astype(bool)
        return obs

    def step_wait(self):
        """Step every env; keep the masks of the step infos."""
        obs, rewards, dones, infos = self.venv.step_wait()
        self._masks = np.stack([info["action_mask"] for info in infos]).astype(bool)
        return obs, rewards, dones, infos

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        """``env_method("action_masks")``: each slot's mask (what ``get_action_masks`` stacks); else forwarded."""
        if method_name == "action_masks":
            rows = range(self.num_envs) if indices is None else np.atleast_1d(indices)
            return [self._masks[i] for i in rows]
        return self.venv.env_method(method_name, *method_args, indices=indices, **method_kwargs)

    def has_attr(self, attr_name: str) -> bool:
        """``True`` for ``action_masks`` (so ``is_masking_supported`` holds); else forwarded."""
        return attr_name == "action_masks" or self.venv.has_attr(attr_name)


def main(argv: Sequence[str] | None = None) -> dict:
    """Train for ``--steps`` transitions; returns the counts (the smoke test reads them)."""
    parser = argparse.ArgumentParser(
        description="MaskablePPO on SuperSuit's vector env of the warehouse_marl Parallel env.")
    parser.add_argument("--scenario", default="S1A2", help="scenario id or name (default: S1A2, the smallest)")
    parser.add_argument("--steps", type=int, default=512,
                        help="transitions to train on (SB3 timesteps: one per AMR slot per vector step)")
    parser.add_argument("--num-envs", type=int, default=2,
                        help="copies of the Parallel env that SuperSuit concatenates")
    parser.add_argument("--n-steps", type=int, default=64, help="PPO rollout length per slot")
    parser.add_argument("--seed", type=int, default=0, help="SB3 seed; the training replication seeds start from it")
    args = parser.parse_args(argv)

    parallel = InvalidActionCounter(warehouse_marl.parallel_env(scenario=args.scenario, obs_format="box"))
    vec = ss.pettingzoo_env_to_vec_env_v1(parallel)  # one vector slot per AMR
    venv = VecActionMasks(ss.concat_vec_envs_v1(vec, args.num_envs, num_cpus=0, base_class="stable_baselines3"))
    copies = [markov.par_env for markov in venv.venv.venv.vec_envs]  # SuperSuit pickles a copy per env

    # SB3 seeds the VecEnv with the model's seed: keep it in the training range, never an evaluation seed.
    model = MaskablePPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=64, n_epochs=2,
                        seed=TRAINING_SEED_BASE + 1000 * args.seed, device="cpu", verbose=0)
    model.learn(total_timesteps=args.steps, progress_bar=False)
    venv.close()
    counts = {key: sum(getattr(c, key) for c in copies) for key in ("decisions", "outside_mask", "invalid", "clashes")}
    print(f"SuperSuit + MaskablePPO on {args.scenario}: {model.num_timesteps} transitions "
          f"({venv.num_envs} vector slots: {args.num_envs} envs x {len(parallel.possible_agents)} AMRs); "
          f"{counts['decisions']} AMR decisions, {counts['outside_mask']} actions outside their mask, "
          f"{counts['invalid']} invalid, all clashes: {counts['invalid'] == counts['clashes']}")
    assert model.num_timesteps >= args.steps, f"trained on {model.num_timesteps} transitions, fewer than --steps"
    assert counts["decisions"] > 0, "no AMR decision was taken"
    assert counts["outside_mask"] == 0, f"{counts['outside_mask']} actions outside their mask"
    assert counts["invalid"] == counts["clashes"], "an invalid action that was not a clash"
    return {"timesteps": int(model.num_timesteps), **counts}


if __name__ == "__main__":
    main(sys.argv[1:])
