"""rollout: Bertsekas' rollout through the simulator (ours): every candidate task tried in a fork, the replication finished under STD, the shortest makespan kept.

The built-in ``rollout`` policy wrapped in the submission format of
``leaderboard/README.md``, scored by the command every user runs::

    warehouse-marl submit leaderboard/baselines/rollout.py --name rollout
"""

from warehouse_marl.policies import submission_factory

make_policy = submission_factory("rollout")
