"""mappo: one candidate scorer shared by every AMR, trained by MAPPO from the env's reward alone (ours).

The built-in ``mappo`` policy (the shipped model in ``baselines/mappo/``: sb3-contrib's MaskablePPO on per-AMR
semi-MDP transitions of the PettingZoo AEC env, makespan reward, no teacher and no look-ahead; in training,
a centralised critic saw the global state) in the submission format of ``leaderboard/README.md``::

    warehouse-marl submit leaderboard/baselines/mappo.py --name mappo --workers 2
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh ``mappo`` dispatcher with the shipped model (``baselines/mappo/``)."""
    if weights_path is not None:
        raise ValueError(f"mappo loads its shipped model itself, got weights_path={weights_path!r}")
    return make_builtin("mappo")
