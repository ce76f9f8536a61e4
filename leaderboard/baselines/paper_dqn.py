"""The paper's DQN as a leaderboard submission: the shipped models in ``baselines/paper_dqn/``.

The built-in ``paper-dqn`` policy (a greedy DQN rollout in the dispatching-agent
env per request, STD when the rollout fails) in the submission format of
``leaderboard/README.md``::

    warehouse-marl submit leaderboard/baselines/paper_dqn.py --name paper-dqn
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh ``paper-dqn`` dispatcher; it loads the shipped model of each map on first use."""
    if weights_path is not None:
        raise ValueError(f"paper-dqn loads its shipped models itself, got weights_path={weights_path!r}")
    return make_builtin("paper-dqn")
