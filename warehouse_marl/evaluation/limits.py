"""The clock of a submission's run: what a worker is doing (its phase), each phase's time limit, where in a run.

The harness (:mod:`warehouse_marl.evaluation.harness`) tracks each worker's call by phase: importing the file,
``make_policy``, ``policy.reset``, ``policy(request)``. Setup calls (import, ``make_policy``, which may load
weights) get :attr:`Limits.setup_s`, every other call :attr:`Limits.decision_s`; a rejection names the phase
and where in the run it was (:func:`where`).

The harness also measures what each decision cost, from its own side (:mod:`warehouse_marl.evaluation.compute`):
the worker's CPU time (:func:`process_cpu_ns`) and the round trip's wall time (``time.perf_counter_ns``). On
Linux the worker's CPU clock is read directly, as the process-wide CPU clock of another process
(``clock_gettime`` of ``CPUCLOCK_SCHED`` for the pid: every thread's user and system time, in nanoseconds). Where
that clock cannot be read (not Linux, or the call fails), it falls back to the worker's ``utime + stime`` in
``/proc/PID/stat`` (in clock ticks, typically 10 ms, so a fast policy's median reads as 0 or one tick); where that
fails too, :func:`process_cpu_ns` returns ``None`` and the harness records the decision's wall time as its CPU
time (an upper bound on it, for a single-threaded policy).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass

from warehouse_marl.evaluation.policy_file import FACTORY_NAME

PHASE_IDLE, PHASE_IMPORT, PHASE_MAKE, PHASE_RESET, PHASE_DECIDE = 0, 1, 2, 3, 4
"""What a worker is doing, as the parent tracks it: nothing (or booting), then the call it is in."""
PHASE_WORDS = {
    PHASE_IMPORT: "importing the file",
    PHASE_MAKE: f"{FACTORY_NAME}(weights_path)",
    PHASE_RESET: "policy.reset(rng)",
    PHASE_DECIDE: "policy(request)",
}
"""What each phase's call is, in words, as a rejection names it."""


@dataclass(frozen=True)
class Limits:
    """Time limits of a sandboxed run, in seconds of wall-clock time.

    Attributes:
        decision_s: Per call of ``policy(request)`` (including applying the
            choice) and of ``policy.reset(rng)``.
        setup_s: Per import of the file in a worker, and per call of
            ``make_policy(weights_path)`` (which may load weights).
        total_s: For the whole run, all workers and replications together.
    """

    decision_s: float = 10.0
    setup_s: float = 120.0
    total_s: float = 3600.0

    def __post_init__(self) -> None:
        for name in ("decision_s", "setup_s", "total_s"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"Limits.{name} must be a finite number of seconds > 0, got {value!r}")

    def for_phase(self, phase: int) -> float:
        """The limit of one call in ``phase`` (setup for import and ``make_policy``, else per decision)."""
        return self.setup_s if phase in (PHASE_IMPORT, PHASE_MAKE) else self.decision_s

    def as_dict(self) -> dict[str, float]:
        """The limits as plain numbers, for an entry's JSON."""
        return {"decision_s": float(self.decision_s), "setup_s": float(self.setup_s), "total_s": float(self.total_s)}


def where(scenario_id: str, seed: int, decision: int, t: int, amr: int, phase: int = PHASE_DECIDE) -> str:
    """Where in a run something happened: ``"scenario S2A4-v0, seed 7, decision 3 (t=12, amr_1)"``."""
    head = f"scenario {scenario_id}, seed {seed}"
    if phase == PHASE_DECIDE:
        return f"{head}, decision {decision} (t={t}, amr_{amr})"
    return f"{head}, before decision 1, in {PHASE_WORDS.get(phase, 'setup')}"


_CLOCK_TICK_NS = None  # nanoseconds per clock tick of /proc/PID/stat, read once


def _proc_stat_cpu_ns(pid: int) -> int | None:
    """``utime + stime`` of ``pid`` from ``/proc/PID/stat`` in nanoseconds, ``None`` where it cannot be read."""
    global _CLOCK_TICK_NS
    try:
        with open(f"/proc/{pid}/stat", "rb") as stat:
            fields = stat.read().rsplit(b")", 1)[1].split()  # the name, in parentheses, may hold spaces
        if _CLOCK_TICK_NS is None:
            _CLOCK_TICK_NS = 10**9 // os.sysconf("SC_CLK_TCK")
        return (int(fields[11]) + int(fields[12])) * _CLOCK_TICK_NS  # fields 14 and 15 of the file
    except (OSError, ValueError, IndexError):
        return None


def process_cpu_ns(pid: int) -> int | None:
    """The CPU time (every thread, user and system) process ``pid`` has used, in nanoseconds; ``None`` if unknown.

    Linux's CPU clock of another process first (``CPUCLOCK_SCHED``), else ``/proc/PID/stat`` (the module
    docstring says how the harness uses it).
    """
    if sys.platform.startswith("linux"):
        try:
            return time.clock_gettime_ns(((~pid) << 3) | 2)
        except (OSError, OverflowError, AttributeError):
            pass
    return _proc_stat_cpu_ns(pid)


__all__ = [
    "PHASE_DECIDE", "PHASE_IDLE", "PHASE_IMPORT", "PHASE_MAKE", "PHASE_RESET", "PHASE_WORDS", "Limits",
    "process_cpu_ns", "where",
]
