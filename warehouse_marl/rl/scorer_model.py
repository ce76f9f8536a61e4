"""The candidate scorer in torch, for training (:class:`CandidateScorer`), and its tensors as numpy arrays.

Deciding never needs it: :class:`~warehouse_marl.rl.scorer.NumpyScorer` is the same forward pass in numpy,
and the reference.
"""

from __future__ import annotations

import numpy as np
import torch as th
from torch import nn


class CandidateScorer(nn.Module):
    """The scorer in torch (the numpy twin, :class:`~warehouse_marl.rl.scorer.NumpyScorer`, is the reference).

    Args:
        num_inputs: Candidate features plus context features.
        hidden: Layer width.
    """

    def __init__(self, num_inputs: int, hidden: int):
        super().__init__()
        self.register_buffer("in_mean", th.zeros(num_inputs))
        self.register_buffer("in_std", th.ones(num_inputs))
        self.enc = nn.Sequential(nn.Linear(num_inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.head = nn.Sequential(nn.Linear(3 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, x: th.Tensor) -> th.Tensor:
        """``(B, M) scores`` of ``(B, M, num_inputs)`` inputs (every request of a batch has ``M`` candidates)."""
        h = self.enc((x - self.in_mean) / self.in_std)
        pool = th.cat([h.mean(dim=1), h.amax(dim=1)], dim=-1)
        z = th.cat([h, pool[:, None, :].expand(-1, h.shape[1], -1)], dim=-1)
        return self.head(z).squeeze(-1)


def numpy_state(model: CandidateScorer) -> dict[str, np.ndarray]:
    """The model's tensors as numpy arrays (for :class:`~warehouse_marl.rl.scorer.NumpyScorer` and the worker
    processes)."""
    return {k: v.detach().cpu().numpy().copy() for k, v in model.state_dict().items()}


__all__ = ["CandidateScorer", "numpy_state"]
