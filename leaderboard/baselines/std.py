"""STD, the paper's shortest-travel-distance rule, as a leaderboard submission.

The built-in ``std`` policy wrapped in the submission format of
``leaderboard/README.md``, so the baseline is scored by exactly the command
every user runs::

    warehouse-marl submit leaderboard/baselines/std.py --name std
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh STD dispatcher (it has no weights; ``weights_path`` must be ``None``)."""
    if weights_path is not None:
        raise ValueError(f"std takes no weights, got weights_path={weights_path!r}")
    return make_builtin("std")
