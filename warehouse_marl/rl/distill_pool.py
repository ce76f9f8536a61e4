"""The distillation run's workers: :class:`WorkerPool` (processes, or this one) and the dev-seed scoring on it.

Jobs are plain functions of picklable arguments (:mod:`warehouse_marl.rl.distill_data`), run ten seeds at a
time (:func:`chunks`).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Callable, Sequence

from warehouse_marl.core.scenarios import Scenario
from warehouse_marl.rl.distill_data import evaluate_scorer


class WorkerPool:
    """``map`` over a process pool of ``workers`` (spawned: the workers import no torch state), or in-process.

    Args:
        workers: Processes (1: the jobs run in this process).
    """

    def __init__(self, workers: int):
        self.executor = ProcessPoolExecutor(workers, mp_context=get_context("spawn")) if workers > 1 else None

    def map(self, fn: Callable, jobs: Sequence[tuple], progress=None) -> list:
        """``[fn(*job) for job in jobs]``, in order; ``progress`` (a tqdm bar) counts each job done."""
        if self.executor is None:
            out = []
            for job in jobs:
                out.append(fn(*job))
                if progress is not None:
                    progress.update(1)
            return out
        futures = [self.executor.submit(fn, *job) for job in jobs]
        out = []
        for future in futures:
            out.append(future.result())
            if progress is not None:
                progress.update(1)
        return out

    def close(self) -> None:
        """Shut the processes down (after their jobs)."""
        if self.executor is not None:
            self.executor.shutdown()


def chunks(seeds: Sequence[int], size: int) -> list[list[int]]:
    """``seeds`` in consecutive lists of ``size`` (the last may be shorter)."""
    return [list(seeds[k: k + size]) for k in range(0, len(seeds), size)]


def evaluate_dev(pool: WorkerPool, scenarios: list[Scenario], seeds: dict[str, Sequence[int]],
                 state: dict | None, progress=None, features: Sequence[str] | None = None) -> dict[str, list[dict]]:
    """Per-seed metrics of a scorer (``None``: STD) on the candidate ``features`` (default: all) on each
    scenario's given seeds."""
    jobs, keys = [], []
    for sc in scenarios:
        for chunk in chunks(seeds[sc.id], 10):
            jobs.append((sc, chunk, state, features))
            keys.append(sc.id)
    results = pool.map(evaluate_scorer, jobs, progress)
    out: dict[str, list[dict]] = {sc.id: [] for sc in scenarios}
    for key, part in zip(keys, results):
        out[key].extend(part)
    return out


__all__ = ["WorkerPool", "chunks", "evaluate_dev"]
