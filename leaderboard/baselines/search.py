"""search: a plan of the tasks left, improved at every request by simulated annealing over plans followed with traffic in forks (ours).

The built-in ``search`` policy wrapped in the submission format of
``leaderboard/README.md``, scored by the command every user runs::

    warehouse-marl submit leaderboard/baselines/search.py --name search
"""

from warehouse_marl.policies import submission_factory

make_policy = submission_factory("search")
