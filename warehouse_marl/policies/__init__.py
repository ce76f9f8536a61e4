"""Dispatch policies and their registry.

``make_policy("std")`` builds a registered policy; ``register_policy`` adds one (:mod:`.registry`).
"""

from warehouse_marl.policies.base import Policy
from warehouse_marl.policies.lookahead import Rollout
from warehouse_marl.policies.plan import PlanDispatch
from warehouse_marl.policies.registry import make_policy, policy_names, register_policy, submission_factory
from warehouse_marl.policies.rules import RandomDispatch, ShortestTravelDistance

__all__ = ["PlanDispatch", "Policy", "RandomDispatch", "Rollout", "ShortestTravelDistance", "make_policy",
           "policy_names", "register_policy", "submission_factory"]
