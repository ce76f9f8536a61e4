"""The candidate scorer's forward pass in numpy: what the ``distilled`` dispatcher runs per decision.

The network (trained in torch by :mod:`warehouse_marl.rl.distill`, :class:`~warehouse_marl.rl.distill.CandidateScorer`)
is permutation-equivariant over the candidate tasks: every task's row of
:data:`~warehouse_marl.envs.candidates.CANDIDATE_FEATURES`, with the request's
:data:`~warehouse_marl.envs.candidates.CONTEXT_FEATURES` appended, is standardised and embedded by one shared
two-layer MLP (``enc``); the embeddings are pooled (mean and max over the candidates) and each task's
embedding, with the pool, goes through a second shared MLP (``head``) to one score. The highest score is
the dispatch. Evaluating it in numpy avoids torch's per-call overhead (a few matrix products on at most
``num_tasks`` rows) and lets data-collection workers run without torch.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

SCORER_TENSORS = ("in_mean", "in_std", "enc.0.weight", "enc.0.bias", "enc.2.weight", "enc.2.bias",
                  "head.0.weight", "head.0.bias", "head.2.weight", "head.2.bias")
"""The tensors of a scorer's ``state_dict``, by name (``enc.k``/``head.k``: the k-th layer of each MLP)."""


class NumpyScorer:
    """A scorer's forward pass from its tensors (a torch ``state_dict`` or numpy arrays).

    Args:
        state: ``{name: array}`` holding :data:`SCORER_TENSORS`.
        num_inputs: The expected input width (features + context); checked against the tensors when given.

    Raises:
        ValueError: A tensor is missing, or the shapes do not chain (the message names the tensor).
    """

    def __init__(self, state: Mapping[str, object], num_inputs: int | None = None):
        missing = [k for k in SCORER_TENSORS if k not in state]
        if missing:
            raise ValueError(f"scorer weights lack the tensors {missing}")
        w = {k: np.asarray(getattr(state[k], "numpy", lambda: state[k])(), dtype=np.float64) for k in SCORER_TENSORS}
        d = w["enc.0.weight"].shape[1]
        hidden = w["enc.0.weight"].shape[0]
        expected = {"in_mean": (d,), "in_std": (d,), "enc.0.bias": (hidden,), "enc.2.weight": (hidden, hidden),
                    "enc.2.bias": (hidden,), "head.0.weight": (hidden, 3 * hidden), "head.0.bias": (hidden,),
                    "head.2.weight": (1, hidden), "head.2.bias": (1,)}
        for name, shape in expected.items():
            if w[name].shape != shape:
                raise ValueError(f"scorer tensor {name!r} has shape {w[name].shape}, expected {shape}")
        if num_inputs is not None and d != num_inputs:
            raise ValueError(f"scorer takes {d} inputs, the encoder gives {num_inputs}")
        self.num_inputs, self.hidden = d, hidden
        self._scale = 1.0 / w["in_std"]
        self._shift = w["in_mean"]
        self._w = w
        self._enc0_t, self._enc2_t = w["enc.0.weight"].T.copy(), w["enc.2.weight"].T.copy()
        self._head0_t = w["head.0.weight"].T.copy()
        self._head2 = w["head.2.weight"][0].copy()

    def scores(self, rows: np.ndarray, context: np.ndarray) -> np.ndarray:
        """``(M,) float64`` the score of each candidate row (higher is better).

        Args:
            rows: ``(M, F)`` candidate features.
            context: ``(C,)`` the request's context (``F + C == num_inputs``).
        """
        z, _ = self.last_hidden(rows, context)
        return z @ self._head2 + self._w["head.2.bias"][0]

    def last_hidden(self, rows: np.ndarray, context: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(z, x)``: the head's last hidden layer ``(M, hidden)``, which the output layer scores, and the
        standardised inputs ``(M, num_inputs)`` (arguments as :meth:`scores`)."""
        m = len(rows)
        x = np.concatenate([rows, np.broadcast_to(context, (m, len(context)))], axis=1)
        x = (x - self._shift) * self._scale
        w = self._w
        h = np.maximum(x @ self._enc0_t + w["enc.0.bias"], 0.0)
        h = np.maximum(h @ self._enc2_t + w["enc.2.bias"], 0.0)
        pool = np.concatenate([h.mean(axis=0), h.max(axis=0)])
        z = np.concatenate([h, np.broadcast_to(pool, (m, len(pool)))], axis=1)
        return np.maximum(z @ self._head0_t + w["head.0.bias"], 0.0), x


__all__ = ["SCORER_TENSORS", "NumpyScorer"]
