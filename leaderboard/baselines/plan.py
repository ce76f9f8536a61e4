"""plan: The optimal traffic-free plan (ours), solved at the first request and re-solved when traffic makes it drift.

The built-in ``plan`` policy wrapped in the submission format of
``leaderboard/README.md``, scored by the command every user runs::

    warehouse-marl submit leaderboard/baselines/plan.py --name plan
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh ``plan`` dispatcher (it has no weights; ``weights_path`` must be ``None``)."""
    if weights_path is not None:
        raise ValueError(f"plan takes no weights, got weights_path={weights_path!r}")
    return make_builtin("plan")
