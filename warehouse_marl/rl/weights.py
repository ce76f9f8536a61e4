"""Weights files of the paper's DQN: the online net's ``state_dict``, tensors only, never a pickle.

:func:`save_weights` writes one atomically (:func:`atomic_torch_save`), :func:`read_weights` checks one (a
corrupt or truncated file is a one-line ``ValueError``), :func:`load_weights`
loads one into a network of the same architecture and :func:`warm_start_weights`
into one that may have gained input channels. Every read is
``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import TYPE_CHECKING

import torch as th

from warehouse_marl.core.files import atomic_write

if TYPE_CHECKING:  # annotations only (qrdqn imports this module)
    from sb3_contrib import QRDQN

    from warehouse_marl.rl.networks import DuelingQRDQNPolicy
    from warehouse_marl.rl.qrdqn import PaperQRDQN

__all__ = ["atomic_torch_save", "load_weights", "read_weights", "save_weights", "warm_start_weights"]


def _policy_of(model_or_policy: PaperQRDQN | QRDQN | DuelingQRDQNPolicy) -> DuelingQRDQNPolicy:
    policy = getattr(model_or_policy, "policy", model_or_policy)
    if not hasattr(policy, "quantile_net"):
        raise ValueError(f"model_or_policy must be a QR-DQN model or policy, got {type(model_or_policy).__name__}")
    return policy


def atomic_torch_save(obj: object, path: str | os.PathLike) -> Path:
    """``torch.save`` ``obj`` to ``path`` whole or not at all (:func:`~warehouse_marl.core.files.atomic_write`),
    readable by all (a shipped model); the folder is made.

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    th.save(obj, buffer)
    atomic_write(path, buffer.getvalue())
    os.chmod(path, 0o644)  # atomic_write's temporary file is private to its owner
    return path


def save_weights(model_or_policy: PaperQRDQN | QRDQN | DuelingQRDQNPolicy, path: str | os.PathLike) -> Path:
    """Write the online net's ``state_dict`` (tensors only) with ``torch.save``, atomically.

    Args:
        model_or_policy: A model or its policy.
        path: The ``.pt`` file to write.

    Returns:
        The path written.
    """
    policy = _policy_of(model_or_policy)
    state = {name: tensor.detach().cpu().clone() for name, tensor in policy.quantile_net.state_dict().items()}
    return atomic_torch_save(state, path)


def read_weights(path: str | os.PathLike, map_location: str | th.device = "cpu") -> dict[str, th.Tensor]:
    """A weights file's tensors (``torch.load(weights_only=True)``), checked to be what :func:`save_weights` writes.

    Args:
        path: The ``.pt`` file.
        map_location: The device to load the tensors on.

    Returns:
        The ``state_dict``: tensor name to tensor.

    Raises:
        ValueError: The file cannot be read, is not one ``torch.save`` wrote (a text file, a truncated
            download), or holds something other than named tensors; one line naming the file.
    """
    path = Path(path)
    try:
        state = th.load(path, map_location=map_location, weights_only=True)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the weights file ({exc.strerror or exc})") from None
    except Exception as exc:  # torch's reader raises RuntimeError, UnpicklingError, KeyError, EOFError, ...
        detail = " ".join(str(exc).split()).split(". ")[0][:160]
        raise ValueError(
            f"{path}: not a weights file written by torch.save (corrupt or truncated?): "
            f"{type(exc).__name__}{': ' + detail if detail else ''}"
        ) from None
    if not (isinstance(state, dict) and state
            and all(isinstance(k, str) and isinstance(v, th.Tensor) for k, v in state.items())):
        raise ValueError(f"{path}: holds a {type(state).__name__}, not a state_dict of named tensors "
                         "(what save_weights writes)")
    return state


def load_weights(
    model_or_policy: PaperQRDQN | QRDQN | DuelingQRDQNPolicy, path: str | os.PathLike
) -> DuelingQRDQNPolicy:
    """Load weights saved by :func:`save_weights` into the online and target nets (``weights_only=True``).

    Args:
        model_or_policy: A model or policy of the same architecture.
        path: The ``.pt`` file.

    Returns:
        The policy, loaded.

    Raises:
        ValueError: The file is not a weights file (:func:`read_weights`), or its tensors' names or shapes
            are not this network's.
    """
    policy = _policy_of(model_or_policy)
    state = read_weights(path, policy.device)
    new = policy.quantile_net.state_dict()
    if set(state) != set(new):
        raise ValueError(f"{path}: its tensors {sorted(set(state) ^ set(new))} do not match this network's")
    for name, tensor in state.items():
        if tensor.shape != new[name].shape:
            raise ValueError(f"{path}: tensor {name!r} has shape {tuple(tensor.shape)}, this network needs "
                             f"{tuple(new[name].shape)}")
    policy.quantile_net.load_state_dict(state)
    policy.quantile_net_target.load_state_dict(state)
    return policy


def warm_start_weights(
    model_or_policy: PaperQRDQN | QRDQN | DuelingQRDQNPolicy, path: str | os.PathLike
) -> DuelingQRDQNPolicy:
    """Start the online and target nets from another model's weights (``weights_only=True``).

    Every tensor must have the same shape, except that a convolution's weight
    may gain input channels (``(out, in_old, k, k)`` into ``(out, in_new, k,
    k)``, ``in_new > in_old``, as when a run adds the route channel after the
    frames): the old weights fill the first ``in_old`` channels and the new
    ones start at zero, so the network computes exactly what the old one did.

    Args:
        model_or_policy: The new model or its policy.
        path: A ``.pt`` file written by :func:`save_weights`.

    Returns:
        The policy, loaded.

    Raises:
        ValueError: The file is not a weights file (:func:`read_weights`), or a tensor is missing, extra, or
            of a shape that cannot grow into the new one.
    """
    policy = _policy_of(model_or_policy)
    old = read_weights(path, policy.device)
    new = policy.quantile_net.state_dict()
    if set(old) != set(new):
        raise ValueError(f"{path}: its tensors {sorted(set(old) ^ set(new))} do not match this network's")
    merged = {}
    for name, target in new.items():
        source = old[name]
        if source.shape == target.shape:
            merged[name] = source
        elif (source.dim() == 4 and target.dim() == 4 and source.shape[0] == target.shape[0]
              and source.shape[2:] == target.shape[2:] and source.shape[1] < target.shape[1]):
            grown = th.zeros_like(target)
            grown[:, : source.shape[1]] = source
            merged[name] = grown
        else:
            raise ValueError(f"{path}: tensor {name!r} has shape {tuple(source.shape)}, this network needs "
                             f"{tuple(target.shape)} (only a convolution's input channels may grow)")
    policy.quantile_net.load_state_dict(merged)
    policy.quantile_net_target.load_state_dict(merged)
    return policy
