"""plan: The optimal traffic-free plan (ours), solved at the first request and re-solved when traffic makes it drift.

The built-in ``plan`` policy wrapped in the submission format of
``leaderboard/README.md``, scored by the command every user runs::

    warehouse-marl submit leaderboard/baselines/plan.py --name plan
"""

from warehouse_marl.policies import submission_factory

make_policy = submission_factory("plan")
