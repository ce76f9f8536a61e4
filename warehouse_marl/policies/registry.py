"""The policy registry: a name per dispatcher, each an entry point string loaded on first use.

Entry points (``"module:attribute"``, the attribute a class or factory called with the entry's keyword
arguments) keep the registry free of imports: a policy that needs torch loads torch only when it is made, and
a policy module may use :func:`make_policy` itself (``rollout`` takes its base policy by name).
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

from warehouse_marl.core.config import TRAINING_NEAR_PENALTY
from warehouse_marl.policies.base import Policy

_RULES = "warehouse_marl.policies.rules"
_PLANNER = "warehouse_marl.policies.planner:PlannerDispatch"
_PAPER_DQN = "warehouse_marl.policies.paper_dqn:PaperDQNPolicy"
_ROLLOUT = "warehouse_marl.policies.lookahead:Rollout"

_REGISTRY: dict[str, tuple[str | Callable[..., Policy], dict[str, Any]]] = {
    "std": (f"{_RULES}:ShortestTravelDistance", {}),
    "random": (f"{_RULES}:RandomDispatch", {}),
    "fcfs": (f"{_RULES}:FirstComeFirstServed", {}),  # the oldest visible task
    "std-age": (f"{_RULES}:AgeCappedSTD", {}),  # ours: STD, but a task older than an age cap goes first
    "paper-dqn": (_PAPER_DQN, {"shield": False}),
    "paper-dqn-shield": (_PAPER_DQN, {"shield": True}),  # ours: the same model behind a one-step conflict shield
    "planner": (_PLANNER, {"near_penalty": 0.0, "name": "planner"}),
    # ours: the shipped DQN's traffic penalty, 0.15 a step within 4 ft (3 moves)
    "planner-traffic": (_PLANNER, {"near_penalty": TRAINING_NEAR_PENALTY, "name": "planner-traffic"}),
    # ours: look-ahead through the simulator, base STD, makespan objective (lifelong: the revealed tasks' flow time)
    "rollout": (_ROLLOUT, {}),
    "rollout-flow": (_ROLLOUT, {"objective": "flow"}),  # ours: the same, sum-of-delivery-times objective
    "plan": ("warehouse_marl.policies.plan:PlanDispatch", {}),  # ours: the optimal traffic-free plan, re-solved
    # ours: a plan of the tasks left, improved by annealing at every request (with traffic, in forks)
    "search": ("warehouse_marl.policies.search:SearchDispatch", {}),
    # ours: the rollout distilled into a candidate scorer (DAgger); no look-ahead at decision time
    "distilled": ("warehouse_marl.policies.distilled:DistilledDispatch", {}),
    # ours: the same scorer learnt from the env's reward alone by PPO, every AMR one agent (train-marl)
    "ippo": ("warehouse_marl.policies.distilled:RewardTrainedDispatch", {"algo": "ippo"}),
    "mappo": ("warehouse_marl.policies.distilled:RewardTrainedDispatch", {"algo": "mappo"}),
}


def register_policy(name: str, factory: Callable[[], Policy] | str, **kwargs: Any) -> None:
    """Register a policy under ``name`` (lowercase, no commas).

    Args:
        name: The registry name.
        factory: A callable returning a fresh policy, or an entry point string ``"module:attribute"``.
        **kwargs: Keyword arguments for the factory.
    """
    if not name or name != name.lower() or "," in name:
        raise ValueError(f"policy name must be lowercase without commas, got {name!r}")
    if isinstance(factory, str) and factory.count(":") != 1:
        raise ValueError(f"policy {name!r}: an entry point is 'module:attribute', got {factory!r}")
    _REGISTRY[name] = (factory, dict(kwargs))


def policy_names() -> list[str]:
    """Names of the registered policies."""
    return sorted(_REGISTRY)


def policy_entry(name: str) -> tuple[str | Callable[..., Policy], dict[str, Any]]:
    """The registration of ``name``: ``(factory or entry point string, keyword arguments)``.

    Another process can :func:`register_policy` it again (``register_policy(name, factory, **kwargs)``): the
    Ray backend sends it with each task, so a policy registered at run time is known on every node.

    Raises:
        KeyError: Unknown name; the message lists the known ones.
    """
    try:
        factory, kwargs = _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown policy {name!r}; known: {', '.join(policy_names())}") from None
    return factory, dict(kwargs)


def _load(entry: str | Callable[..., Policy]) -> Callable[..., Policy]:
    if callable(entry):
        return entry
    module, attribute = entry.split(":")
    return getattr(importlib.import_module(module), attribute)


def make_policy(name: str) -> Policy:
    """A fresh instance of the registered policy ``name``.

    Raises:
        KeyError: Unknown name; the message lists the known ones.
    """
    try:
        factory, kwargs = _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown policy {name!r}; known: {', '.join(policy_names())}") from None
    return _load(factory)(**kwargs)


def submission_factory(name: str) -> Callable[[str | None], Policy]:
    """A leaderboard file's ``make_policy(weights_path)`` for the registered policy ``name`` (it takes no weights)."""

    def make_policy_for_submission(weights_path: str | None = None) -> Policy:
        if weights_path is not None:
            raise ValueError(f"{name} takes no weights, got weights_path={weights_path!r}")
        return make_policy(name)

    return make_policy_for_submission


__all__ = ["make_policy", "policy_entry", "policy_names", "register_policy", "submission_factory"]
