"""The lifelong measures: throughput, flow time, wait, backlog, utilisation and AMR-steps lost to incidents.

A lifelong replication is measured over the window of boundaries ``warmup .. horizon`` (``W .. H``):

- ``throughput``: deliveries at ``W < t <= H``, per 1,000 steps (``1000 * count / (H - W)``);
- ``flow_mean``, ``flow_p95``: over the tasks that arrived in ``W <= t < H``, the time from arrival to delivery;
  a task still open at the horizon counts with its age there (``H - arrival``, a lower bound on its flow time),
  so a dispatcher gains nothing by leaving tasks behind;
- ``wait_mean``: over the same tasks, the time from arrival to dispatch (censored at ``H`` the same way);
- ``backlog``: tasks revealed by the end and not delivered;
- ``utilisation``: the share of AMR-time in the window spent on a task (from its dispatch to its delivery);
- ``lost_steps``: AMR-steps in the window stopped by breakdowns and delays.

Both engines record the same per-task times (arrival, dispatch, delivery), and these functions make the
measures from them, so the measures are equal wherever the times are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warehouse_marl.core.config import SimConfig

PRIMARY_MEASURES = {"makespan": "lower", "flow_mean": "lower", "throughput": "higher"}
"""A scenario's primary measure and which way is better."""


@dataclass(frozen=True)
class LifelongMeasures:
    """The lifelong measures of one replication (module docstring for the definitions).

    Attributes:
        throughput: Deliveries per 1,000 steps in the window.
        flow_mean: Mean flow time (steps) of the tasks that arrived in the window.
        flow_p95: Their 95th-percentile flow time.
        wait_mean: Their mean wait from arrival to dispatch.
        backlog: Tasks revealed and not delivered at the end.
        utilisation: Share of AMR-time in the window spent on a task.
        lost_steps: AMR-steps in the window lost to breakdowns and delays.
        arrivals: Tasks that arrived in the window.
        deliveries: Deliveries in the window.
    """

    throughput: float
    flow_mean: float
    flow_p95: float
    wait_mean: float
    backlog: int
    utilisation: float
    lost_steps: int
    arrivals: int
    deliveries: int

    def summary(self) -> dict[str, int | float]:
        """The measures as plain numbers."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


def lifelong_measures(config: SimConfig, release: np.ndarray, dispatch: np.ndarray, delivery: np.ndarray,
                      revealed: int, lost_steps: int) -> LifelongMeasures:
    """The measures of a lifelong replication from its per-task times (``-1``: not yet).

    Args:
        config: The replication's config (``horizon`` and ``warmup``).
        release, dispatch, delivery: ``(M,)`` per task: arrival, dispatch and delivery boundary.
        revealed: Tasks revealed by the end (the first ``revealed`` of the arrays).
        lost_steps: AMR-steps in the window lost to incidents.
    """
    lo, hi = config.warmup, config.horizon
    rel, dis, dlv = (np.asarray(a[:revealed], np.int64) for a in (release, dispatch, delivery))
    done = dlv >= 0
    in_window = (rel >= lo) & (rel < hi)
    flow = np.where(done, dlv, hi) - rel
    wait = np.where(dis >= 0, dis, hi) - rel
    delivered = int((done & (dlv > lo) & (dlv <= hi)).sum())
    started = np.where(dis >= 0, dis, hi)
    finished = np.where(done, dlv, hi)
    busy = np.clip(np.minimum(finished, hi) - np.maximum(started, lo), 0, None).sum()
    span = hi - lo
    window_flow = flow[in_window]
    return LifelongMeasures(
        throughput=1000.0 * delivered / span,
        flow_mean=float(window_flow.mean()) if len(window_flow) else float("nan"),
        flow_p95=float(np.percentile(window_flow, 95)) if len(window_flow) else float("nan"),
        wait_mean=float(wait[in_window].mean()) if len(window_flow) else float("nan"),
        backlog=int(revealed - done.sum()),
        utilisation=float(busy / (config.num_amrs * span)),
        lost_steps=int(lost_steps),
        arrivals=int(in_window.sum()),
        deliveries=delivered,
    )


def primary_measure(config: SimConfig) -> str:
    """The measure a scenario with this config is scored by (:data:`PRIMARY_MEASURES`): ``"makespan"`` for a
    batch, ``"flow_mean"`` for Poisson arrivals and traces, ``"throughput"`` for a pool."""
    return {"batch": "makespan", "poisson": "flow_mean", "trace": "flow_mean", "pool": "throughput"}[config.stream.kind]


def measure_of(metrics, name: str) -> float:
    """One measure of a replication's :class:`~warehouse_marl.core.types.Metrics` by name (``"makespan"``,
    ``"mft"``, ``"traffic"``, ``"distance"`` or a :class:`LifelongMeasures` field)."""
    if name in ("makespan", "mft", "traffic", "distance"):
        return float(getattr(metrics, name))
    if metrics.lifelong is None:
        raise ValueError(f"{name!r} is a lifelong measure; this replication is a batch")
    return float(getattr(metrics.lifelong, name))
