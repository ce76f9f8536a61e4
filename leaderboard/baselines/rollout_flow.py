"""rollout-flow: Rollout with the sum-of-delivery-times objective (ours), ties broken by makespan.

The built-in ``rollout-flow`` policy wrapped in the submission format of
``leaderboard/README.md``, scored by the command every user runs::

    warehouse-marl submit leaderboard/baselines/rollout_flow.py --name rollout-flow
"""

from warehouse_marl.policies import submission_factory

make_policy = submission_factory("rollout-flow")
