"""The network that IPPO and MAPPO train (``warehouse-marl train-marl``): one shared per-candidate scorer for
every AMR, with the critic each algorithm has, as an sb3-contrib ``MaskablePPO`` policy.

The *actor* is the ``distilled`` dispatcher's network (:class:`~warehouse_marl.rl.scorer_model.CandidateScorer`,
a deep set over the request's candidate tasks: one shared MLP per candidate row of
:data:`~warehouse_marl.envs.candidates.CANDIDATE_FEATURES` and the request's
:data:`~warehouse_marl.envs.candidates.CONTEXT_FEATURES`, mean and max pooled, one score per row), run on a
padded batch with a mask: the scores of the task slots are the action logits, so the policy is
permutation-equivariant over the slots and the same for any fleet. Exported (:func:`scorer_state`), it is a
scorer folder that :class:`~warehouse_marl.policies.distilled.DistilledDispatch` loads and runs in numpy.

The *critic* is where the two algorithms differ:

* ``ippo``: each AMR's critic sees its own observation, the same candidate rows, through its own deep set.
* ``mappo``: a centralised critic sees the env's global state (:meth:`WarehouseBase.state
  <warehouse_marl.envs.multiagent.WarehouseBase.state>`: every AMR's block in AMR order and every task slot's),
  through an MLP.

One observation vector carries both (:class:`ObservationLayout`): the slots' validity, the padded candidate
rows, then the global state (``mappo`` only). sb3-contrib's buffer, losses and optimiser are used unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium
import numpy as np
import torch as th
from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from warehouse_marl.rl.scorer import SCORER_TENSORS
from warehouse_marl.rl.scorer_model import CandidateScorer

CRITICS = {"ippo": "own", "mappo": "state"}
"""Each algorithm's critic input: the AMR's own observation, or the global state."""


@dataclass(frozen=True)
class ObservationLayout:
    """Where each part sits in the flat observation: ``[valid (slots), rows (slots x inputs), state (state_size)]``.

    Attributes:
        slots: Task slots (the env's ``max_tasks``).
        inputs: Candidate features plus context features per row.
        state_size: Length of the global state (0 when the critic does not read it).
    """

    slots: int
    inputs: int
    state_size: int = 0

    @property
    def size(self) -> int:
        """Length of the flat observation."""
        return self.slots * (1 + self.inputs) + self.state_size

    def space(self) -> gymnasium.spaces.Box:
        """The observation space (unbounded floats)."""
        return gymnasium.spaces.Box(-np.inf, np.inf, (self.size,), np.float32)

    def pack(self, slots: np.ndarray, rows: np.ndarray, context: np.ndarray, state: np.ndarray | None = None,
             out: np.ndarray | None = None) -> np.ndarray:
        """One observation: candidate ``rows`` (``(M, F)``) with ``context`` (``(C,)``) in task ``slots`` (``(M,)``)."""
        obs = np.zeros(self.size, np.float32) if out is None else out
        obs[:] = 0.0
        obs[slots] = 1.0
        grid = obs[self.slots: self.slots * (1 + self.inputs)].reshape(self.slots, self.inputs)
        width = rows.shape[1]
        grid[slots, :width] = rows
        grid[slots, width:] = context
        if self.state_size:
            obs[self.slots * (1 + self.inputs):] = state
        return obs

    def split(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """``(valid (B, slots), rows (B, slots, inputs), state (B, state_size))`` of a batch of observations."""
        end = self.slots * (1 + self.inputs)
        rows = obs[:, self.slots:end].reshape(len(obs), self.slots, self.inputs)
        return obs[:, : self.slots], rows, obs[:, end:]


class MaskedScorer(CandidateScorer):
    """:class:`CandidateScorer` on padded rows: the pooling reads only the valid ones (its tensors are the same)."""

    def forward(self, x: th.Tensor, valid: th.Tensor | None = None) -> th.Tensor:
        if valid is None:
            return super().forward(x)
        h = self.enc((x - self.in_mean) / self.in_std) * valid[..., None]  # (B, M, hidden), 0 on padding
        mean = h.sum(dim=1) / valid.sum(dim=1, keepdim=True).clamp(min=1.0)
        pool = th.cat([mean, h.amax(dim=1)], dim=-1)  # the ReLU makes h >= 0, so padding's 0 never wins the max
        z = th.cat([h, pool[:, None, :].expand(-1, h.shape[1], -1)], dim=-1)
        return self.head(z).squeeze(-1)


class _SetCritic(nn.Module):
    """The ``ippo`` critic's body: a deep set over the AMR's own candidate rows (masked mean and max)."""

    def __init__(self, inputs: int, hidden: int):
        super().__init__()
        self.enc = nn.Sequential(nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.out = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU())

    def forward(self, x: th.Tensor, valid: th.Tensor) -> th.Tensor:
        h = self.enc(x) * valid[..., None]
        mean = h.sum(dim=1) / valid.sum(dim=1, keepdim=True).clamp(min=1.0)
        return self.out(th.cat([mean, h.amax(dim=1)], dim=-1))


class CandidateExtractor(BaseFeaturesExtractor):
    """The actor's slot scores and the critic's features of a batch: ``[scores (slots), critic (hidden)]``.

    Args:
        observation_space: The flat observation's space (:meth:`ObservationLayout.space`).
        layout: The observation's layout.
        hidden: Width of every layer.
        critic: ``"own"`` (IPPO) or ``"state"`` (MAPPO); :data:`CRITICS`.
        in_mean, in_std: Standardisation of the candidate inputs (the actor's ``in_mean``/``in_std``).
        state_mean, state_std: Standardisation of the global state (``"state"`` critic).
    """

    def __init__(self, observation_space, layout: ObservationLayout, hidden: int, critic: str,
                 in_mean=None, in_std=None, state_mean=None, state_std=None):
        super().__init__(observation_space, features_dim=layout.slots + hidden)
        if critic not in CRITICS.values():
            raise ValueError(f"critic must be one of {sorted(CRITICS.values())}, got {critic!r}")
        if critic == "state" and layout.state_size == 0:
            raise ValueError("a state critic needs an observation layout with the global state")
        self.layout, self.critic_input = layout, critic
        self.actor = MaskedScorer(layout.inputs, hidden)
        with th.no_grad():  # near-uniform logits at the start
            self.actor.head[2].weight.mul_(0.01)
            self.actor.head[2].bias.zero_()
            if in_mean is not None:
                self.actor.in_mean.copy_(th.as_tensor(in_mean, dtype=th.float32))
                self.actor.in_std.copy_(th.as_tensor(in_std, dtype=th.float32))
        if critic == "own":
            self.critic = _SetCritic(layout.inputs, hidden)
        else:
            self.critic = nn.Sequential(nn.Linear(layout.state_size, hidden), nn.ReLU(),
                                        nn.Linear(hidden, hidden), nn.ReLU())
            self.register_buffer("state_mean", th.as_tensor(
                np.zeros(layout.state_size) if state_mean is None else state_mean, dtype=th.float32))
            self.register_buffer("state_std", th.as_tensor(
                np.ones(layout.state_size) if state_std is None else state_std, dtype=th.float32))

    def forward(self, observations: th.Tensor) -> th.Tensor:
        valid, rows, state = self.layout.split(observations)
        scores = self.actor(rows, valid)
        if self.critic_input == "own":
            value = self.critic((rows - self.actor.in_mean) / self.actor.in_std, valid)
        else:
            value = self.critic((state - self.state_mean) / self.state_std)
        return th.cat([scores, value], dim=1)


class _Split(nn.Module):
    """The policy's "MLP extractor": the scores are the actor's latent, the rest the critic's."""

    def __init__(self, slots: int, hidden: int):
        super().__init__()
        self.slots, self.latent_dim_pi, self.latent_dim_vf = slots, slots, hidden

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return features[:, : self.slots]

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return features[:, self.slots:]


class CandidatePolicy(MaskableActorCriticPolicy):
    """``MaskablePPO``'s actor-critic with :class:`CandidateExtractor`: the slot scores are the action logits,
    the value is a linear layer on the critic's features."""

    def _build_mlp_extractor(self) -> None:
        extractor = self.features_extractor
        self.mlp_extractor = _Split(extractor.layout.slots, self.features_dim - extractor.layout.slots)

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor):
        return self.action_dist.proba_distribution(action_logits=latent_pi)


def policy_kwargs(layout: ObservationLayout, hidden: int, algo: str, stats: dict[str, np.ndarray]) -> dict:
    """``MaskablePPO``'s ``policy_kwargs`` for ``algo`` (``"ippo"`` or ``"mappo"``) with the input statistics."""
    if algo not in CRITICS:
        raise ValueError(f"algo must be one of {sorted(CRITICS)}, got {algo!r}")
    return {
        "features_extractor_class": CandidateExtractor,
        "features_extractor_kwargs": {"layout": layout, "hidden": hidden, "critic": CRITICS[algo], **stats},
        "ortho_init": False,  # the scorer keeps PyTorch's default initialisation (near-uniform logits, above)
    }


def scorer_state(policy: CandidatePolicy) -> dict[str, th.Tensor]:
    """The actor's tensors under :data:`~warehouse_marl.rl.scorer.SCORER_TENSORS`' names: a scorer's
    ``model.pt`` (:func:`~warehouse_marl.rl.scorer_files.load_scorer`)."""
    state = policy.features_extractor.actor.state_dict()
    return {name: state[name].detach().cpu().clone() for name in SCORER_TENSORS}


__all__ = ["CRITICS", "CandidateExtractor", "CandidatePolicy", "MaskedScorer", "ObservationLayout", "policy_kwargs",
           "scorer_state"]
