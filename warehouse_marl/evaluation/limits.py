"""The clock of a submission's run: what a worker is doing (its phase), each phase's time limit, where in a run.

The harness (:mod:`warehouse_marl.evaluation.harness`) tracks each worker's call by phase: importing the file,
``make_policy``, ``policy.reset``, ``policy(request)``. Setup calls (import, ``make_policy``, which may load
weights) get :attr:`Limits.setup_s`, every other call :attr:`Limits.decision_s`; a rejection names the phase
and where in the run it was (:func:`where`).
"""

from __future__ import annotations

import math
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


__all__ = [
    "PHASE_DECIDE", "PHASE_IDLE", "PHASE_IMPORT", "PHASE_MAKE", "PHASE_RESET", "PHASE_WORDS", "Limits", "where",
]
