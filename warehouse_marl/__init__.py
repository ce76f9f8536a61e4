"""warehouse_marl: a benchmark for dispatching autonomous mobile robots in a warehouse.

It reproduces Li et al., "Task selection by autonomous mobile robots in a
warehouse using deep reinforcement learning" (WSC 2019). The simulator core
(``warehouse_marl.core``) needs numpy alone.

Quick use::

    from warehouse_marl import get_scenario, make_policy
    print(get_scenario("S2A4").run(make_policy("std"), seed=1).summary())

    import warehouse_marl, gymnasium
    aec = warehouse_marl.env(scenario="S2A4")                  # PettingZoo AEC env, an agent per AMR
    dispatch = gymnasium.make("warehouse_marl/Dispatch-S2A3-v0")  # the paper's dispatching-agent view
"""

from warehouse_marl.policies import make_policy, policy_names, register_policy
from warehouse_marl.scenarios import custom_scenario, get_scenario, register_scenario, scenario_ids

__version__ = "0.1.0"

try:  # the environments need gymnasium and pettingzoo; the simulator core does not
    import gymnasium as _gymnasium  # noqa: F401
    import pettingzoo as _pettingzoo  # noqa: F401
except ImportError:  # pragma: no cover - exercised by the numpy-only import test
    pass
else:
    import warehouse_marl.envs.dispatch  # noqa: F401  registers warehouse_marl/Dispatch-*-v0
    from warehouse_marl.envs.aec import env, raw_env  # registers warehouse_marl/Warehouse-*-v0

__all__ = [
    "__version__", "custom_scenario", "env", "raw_env", "get_scenario", "make_policy", "policy_names", "register_policy",
    "register_scenario", "scenario_ids",
]
