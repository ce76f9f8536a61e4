"""fcfs: first come, first served: the oldest visible unassigned task (a lifelong baseline).

The built-in ``fcfs`` policy wrapped in the submission format of ``leaderboard/README.md``, scored by the command
every user runs::

    warehouse-marl submit leaderboard/baselines/fcfs.py --name fcfs \\
        --scenario S1A3-P85,S2A4-P70,S2A4-P85,S2A4-P95,S2A8-P85B,S2A8-K12
"""

from warehouse_marl.policies import submission_factory

make_policy = submission_factory("fcfs")
