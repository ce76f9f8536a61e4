"""Recording a policy file's choices, for :mod:`.replays`: the harness's sandboxed recorder where it exists.

Until :mod:`warehouse_marl.evaluation.replay` is there, the committed (trusted) policy file is imported and run
in-process instead, and its choices replayed in order.
"""

from __future__ import annotations

try:
    from warehouse_marl.evaluation.replay import ReplayPolicy, record_replication
except ImportError:  # the older harness
    from pathlib import Path

    class ReplayPolicy:
        """A policy that returns recorded choices in order."""

        def __init__(self, choices) -> None:
            self.choices = list(choices)
            self.next = 0

        def reset(self, rng) -> None:
            self.next = 0

        def __call__(self, request):
            choice = self.choices[self.next]
            self.next += 1
            return choice

    def record_replication(policy_file, scenario, seed, weights_path=None, **_limits) -> list:
        """The choices the policy file makes on ``seed``, in order (run in this process)."""
        from warehouse_marl.evaluation.policy_file import load_policy_factory

        policy = load_policy_factory(policy_file)(None if weights_path is None else str(Path(weights_path)))
        choices = []

        class _Recorder:
            def reset(self, rng) -> None:
                reset = getattr(policy, "reset", None)
                if callable(reset):
                    reset(rng)

            def __call__(self, request):
                choices.append(policy(request))
                return choices[-1]

        scenario.run(_Recorder(), seed)
        return choices

__all__ = ["ReplayPolicy", "record_replication"]
