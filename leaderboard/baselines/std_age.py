"""std-age: STD with an age cap (ours): a task that has waited longer than the cap goes first, else STD's nearest
pickup (a lifelong baseline; the cap, 500 steps, was chosen on training seeds).

The built-in ``std-age`` policy wrapped in the submission format of ``leaderboard/README.md``, scored by the command
every user runs::

    warehouse-marl submit leaderboard/baselines/std_age.py --name std-age \\
        --scenario S1A3-P85,S2A4-P70,S2A4-P85,S2A4-P95,S2A8-P85B,S2A8-K12
"""

from warehouse_marl.policies import submission_factory

make_policy = submission_factory("std-age")
