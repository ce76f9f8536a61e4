"""One interface to a running replication, two engines behind it.

A :class:`Replication` is what the environments and the evaluation read and drive: the pending request, the
choice applied to it, the metrics at the end. Two engines implement it with identical results, event for event:

* the compiled engine, :class:`~warehouse_marl.core.compiled.CompiledRun` (numba): the default wherever numba
  is installed and the map is supported (a dense route table over one connected floor);
* the Python reference, :class:`~warehouse_marl.core.sim.Simulation`: with ``WAREHOUSE_MARL_JIT=0``, or where
  the compiled engine cannot take the map (it then says so once per map, and runs on).

:func:`open_replication` picks the engine; :func:`run_policy` (and so :meth:`Scenario.run
<warehouse_marl.core.scenarios.Scenario.run>`, ``evaluate`` and ``submit``) drives any Python policy through it;
:meth:`Simulation.run` is the Python engine's own loop.
"""

from __future__ import annotations

import warnings
from typing import Protocol, runtime_checkable

import numpy as np

from warehouse_marl.core.compiled import CompiledRun
from warehouse_marl.core.config import SimConfig
from warehouse_marl.core.grid import WarehouseMap
from warehouse_marl.core.kernel import JIT_VARIABLE, jit_enabled
from warehouse_marl.core.request import DispatchRequest
from warehouse_marl.core.routing import RouteTable
from warehouse_marl.core.sim import Simulation
from warehouse_marl.core.types import Decision, Metrics, TaskSet

_NOTICED: set[str] = set()  # maps (sha256) already announced as running on the Python engine


@runtime_checkable
class Replication(Protocol):
    """A replication in progress, advanced from dispatch request to dispatch request.

    Attributes:
        map, config, route_table, tasks, seed, policy_seed: What the replication is (read-only).
        assigned: ``(num_tasks,)`` the AMR each task went to, -1 if unassigned.
        delivery_time: ``(num_tasks,)`` each task's delivery time, -1 before.
    """

    map: WarehouseMap
    config: SimConfig
    route_table: RouteTable
    tasks: TaskSet
    seed: int
    policy_seed: np.random.SeedSequence
    assigned: np.ndarray
    delivery_time: np.ndarray

    @property
    def time(self) -> int:
        """The current boundary time."""

    @property
    def done(self) -> bool:
        """Whether the replication ended (every task delivered, or truncated)."""

    @property
    def truncated(self) -> bool:
        """Whether it ended at the ``max_steps`` cap."""

    @property
    def num_delivered(self) -> int:
        """Tasks delivered so far."""

    @property
    def queue(self) -> tuple[int, ...]:
        """The AMRs asking now, in the order they are served."""

    @property
    def requesting_amr(self) -> int | None:
        """The AMR of the pending request (without building the request), or ``None``."""

    @property
    def request(self) -> DispatchRequest | None:
        """The pending request, or ``None`` once the replication ended."""

    @property
    def cells(self) -> np.ndarray:
        """``(num_amrs,) int64`` every AMR's flat cell now."""

    def remaining_route(self, amr: int) -> np.ndarray:
        """Flat cells of an AMR's route still ahead of it."""

    def std_choice(self) -> int:
        """STD's task for the pending request, without building the request."""

    def dispatch(self, decision: int | Decision) -> object:
        """Apply a choice (a task id or a :class:`Decision`) to the pending request and run to the next one."""

    def metrics(self) -> Metrics:
        """The replication's metrics (final once :attr:`done`)."""

    def simulation(self) -> Simulation:
        """The replication now as a :class:`Simulation` (for rendering and the full state)."""


def open_replication(sim: Simulation) -> Replication:
    """The engine that runs ``sim`` from its pending request on: the compiled one where it can, else ``sim`` itself.

    ``sim`` must not be dispatched on directly afterwards: drive the returned replication. Where the compiled
    engine is on but cannot take the map, a ``UserWarning`` says why, once per map and process, and the Python
    engine runs (the same results, slower).
    """
    if sim.requesting_amr is None:
        return sim
    run = CompiledRun.of(sim)
    if run is not None:
        return run
    if jit_enabled() and sim.map.sha256 not in _NOTICED:  # WAREHOUSE_MARL_JIT=0 chose the Python engine
        reason = CompiledRun.unsupported(sim)
        _NOTICED.add(sim.map.sha256)
        warnings.warn(f"warehouse_marl: map {sim.map.name!r} runs on the Python engine ({reason}); the results are "
                      f"the same, only slower ({JIT_VARIABLE}=0 chooses it without this notice)", UserWarning,
                      stacklevel=2)
    return sim


def run_policy(sim: Simulation, policy) -> Metrics:
    """Dispatch every request of ``sim`` with ``policy`` to the end, on the engine :func:`open_replication`
    picks; the metrics (the same on either engine, tested).

    As :meth:`Simulation.run`: ``policy.reset(rng)``, if the policy has it, is called first with a generator
    from the replication's policy stream. ``sim`` is where the replication starts, not a handle on it: drive
    the replication that :func:`open_replication` returns for its state along the way or at the end.
    """
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset(np.random.default_rng(sim.policy_seed))
    if sim.requesting_amr is None:
        sim.advance()  # resumes a simulation paused with ``until``
    replication = open_replication(sim)
    while replication.requesting_amr is not None:
        replication.dispatch(policy(replication.request))
    return replication.metrics()


__all__ = ["Replication", "open_replication", "run_policy"]
