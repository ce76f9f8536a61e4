"""warehouse_marl: a benchmark for dispatching autonomous mobile robots in a warehouse.

It reproduces Li et al., "Task selection by autonomous mobile robots in a
warehouse using deep reinforcement learning" (WSC 2019). The simulator core
(``warehouse_marl.core``) needs numpy alone; this module loads the layers above
it only when one of their names is used.

Quick use::

    from warehouse_marl import get_scenario, make_policy
    print(get_scenario("S2A4").run(make_policy("std"), seed=1).summary())

    import gymnasium, warehouse_marl.envs                       # registers the Gymnasium and PettingZoo ids
    aec = warehouse_marl.env(scenario="S2A4")                   # PettingZoo AEC env, an agent per AMR
    par = warehouse_marl.parallel_env(scenario="S2A4")          # PettingZoo Parallel env: idle AMRs act at once
    dispatch = gymnasium.make("warehouse_marl/Dispatch-S2A3-v0")  # the paper's dispatching-agent view
"""

from __future__ import annotations

import importlib

from warehouse_marl._version import __version__

_LAZY = {
    "make_policy": "warehouse_marl.policies",
    "policy_names": "warehouse_marl.policies",
    "register_policy": "warehouse_marl.policies",
    "custom_scenario": "warehouse_marl.core.scenarios",
    "get_scenario": "warehouse_marl.core.scenarios",
    "register_scenario": "warehouse_marl.core.scenarios",
    "scenario_ids": "warehouse_marl.core.scenarios",
    "env": "warehouse_marl.envs",
    "parallel_env": "warehouse_marl.envs",
    "raw_env": "warehouse_marl.envs",
}


def __getattr__(name: str):
    """The public names, each imported from its layer on first use (so ``import warehouse_marl.core`` stays light)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'warehouse_marl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = [
    "__version__", "custom_scenario", "env", "parallel_env", "raw_env", "get_scenario", "make_policy", "policy_names",
    "register_policy", "register_scenario", "scenario_ids",
]
