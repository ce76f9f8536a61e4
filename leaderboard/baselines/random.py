"""A uniformly random dispatcher, as a leaderboard submission.

The built-in ``random`` policy wrapped in the submission format of
``leaderboard/README.md``. It draws from the generator the harness passes to
``reset(rng)`` (the replication's own policy stream), so its entry is
reproducible seed by seed::

    warehouse-marl submit leaderboard/baselines/random.py --name random
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh random dispatcher (it has no weights; ``weights_path`` must be ``None``)."""
    if weights_path is not None:
        raise ValueError(f"random takes no weights, got weights_path={weights_path!r}")
    return make_builtin("random")
