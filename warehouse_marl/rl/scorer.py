"""The candidate scorer's forward pass in numpy: what the ``distilled`` dispatcher runs per decision.

The network (trained in torch by :mod:`warehouse_marl.rl.distill`,
:class:`~warehouse_marl.rl.scorer_model.CandidateScorer`; loaded by :func:`~warehouse_marl.rl.scorer_files.load_scorer`)
is permutation-equivariant over the candidate tasks: every task's row of
:data:`~warehouse_marl.envs.candidates.CANDIDATE_FEATURES`, with the request's
:data:`~warehouse_marl.envs.candidates.CONTEXT_FEATURES` appended, is standardised and embedded by one shared
two-layer MLP (``enc``); the embeddings are pooled (mean and max over the candidates) and each task's
embedding, with the pool, goes through a second shared MLP (``head``) to one score. The highest score is
the dispatch. Evaluating it in numpy avoids torch's per-call overhead (a few matrix products on at most
``num_tasks`` rows) and lets data-collection workers run without torch.

An *ensemble* of ``K`` such networks is one set of the same tensors with a leading axis of length ``K``
(:func:`stack_members`); its score is the mean of the members' scores, computed in one batched product per
layer.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

ARCH = "candidate-deepset-v1"
"""The architecture id a scorer's ``config.json`` names (this forward pass; the torch twin is
:class:`~warehouse_marl.rl.scorer_model.CandidateScorer`)."""

SCORER_TENSORS = ("in_mean", "in_std", "enc.0.weight", "enc.0.bias", "enc.2.weight", "enc.2.bias",
                  "head.0.weight", "head.0.bias", "head.2.weight", "head.2.bias")
"""The tensors of a scorer's ``state_dict``, by name (``enc.k``/``head.k``: the k-th layer of each MLP)."""


def _array(value) -> np.ndarray:
    return np.asarray(getattr(value, "numpy", lambda: value)(), dtype=np.float64)


def stack_members(states: Sequence[Mapping[str, object]]) -> dict[str, np.ndarray]:
    """One ensemble's tensors from the ``state_dict`` s of its members (same shapes): each stacked on a new
    leading axis.

    Raises:
        ValueError: No member, a tensor missing from one, or members of different shapes (names the tensor).
    """
    if not states:
        raise ValueError("an ensemble needs at least one member")
    out = {}
    for name in SCORER_TENSORS:
        if any(name not in s for s in states):
            raise ValueError(f"an ensemble member lacks the tensor {name!r}")
        arrays = [_array(s[name]) for s in states]
        if len({a.shape for a in arrays}) > 1:
            raise ValueError(f"ensemble members differ in the shape of {name!r}: {sorted({a.shape for a in arrays})}")
        out[name] = np.stack(arrays).astype(np.float32)
    return out


class NumpyScorer:
    """A scorer's forward pass from its tensors (a torch ``state_dict`` or numpy arrays), or an ensemble's.

    Args:
        state: ``{name: array}`` holding :data:`SCORER_TENSORS`, each with a leading member axis for an
            ensemble (:func:`stack_members`).
        num_inputs: The expected input width (features + context); checked against the tensors when given.

    Attributes:
        num_inputs: Input width (features + context).
        hidden: Layer width.
        members: Networks averaged (1: a single network).

    Raises:
        ValueError: A tensor is missing, or the shapes do not chain (the message names the tensor).
    """

    def __init__(self, state: Mapping[str, object], num_inputs: int | None = None):
        missing = [k for k in SCORER_TENSORS if k not in state]
        if missing:
            raise ValueError(f"scorer weights lack the tensors {missing}")
        w = {k: _array(state[k]) for k in SCORER_TENSORS}
        single = w["enc.0.weight"].ndim == 2
        if single:
            w = {k: v[None] for k, v in w.items()}
        if w["enc.0.weight"].ndim != 3:
            raise ValueError(f"scorer tensor 'enc.0.weight' has {w['enc.0.weight'].ndim} dimensions, "
                             "expected 2 (or 3 for an ensemble)")
        members, hidden, d = w["enc.0.weight"].shape
        expected = {"in_mean": (d,), "in_std": (d,), "enc.0.bias": (hidden,), "enc.2.weight": (hidden, hidden),
                    "enc.2.bias": (hidden,), "head.0.weight": (hidden, 3 * hidden), "head.0.bias": (hidden,),
                    "head.2.weight": (1, hidden), "head.2.bias": (1,)}
        for name, shape in expected.items():
            if w[name].shape != (members, *shape):
                raise ValueError(f"scorer tensor {name!r} has shape {w[name].shape[1:]}, expected {shape}")
        if num_inputs is not None and d != num_inputs:
            raise ValueError(f"scorer takes {d} inputs, the encoder gives {num_inputs}")
        self.num_inputs, self.hidden, self.members = d, hidden, members
        self._state = w
        self._scale = (1.0 / w["in_std"])[:, None, :]  # (K, 1, d)
        self._shift = w["in_mean"][:, None, :]
        self._enc0_t, self._enc2_t = w["enc.0.weight"].transpose(0, 2, 1).copy(), w["enc.2.weight"].transpose(0, 2, 1).copy()
        self._head0_t = w["head.0.weight"].transpose(0, 2, 1).copy()
        self._head2 = w["head.2.weight"][:, 0, :, None].copy()  # (K, hidden, 1)
        self._bias = {k: w[k][:, None, :] for k in ("enc.0.bias", "enc.2.bias", "head.0.bias", "head.2.bias")}

    def scores(self, rows: np.ndarray, context: np.ndarray) -> np.ndarray:
        """``(M,) float64`` the score of each candidate row (higher is better; an ensemble's mean).

        Args:
            rows: ``(M, F)`` candidate features.
            context: ``(C,)`` the request's context (``F + C == num_inputs``).
        """
        z, _ = self._hidden(rows, context)
        return ((z @ self._head2)[:, :, 0] + self._bias["head.2.bias"][:, :, 0]).mean(axis=0)

    def member(self, k: int) -> NumpyScorer:
        """Member ``k`` of the ensemble as a single network (``member(0)`` of a single network is a copy)."""
        if not 0 <= k < self.members:
            raise ValueError(f"member {k} of a scorer of {self.members}")
        return NumpyScorer({name: value[k] for name, value in self._state.items()})

    def last_hidden(self, rows: np.ndarray, context: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(z, x)``: the head's last hidden layer ``(M, hidden)``, which the output layer scores, and the
        standardised inputs ``(M, num_inputs)`` (arguments as :meth:`scores`; a single network only).

        Raises:
            ValueError: An ensemble (each member has its own hidden layer).
        """
        if self.members != 1:
            raise ValueError(f"last_hidden is a single network's; this scorer averages {self.members}")
        z, x = self._hidden(rows, context)
        return z[0], x[0]

    def _hidden(self, rows: np.ndarray, context: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per member: the head's last hidden layer ``(K, M, hidden)`` and the standardised inputs ``(K, M, d)``."""
        m = len(rows)
        x = np.concatenate([rows, np.broadcast_to(context, (m, len(context)))], axis=1)
        x = (x[None] - self._shift) * self._scale
        b = self._bias
        h = np.maximum(x @ self._enc0_t + b["enc.0.bias"], 0.0)
        h = np.maximum(h @ self._enc2_t + b["enc.2.bias"], 0.0)
        pool = np.concatenate([h.mean(axis=1), h.max(axis=1)], axis=1)  # (K, 2 hidden)
        z = np.concatenate([h, np.broadcast_to(pool[:, None, :], (len(h), m, pool.shape[1]))], axis=2)
        return np.maximum(z @ self._head0_t + b["head.0.bias"], 0.0), x


__all__ = ["ARCH", "SCORER_TENSORS", "NumpyScorer", "stack_members"]
