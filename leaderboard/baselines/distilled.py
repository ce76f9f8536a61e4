"""distilled: the rollout distilled into a candidate scorer by DAgger (ours); it decides without look-ahead.

The built-in ``distilled`` policy (the shipped model in ``baselines/distilled/``: per-candidate features of
the request, a permutation-equivariant network, the best-scored task; no fork) in the submission format of
``leaderboard/README.md``::

    warehouse-marl submit leaderboard/baselines/distilled.py --name distilled --workers 2
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh ``distilled`` dispatcher with the shipped model (``baselines/distilled/``)."""
    if weights_path is not None:
        raise ValueError(f"distilled loads its shipped model itself, got weights_path={weights_path!r}")
    return make_builtin("distilled")
