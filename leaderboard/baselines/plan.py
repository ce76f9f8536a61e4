"""plan: the optimal traffic-free plan (ours), solved at the first request and re-solved when traffic makes it drift.

The built-in ``plan`` policy (``warehouse_marl/policies/plan.py``) wrapped in the submission format of
``leaderboard/README.md``, with its solver time limit stated here, so the entry's ``policy_sha256`` pins it::

    warehouse-marl submit leaderboard/baselines/plan.py --name plan
"""

from warehouse_marl.policies import PlanDispatch

SOLVER_TIME_LIMIT_S = 8.0
"""Seconds per solve (below the board's 10 s per decision); a solve that runs out uses its best plan, and with no
plan at all the request is answered by STD (counted as a fallback)."""


def make_policy(weights_path=None):
    """A fresh ``plan`` dispatcher (it has no weights; ``weights_path`` must be ``None``)."""
    if weights_path is not None:
        raise ValueError(f"plan takes no weights, got weights_path={weights_path!r}")
    return PlanDispatch(time_limit_s=SOLVER_TIME_LIMIT_S)
