"""The process's count of simulator forks: how much look-ahead a policy used.

The evaluation harness reads :func:`fork_count` around every ``policy(request)`` call.
"""

from __future__ import annotations

_forks_made = 0  # this process's forks, for the harness's look-ahead count (fork_count)


def fork_count() -> int:
    """Forks (``Simulation.fork`` and ``DispatchRequest.fork``) made in this process so far.

    The evaluation harness reads it around each ``policy(request)`` call to
    record how much look-ahead a policy uses (``lookahead``: forks per decision).
    """
    return _forks_made


def count_fork(forks: int = 1) -> None:
    """Count ``forks`` forks in :func:`fork_count`: for look-ahead that copies a simulation's state by other
    means (:class:`~warehouse_marl.core.compiled.StdContinuations`, the plans of
    :class:`~warehouse_marl.core.plan_search.PlanSearch`)."""
    global _forks_made
    _forks_made += forks

