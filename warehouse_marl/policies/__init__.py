"""Dispatch policies and their registry.

``make_policy("std")`` builds a registered policy; ``register_policy`` adds one.
"""

from __future__ import annotations

from typing import Callable

from warehouse_marl.policies.base import Policy
from warehouse_marl.policies.lookahead import Rollout
from warehouse_marl.policies.plan import PlanDispatch
from warehouse_marl.policies.rules import RandomDispatch, ShortestTravelDistance


def _planner(near_cost: float, name: str) -> Callable[[], Policy]:
    def factory() -> Policy:
        from warehouse_marl.policies.planner import PlannerDispatch  # lazy: needs gymnasium

        return PlannerDispatch(near_cost, name)

    return factory


def _paper_dqn(shield: bool) -> Callable[[], Policy]:
    def factory() -> Policy:
        from warehouse_marl.policies.paper_dqn import PaperDQNPolicy  # lazy: needs torch

        return PaperDQNPolicy(shield=shield)

    return factory


_REGISTRY: dict[str, Callable[[], Policy]] = {
    "std": ShortestTravelDistance,
    "random": RandomDispatch,
    "paper-dqn": _paper_dqn(False),
    "paper-dqn-shield": _paper_dqn(True),  # ours: the same model behind a one-step conflict shield
    "planner": _planner(0.0, "planner"),
    "planner-traffic": _planner(3.0, "planner-traffic"),  # the cpu recipe's traffic penalty 0.15 = 3 moves
    "rollout": Rollout,  # ours: look-ahead through the simulator, base STD, makespan objective
    "rollout-flow": lambda: Rollout(objective="flow"),  # ours: the same, sum-of-delivery-times objective
    "plan": PlanDispatch,  # ours: the optimal traffic-free plan, re-solved on drift
}


def register_policy(name: str, factory: Callable[[], Policy]) -> None:
    """Register a policy factory under ``name`` (lowercase, no commas)."""
    if not name or name != name.lower() or "," in name:
        raise ValueError(f"policy name must be lowercase without commas, got {name!r}")
    _REGISTRY[name] = factory


def policy_names() -> list[str]:
    """Names of the registered policies."""
    return sorted(_REGISTRY)


def submission_factory(name: str) -> Callable[[str | None], Policy]:
    """A leaderboard file's ``make_policy(weights_path)`` for the registered policy ``name`` (it takes no weights)."""

    def make_policy_for_submission(weights_path: str | None = None) -> Policy:
        if weights_path is not None:
            raise ValueError(f"{name} takes no weights, got weights_path={weights_path!r}")
        return make_policy(name)

    return make_policy_for_submission


def make_policy(name: str) -> Policy:
    """A fresh instance of the registered policy ``name``.

    Raises:
        KeyError: Unknown name; the message lists the known ones.
    """
    try:
        return _REGISTRY[name]()
    except KeyError:
        raise KeyError(f"unknown policy {name!r}; known: {', '.join(policy_names())}") from None


__all__ = ["PlanDispatch", "Policy", "RandomDispatch", "Rollout", "ShortestTravelDistance", "make_policy",
           "policy_names", "register_policy", "submission_factory"]
