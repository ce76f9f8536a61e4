"""The policy interface every dispatcher implements.

A policy is any object with ``__call__(request) -> task id | Decision`` and,
optionally, ``reset(rng)``. The simulator calls ``reset`` once at the start of
each replication with a generator made from that replication's policy stream,
so a stochastic policy is reproducible per (scenario, seed) and never touches a
global RNG. Then, each time an AMR is idle and asks for a task, it calls the
policy with a :class:`~warehouse_marl.core.DispatchRequest`: the requesting AMR,
every AMR's position, state and remaining route, and the unassigned tasks. The
policy returns the id of one unassigned task, or a
:class:`~warehouse_marl.core.Decision` with that id and waypoints for the route
to its pickup.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from warehouse_marl.core import Decision, DispatchRequest


@runtime_checkable
class Policy(Protocol):
    """A dispatcher: ``policy(request)`` returns a task id or a ``Decision``."""

    def __call__(self, request: DispatchRequest) -> int | Decision:  # pragma: no cover - protocol
        ...

