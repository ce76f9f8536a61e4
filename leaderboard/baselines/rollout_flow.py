"""rollout-flow: Rollout with the sum-of-delivery-times objective (ours), ties broken by makespan.

The built-in ``rollout-flow`` policy wrapped in the submission format of
``leaderboard/README.md``, scored by the command every user runs::

    warehouse-marl submit leaderboard/baselines/rollout_flow.py --name rollout-flow
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh ``rollout-flow`` dispatcher (it has no weights; ``weights_path`` must be ``None``)."""
    if weights_path is not None:
        raise ValueError(f"rollout-flow takes no weights, got weights_path={weights_path!r}")
    return make_builtin("rollout-flow")
