"""The environments: thin PettingZoo and Gymnasium adapters over the core.

* :mod:`warehouse_marl.envs.aec`: the PettingZoo AEC env, one agent per AMR (``env``, ``raw_env``), and
  :mod:`warehouse_marl.envs.parallel`, the Parallel env (``parallel_env``); what they share in
  :mod:`warehouse_marl.envs.multiagent`, their observations in :mod:`warehouse_marl.envs.aec_obs`.
* :mod:`warehouse_marl.envs.dispatch`: the paper's dispatching-agent view as a Gymnasium env (``DispatchEnv``);
  its frames in :mod:`warehouse_marl.envs.frames`.
* :mod:`warehouse_marl.envs.candidates`: the AEC env's information per candidate task, for the ``distilled``
  dispatcher's scorer (numpy).

Importing this package registers every id (:mod:`warehouse_marl.envs.registration`).
"""

from warehouse_marl.envs.aec import WarehouseAecEnv, env, raw_env
from warehouse_marl.envs.dispatch import DispatchEnv
from warehouse_marl.envs.parallel import WarehouseParallelEnv, parallel_env
from warehouse_marl.envs.registration import register_envs

register_envs()

__all__ = ["DispatchEnv", "WarehouseAecEnv", "WarehouseParallelEnv", "env", "parallel_env", "raw_env", "register_envs"]
