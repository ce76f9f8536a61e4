"""Every env id the package registers, in one place, by string entry point (nothing is imported to register).

``import warehouse_marl`` (and ``import warehouse_marl.envs``) calls :func:`register_envs`:

* Gymnasium: ``warehouse_marl/Dispatch-<scenario>`` (the paper's dispatching-agent view,
  :class:`~warehouse_marl.envs.dispatch.DispatchEnv`) for each of the paper's scenarios
  (:func:`~warehouse_marl.core.scenarios.paper_scenario_ids`);
* PettingZoo (>= 1.27, which has a registry): ``warehouse_marl/Warehouse-<scenario>`` for every registered
  benchmark scenario (:func:`~warehouse_marl.core.scenarios.scenario_ids`), twice: the AEC env
  (:func:`~warehouse_marl.envs.aec.env`, ``pettingzoo.make("aec", id)``) and the Parallel env
  (:func:`~warehouse_marl.envs.parallel.parallel_env`, ``pettingzoo.make("parallel", id)``).

``gymnasium.make("warehouse_marl.envs:warehouse_marl/Dispatch-S2A3-v0")`` imports this package itself (handy in
subprocess vector envs).
"""

from __future__ import annotations

import warnings

import gymnasium
import pettingzoo

from warehouse_marl.core.scenarios import paper_scenario_ids, scenario_ids

ENV_NAMESPACE = "warehouse_marl"
"""Namespace of every id registered here."""

DISPATCH_ENTRY_POINT = "warehouse_marl.envs.dispatch:DispatchEnv"
"""What the Gymnasium ids build."""
AEC_ENTRY_POINT = "warehouse_marl.envs.aec:env"
"""What the PettingZoo AEC ids build."""
PARALLEL_ENTRY_POINT = "warehouse_marl.envs.parallel:parallel_env"
"""What the PettingZoo Parallel ids build."""


def dispatch_env_id(scenario_id: str) -> str:
    """The Gymnasium id of a scenario's dispatching-agent env: ``"S2A3-v0"`` -> ``"warehouse_marl/Dispatch-S2A3-v0"``."""
    return f"{ENV_NAMESPACE}/Dispatch-{scenario_id}"


def aec_env_id(scenario_id: str) -> str:
    """The PettingZoo id of a scenario's AEC env: ``"S2A4-v0"`` -> ``"warehouse_marl/Warehouse-S2A4-v0"``."""
    return f"{ENV_NAMESPACE}/Warehouse-{scenario_id}"


def dispatch_env_ids() -> dict[str, str]:
    """``{Gymnasium id: scenario id}`` of the dispatching-agent envs (global view, paper mode by default)."""
    return {dispatch_env_id(sid): sid for sid in paper_scenario_ids()}


def register_envs() -> list[str]:
    """Register every id (idempotent; scenarios registered since the last call get theirs too).

    Returns:
        The Gymnasium ids, then the PettingZoo ids, each once (they name an AEC and a Parallel env; none on
        PettingZoo < 1.27, with a warning).
    """
    ids = []
    for env_id, scenario_id in dispatch_env_ids().items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=DISPATCH_ENTRY_POINT, kwargs={"scenario": scenario_id})
        ids.append(env_id)
    register = getattr(pettingzoo, "register", None)
    if register is None:  # PettingZoo < 1.27 has no registry
        warnings.warn(
            f"pettingzoo {pettingzoo.__version__} has no env registry; use warehouse_marl.envs.aec.env(...) "
            "(pettingzoo.make needs pettingzoo >= 1.27)",
            stacklevel=2,
        )
        return ids
    for sid in scenario_ids():
        env_id = aec_env_id(sid)
        if env_id not in pettingzoo.aec_registry:
            register("aec", env_id, entry_point=AEC_ENTRY_POINT, kwargs={"scenario": sid})
        if env_id not in pettingzoo.parallel_registry:
            register("parallel", env_id, entry_point=PARALLEL_ENTRY_POINT, kwargs={"scenario": sid})
        ids.append(env_id)
    return ids


__all__ = [
    "AEC_ENTRY_POINT", "DISPATCH_ENTRY_POINT", "PARALLEL_ENTRY_POINT", "ENV_NAMESPACE", "aec_env_id", "dispatch_env_id", "dispatch_env_ids",
    "register_envs",
]
