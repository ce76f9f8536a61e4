"""rollout: Bertsekas' rollout through the simulator (ours): every candidate task tried in a fork, the replication finished under STD, the shortest makespan kept.

The built-in ``rollout`` policy wrapped in the submission format of
``leaderboard/README.md``, scored by the command every user runs::

    warehouse-marl submit leaderboard/baselines/rollout.py --name rollout
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh ``rollout`` dispatcher (it has no weights; ``weights_path`` must be ``None``)."""
    if weights_path is not None:
        raise ValueError(f"rollout takes no weights, got weights_path={weights_path!r}")
    return make_builtin("rollout")
