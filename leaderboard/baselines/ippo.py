"""ippo: one candidate scorer shared by every AMR, trained by IPPO from the env's reward alone (ours).

The built-in ``ippo`` policy (the shipped model in ``baselines/ippo/``: sb3-contrib's MaskablePPO on per-AMR
semi-MDP transitions of the PettingZoo AEC env, makespan reward, no teacher and no look-ahead; in training,
each AMR's critic saw its own observation) in the submission format of ``leaderboard/README.md``::

    warehouse-marl submit leaderboard/baselines/ippo.py --name ippo --workers 2
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh ``ippo`` dispatcher with the shipped model (``baselines/ippo/``)."""
    if weights_path is not None:
        raise ValueError(f"ippo loads its shipped model itself, got weights_path={weights_path!r}")
    return make_builtin("ippo")
