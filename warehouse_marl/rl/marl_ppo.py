"""sb3-contrib's ``MaskablePPO`` fed by the per-AMR semi-MDP sampler (:mod:`.marl_collect`): IPPO and MAPPO.

Only ``collect_rollouts`` changes. The loss, the clipping, GAE, the advantage normalisation, the optimiser
and the minibatching are ``MaskablePPO``'s. The rollout buffer receives each AMR's trajectory of whole
replications as one contiguous episode, so GAE bootstraps every transition from the same AMR's next
decision and a trajectory's last transition from nothing (the replication's end) or, at ``max_steps``, from
its own value estimate (added to its reward; the state at the cut is not observed). When the buffer fills in
the middle of a trajectory, the transition cut is bootstrapped from its next decision's value.
"""

from __future__ import annotations

import numpy as np
import torch as th
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.buffers import MaskableRolloutBuffer

from warehouse_marl.rl.marl_collect import Replication, ShardedSampler, TorchBatchPolicy, VectorSampler


class MarlPPO(MaskablePPO):
    """``MaskablePPO`` whose rollouts are per-AMR trajectories from a :class:`VectorSampler` (or a
    :class:`ShardedSampler`).

    Build it with a one-env ``DummyVecEnv`` that only carries the spaces, then set :attr:`sampler`.
    ``num_timesteps`` counts decisions.

    Attributes:
        sampler: Where the replications come from (``collect(policy, decisions)``).
        last_replications: The replications of the latest rollout (for the training curve).
    """

    sampler: VectorSampler | ShardedSampler
    last_replications: list[Replication]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "sampler", "last_replications"]

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps, use_masking=True) -> bool:
        """Fill ``rollout_buffer`` with ``n_rollout_steps`` per-AMR transitions (module docstring)."""
        assert isinstance(rollout_buffer, MaskableRolloutBuffer)
        self.policy.set_training_mode(False)
        rollout_buffer.reset()
        callback.on_rollout_start()
        replications = self.sampler.collect(TorchBatchPolicy(self.policy), n_rollout_steps)
        filled, last_value, last_done = 0, 0.0, True
        for rep in replications:
            for steps in rep.steps:
                for k, (obs, mask, action, value, log_prob, reward) in enumerate(steps):
                    if filled == n_rollout_steps:
                        break
                    last = k + 1 == len(steps)
                    if last and rep.truncated:  # cut by max_steps: bootstrap from its own value
                        reward += self.gamma * value
                    rollout_buffer.add(obs[None], np.array([[action]]), np.array([reward], np.float32),
                                       np.array([k == 0]), th.tensor([[value]]), th.tensor([log_prob]),
                                       action_masks=mask[None])
                    filled += 1
                    last_done = last
                    last_value = 0.0 if last else steps[k + 1][3]
        self.num_timesteps += filled
        self.last_replications = replications
        rollout_buffer.compute_returns_and_advantage(last_values=th.tensor([[last_value]]),
                                                     dones=np.array([last_done]))
        callback.update_locals(locals())
        callback.on_step()
        callback.on_rollout_end()
        return True


__all__ = ["MarlPPO"]
