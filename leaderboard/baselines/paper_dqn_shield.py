"""The paper's DQN behind a one-step conflict shield, as a leaderboard submission (ours).

The built-in ``paper-dqn-shield`` policy: the shipped ``paper-dqn`` models, but
each step of the rollout takes the best action by the DQN's Q-values among
those that do not run into an active AMR next step (STD when the rollout still
fails), in the submission format of ``leaderboard/README.md``::

    warehouse-marl submit leaderboard/baselines/paper_dqn_shield.py --name paper-dqn-shield
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh ``paper-dqn-shield`` dispatcher; it loads the shipped model of each map on first use."""
    if weights_path is not None:
        raise ValueError(f"paper-dqn-shield loads its shipped models itself, got weights_path={weights_path!r}")
    return make_builtin("paper-dqn-shield")
