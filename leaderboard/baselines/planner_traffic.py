"""The space-time planner with a traffic penalty as a leaderboard submission (no learning).

The built-in ``planner-traffic`` policy: per request, the best conflict-free
path to a pickup in the dispatching-agent env, paying 3 moves per step within
4 ft of another AMR (``warehouse_marl/policies/planner.py``); STD when no such
path exists. It reads only what every submission gets, the ``DispatchRequest``
(the other AMRs' routes included)::

    warehouse-marl submit leaderboard/baselines/planner_traffic.py --name planner-traffic
"""

from warehouse_marl.policies import make_policy as make_builtin


def make_policy(weights_path=None):
    """A fresh ``planner-traffic`` dispatcher."""
    if weights_path is not None:
        raise ValueError(f"planner-traffic takes no weights, got weights_path={weights_path!r}")
    return make_builtin("planner-traffic")
