"""Replays of a submission's replication: record the choices its policy made under the harness, and play them back.

:func:`record_replication` runs one replication of a policy file under the harness
(:class:`~warehouse_marl.evaluation.harness.PolicyHarness`, with every containment and check of a scored run) and
returns the choices the parent applied, in order, as plain data: an ``int`` task id or a
:class:`~warehouse_marl.core.Decision` whose waypoints are a list of ``(row, col)`` tuples. The choices are
recorded on the parent's side, as applied, never as the worker reports them about itself.

:class:`ReplayPolicy` plays such a list back to an in-process simulation. A replication is a pure function of
(scenario, seed, choices), so::

    choices = record_replication("my_policy.py", scenario, seed)
    metrics = scenario.simulation(seed).run(ReplayPolicy(choices))

gives the sandboxed run's measures, and the simulation can be rendered or stepped frame by frame (what the
leaderboard site's replays are made from) without running the policy's code again.
"""

from __future__ import annotations

from pathlib import Path

from warehouse_marl.core import Decision, DispatchRequest
from warehouse_marl.core.scenarios import Scenario, get_scenario
from warehouse_marl.evaluation.harness import PolicyHarness
from warehouse_marl.evaluation.limits import Limits
from warehouse_marl.evaluation.policy_file import read_policy_files
from warehouse_marl.evaluation.worker import DEFAULT_MEMORY_LIMIT


class ReplayExhausted(RuntimeError):
    """A :class:`ReplayPolicy` was asked for more choices than it holds (another scenario, seed or engine?)."""


class ReplayPolicy:
    """A policy that returns recorded choices in order (:func:`record_replication` makes them).

    It ignores the requests apart from naming them in an error, and has no ``reset``: the choices are the same
    whatever generator a replication would give a policy.

    Args:
        choices: The choices, in order: ``int`` task ids or :class:`~warehouse_marl.core.Decision`\\ s.

    Attributes:
        position: How many choices have been returned so far.
    """

    name = "replay"

    def __init__(self, choices) -> None:
        self.choices = list(choices)
        self.position = 0

    def __call__(self, request: DispatchRequest) -> int | Decision:
        """The next recorded choice.

        Raises:
            ReplayExhausted: Every recorded choice has been returned; the message names the request.
        """
        if self.position >= len(self.choices):
            raise ReplayExhausted(
                f"the replay holds {len(self.choices)} choices and the simulation asked for choice "
                f"{self.position + 1} (t={int(request.time)}, amr_{int(request.amr)}); was it recorded on another "
                "scenario or seed?")
        choice = self.choices[self.position]
        self.position += 1
        return choice


def record_replication(
    policy_file: str | Path,
    scenario: Scenario | str,
    seed: int,
    weights_path: str | Path | None = None,
    limits: Limits = Limits(),
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
) -> list:
    """Run one replication of a submission file under the harness and return the choices applied, in order.

    Args:
        policy_file: The ``.py`` file defining ``make_policy(weights_path)``.
        scenario: The scenario (registered or custom), or a registered scenario's id.
        seed: The replication seed.
        weights_path: A file passed to ``make_policy``, or ``None``.
        limits: Time limits, as for :func:`~warehouse_marl.evaluation.harness.run_policy_file`.
        memory_limit: The worker's address-space limit in bytes, ``None`` for none.

    Returns:
        Per decision, an ``int`` task id or a :class:`~warehouse_marl.core.Decision` (waypoints as a list of
        ``(row, col)`` tuples), as the parent applied them.

    Raises:
        ValueError: A bad policy path.
        SubmissionRejected: The policy failed, as in a scored run.
    """
    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    path, policy_bytes, weights, weights_bytes = read_policy_files(policy_file, weights_path)
    scenario.load_map()  # a missing or changed map is our error, raised here, not the policy's
    harness = PolicyHarness(path.name, policy_bytes, None if weights is None else weights.name, weights_bytes,
                            [scenario], 1, limits, memory_limit, record_choices=True)
    try:
        harness.run([(0, int(seed))], stop_when_done=True)
        return list(harness.choices[0])
    finally:
        harness.close()


__all__ = ["ReplayExhausted", "ReplayPolicy", "record_replication"]
