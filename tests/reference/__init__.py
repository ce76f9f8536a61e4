"""Naive reference implementations, written plainly from the documented rules, for checking the fast code.

Each module re-implements one piece of the package with plain loops and no
shared logic, so a test can assert that the fast version agrees with it:

* :mod:`tests.reference.sim`: the simulator (a sub-step loop, fresh BFS routes) and STD.
* :mod:`tests.reference.bfs`: breadth-first distances on a map.
* :mod:`tests.reference.dispatch`: the paper's dispatching-agent env (``DispatchEnv``).
* :mod:`tests.reference.aec_observations`: the AEC env's feature vector and image, entry by entry.
* :mod:`tests.reference.mission`: the traffic-free mission's optimum by brute force.
"""
