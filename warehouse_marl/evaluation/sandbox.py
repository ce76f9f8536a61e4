"""Run a user's policy file in separate processes, with time limits.

A submission is a Python file that defines ``make_policy(weights_path)``
(``leaderboard/README.md`` documents the contract). :func:`run_policy_file`
imports it in worker processes started with the ``spawn`` method (a clean
interpreter: nothing of the parent's state leaks in), hands each worker one
replication at a time over a pipe, and collects the paper's measures.

The parent enforces the limits. Each worker writes what it is doing into a
small shared array (phase, start time, decision number, time step, AMR)
before every call into the user's code; the parent polls that array and kills
a worker whose call has run past its limit. So a policy that loops forever in
Python, sleeps, or blocks in C code is stopped all the same, and the message
names the scenario, seed and decision. A policy that raises, returns
something that is not an unassigned task id or a
:class:`~warehouse_marl.core.Decision` with valid waypoints
(:class:`~warehouse_marl.core.InvalidDecision`), or kills its own process is
rejected the same way: :class:`SubmissionRejected`, with one line that says
where and what.

This is isolation against mistakes, not a security sandbox: the file is
ordinary Python run with the user's permissions.

Results do not depend on the number of workers: every replication gets a
fresh policy from ``make_policy`` and a generator from the replication's own
policy stream, exactly as :meth:`warehouse_marl.core.Simulation.run` does, so a
replication is a pure function of (policy file, scenario, seed).

The harness also counts the policy's look-ahead: the simulator forks
(:func:`warehouse_marl.core.fork_count`, read just before and after each
``policy(request)`` call in the worker) and the decisions of every replication,
as ``warehouse-marl evaluate`` does (:class:`warehouse_marl.evaluation.runner.CountedPolicy`).
"""

from __future__ import annotations

import importlib.util
import inspect
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from warehouse_marl.core import InvalidDecision, fork_count
from warehouse_marl.scenarios import Scenario

FACTORY_NAME = "make_policy"
"""The function a submission file must define: ``make_policy(weights_path) -> policy``."""

MODULE_NAME = "warehouse_marl_submission"
"""The module name a submission file is imported under in a worker."""

# What a worker is doing, as written into its shared marker (slot 0).
PHASE_IDLE, PHASE_IMPORT, PHASE_MAKE, PHASE_RESET, PHASE_DECIDE = 0, 1, 2, 3, 4
_PHASE_WORDS = {
    PHASE_IMPORT: "importing the file",
    PHASE_MAKE: f"{FACTORY_NAME}(weights_path)",
    PHASE_RESET: "policy.reset(rng)",
    PHASE_DECIDE: "policy(request)",
}
# Marker slots: phase, start (time.monotonic(), system-wide on Linux, macOS and Windows), decision, t, amr.
_M_PHASE, _M_START, _M_DECISION, _M_TIME, _M_AMR = range(5)
_MARKER_SIZE = 5

_POLL_S = 0.02  # how often the parent checks the limits while it waits for results
_REPR_LIMIT = 160
_MESSAGE_LIMIT = 400


class SubmissionRejected(Exception):
    """The policy failed: it did not import, raised, hung, or returned an invalid choice.

    The message is one line naming the scenario, seed and decision (where
    there is one) and what the policy did or returned.
    """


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


@dataclass(frozen=True)
class SandboxResult:
    """What :func:`run_policy_file` measured.

    Attributes:
        per_replication: Per scenario (in the given order), the replications in
            seed order: ``{"seed", "traffic", "distance", "makespan", "mft",
            "forks", "decisions"}``, as :func:`warehouse_marl.evaluation.run_replication`
            gives them (``forks``: simulator forks made inside the policy's calls).
        truncated: Per scenario, how many replications hit ``max_steps``.
        wall_time_s: Wall-clock seconds of the whole run (workers' start included).
    """

    per_replication: list[list[dict]]
    truncated: list[int]
    wall_time_s: float


# --------------------------------------------------------------------------- messages
def short_repr(value, limit: int = _REPR_LIMIT) -> str:
    """``repr(value)`` cut to ``limit`` characters, with its type; never raises."""
    try:
        text = repr(value)
    except BaseException as exc:  # a user object whose __repr__ fails
        text = f"<{type(value).__name__} object; its repr raised {type(exc).__name__}>"
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return f"{text} ({type(value).__name__})"


def _cut(text: str, limit: int = _MESSAGE_LIMIT) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def describe_exception(exc: BaseException, policy_file: str | None = None) -> str:
    """``"ZeroDivisionError: division by zero (at my_policy.py:12, in __call__)"``.

    The location is the innermost traceback frame in ``policy_file`` if there
    is one, else the innermost frame.
    """
    try:
        message = str(exc)
    except BaseException:
        message = "<the exception's str raised>"
    text = f"{type(exc).__name__}: {message}" if message else type(exc).__name__
    if isinstance(exc, SyntaxError):  # its message already says file and line
        return _cut(text)
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if not f.filename.startswith("<frozen")]
    if policy_file is not None:
        own = [f for f in frames if Path(f.filename).resolve() == Path(policy_file).resolve()]
        frames = own or frames
    if frames:
        frame = frames[-1]
        text += f" (at {Path(frame.filename).name}:{frame.lineno}, in {frame.name})"
    return _cut(text)


def where(scenario_id: str, seed: int, decision: int, t: int, amr: int, phase: int = PHASE_DECIDE) -> str:
    """Where in a run something happened: ``"scenario S2A4-v0, seed 7, decision 3 (t=12, amr_1)"``."""
    head = f"scenario {scenario_id}, seed {seed}"
    if phase == PHASE_DECIDE:
        return f"{head}, decision {decision} (t={t}, amr_{amr})"
    return f"{head}, before decision 1, in {_PHASE_WORDS.get(phase, 'setup')}"


# --------------------------------------------------------------------------- loading a file
def check_policy_path(policy_file: str | Path) -> Path:
    """The policy file as an absolute path, checked to be an existing ``.py`` file.

    Raises:
        ValueError: Missing, not a file, or not ending in ``.py``; the message names the path.
    """
    path = Path(policy_file).expanduser()
    if not path.exists():
        raise ValueError(f"policy file {str(policy_file)!r} does not exist")
    if not path.is_file():
        raise ValueError(f"policy file {str(policy_file)!r} is not a file")
    if path.suffix != ".py":
        raise ValueError(f"policy file {str(policy_file)!r} must be a Python file ending in .py")
    return path.resolve()


def load_policy_factory(policy_file: str | Path) -> Callable:
    """Import a submission file and return its ``make_policy`` function.

    The file is imported by path, as module :data:`MODULE_NAME`; its folder is
    not put on ``sys.path``.

    Raises:
        SubmissionRejected: The file does not import, defines no callable
            ``make_policy``, or that function cannot be called with one argument.
    """
    path = check_policy_path(policy_file)
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    if spec is None or spec.loader is None:  # pragma: no cover - a .py path always has a loader
        raise SubmissionRejected(f"{path.name}: cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[MODULE_NAME] = module  # so dataclasses, pickling and typing inside the file work
    try:
        spec.loader.exec_module(module)
    except BaseException as exc:  # SyntaxError, ImportError, anything the module body raises, even SystemExit
        raise SubmissionRejected(
            f"{path.name}: could not be imported (before any replication): {describe_exception(exc, str(path))}"
        ) from None
    factory = getattr(module, FACTORY_NAME, None)
    if factory is None:
        raise SubmissionRejected(
            f"{path.name}: defines no {FACTORY_NAME}(weights_path) function (see leaderboard/README.md)"
        )
    if not callable(factory):
        raise SubmissionRejected(f"{path.name}: {FACTORY_NAME} is {short_repr(factory)}, not a function")
    try:
        inspect.signature(factory).bind(None)
    except TypeError:
        raise SubmissionRejected(
            f"{path.name}: {FACTORY_NAME} must accept one argument, weights_path (str or None); "
            f"its signature is {FACTORY_NAME}{inspect.signature(factory)}"
        ) from None
    except ValueError:  # no signature (a builtin): let the call decide
        pass
    return factory


# --------------------------------------------------------------------------- one replication
class _Marker:
    """The worker's side of the shared marker array."""

    def __init__(self, array) -> None:
        self.array = array

    def enter(self, phase: int, decision: int = 0, t: int = -1, amr: int = -1) -> None:
        a = self.array
        a[_M_DECISION], a[_M_TIME], a[_M_AMR] = decision, t, amr
        a[_M_START] = time.monotonic()
        a[_M_PHASE] = phase  # last: the parent reads the phase first

    def leave(self) -> None:
        self.array[_M_PHASE] = PHASE_IDLE


def run_replication(
    factory: Callable,
    weights_path: str | None,
    scenario: Scenario,
    seed: int,
    policy_file: str | None = None,
    marker: _Marker | None = None,
) -> tuple[dict, bool]:
    """One replication of a submission's policy, checked decision by decision.

    Does what :meth:`~warehouse_marl.core.Simulation.run` does (a fresh
    policy, ``reset`` with the replication's policy stream, then every
    request), so the numbers are identical to it, but it numbers the decisions,
    counts the simulator forks made inside each ``policy(request)`` call, and
    turns every failure of the user's code into :class:`SubmissionRejected`.

    Args:
        factory: The file's ``make_policy``.
        weights_path: Passed to ``make_policy``.
        scenario: The scenario.
        seed: The replication seed.
        policy_file: The file, to locate exceptions in it.
        marker: Where to record each call into the user's code (in a worker).

    Returns:
        ``({"seed", "traffic", "distance", "makespan", "mft", "forks", "decisions"}, truncated)``.

    Raises:
        SubmissionRejected: The policy raised or returned an invalid choice.
    """
    mark = marker if marker is not None else _Marker([0.0] * _MARKER_SIZE)
    sim = scenario.simulation(seed)
    name = Path(policy_file).name if policy_file else "policy"

    def fail(phase: int, what: str, decision: int = 0, t: int = -1, amr: int = -1) -> SubmissionRejected:
        return SubmissionRejected(f"{name}: {where(scenario.id, seed, decision, t, amr, phase)}: {what}")

    mark.enter(PHASE_MAKE)
    try:
        policy = factory(weights_path)
    except BaseException as exc:
        raise fail(PHASE_MAKE, f"{FACTORY_NAME}({weights_path!r}) raised {describe_exception(exc, policy_file)}")
    if not callable(policy):
        raise fail(
            PHASE_MAKE,
            f"{FACTORY_NAME}({weights_path!r}) returned {short_repr(policy)}, which is not callable "
            "(a policy is called as policy(request))",
        )
    try:
        reset = getattr(policy, "reset", None)
    except BaseException as exc:
        raise fail(PHASE_MAKE, f"reading policy.reset raised {describe_exception(exc, policy_file)}")
    if callable(reset):
        mark.enter(PHASE_RESET)
        try:
            reset(np.random.default_rng(sim.policy_seed))
        except BaseException as exc:
            raise fail(PHASE_RESET, f"policy.reset(rng) raised {describe_exception(exc, policy_file)}")
    decision = forks = 0
    while sim.request is not None:
        decision += 1
        request = sim.request
        t, amr = int(request.time), int(request.amr)
        mark.enter(PHASE_DECIDE, decision, t, amr)
        before = fork_count()
        try:
            choice = policy(request)
        except BaseException as exc:
            raise fail(PHASE_DECIDE, f"the policy raised {describe_exception(exc, policy_file)}", decision, t, amr)
        forks += fork_count() - before
        try:
            sim.dispatch(choice)
        except InvalidDecision as exc:
            raise fail(
                PHASE_DECIDE,
                f"the policy returned {short_repr(choice)}, which is not a valid choice: {_cut(exc)}",
                decision, t, amr,
            )
        except BaseException as exc:
            # The choice's own code raised while it was applied (a task id whose __index__ raises, waypoints
            # whose iteration raises), even KeyboardInterrupt or SystemExit: that is the policy's failure too.
            # Workers ignore SIGINT (the parent stops them on Ctrl-C), so there it is never a real interrupt.
            raise fail(
                PHASE_DECIDE,
                f"the policy returned {short_repr(choice)}, which could not be applied: "
                f"{describe_exception(exc, policy_file)}",
                decision, t, amr,
            )
    mark.leave()
    metrics = sim.metrics()
    return {"seed": int(seed), **metrics.summary(), "forks": forks, "decisions": decision}, bool(metrics.truncated)


# --------------------------------------------------------------------------- the worker process
def _exit_with_parent() -> None:
    """End this worker as soon as its parent is gone (even killed with SIGKILL), not leave it running a policy.

    A daemon thread waits on the parent's sentinel. Python switches threads
    every few milliseconds, so this works while the policy loops in Python code.
    """
    parent = multiprocessing.parent_process()
    if parent is None:  # pragma: no cover - always set in a spawned worker
        return

    def watch() -> None:
        wait([parent.sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _worker_main(conn, marker_array, policy_file: str, weights_path: str | None, scenarios: list[Scenario]) -> None:
    """A worker: import the file, then run the replications the parent sends until ``None``.

    Messages to the parent: ``("ready",)``, ``("result", job, row, truncated)``,
    ``("rejected", job, message)``. Ctrl-C is left to the parent, which stops
    the workers; the policy's prints go to stderr, keeping stdout for the CLI.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.stdout = sys.stderr
    _exit_with_parent()
    marker = _Marker(marker_array)
    marker.enter(PHASE_IMPORT)
    try:
        factory = load_policy_factory(policy_file)
    except SubmissionRejected as exc:
        conn.send(("rejected", None, str(exc)))
        return
    marker.leave()
    for scenario in scenarios:  # our own setup (route tables), outside the policy's limits
        scenario.load_map()
    conn.send(("ready",))
    while True:
        job = conn.recv()
        if job is None:
            return
        job_id, k, seed = job
        try:
            row, truncated = run_replication(factory, weights_path, scenarios[k], seed, policy_file, marker)
        except SubmissionRejected as exc:
            conn.send(("rejected", job_id, str(exc)))
            return
        conn.send(("result", job_id, row, truncated))


@dataclass
class _Worker:
    """The parent's handle on one worker."""

    process: multiprocessing.process.BaseProcess
    conn: object
    marker: object
    job: tuple[int, int, int] | None = None  # (job id, scenario index, seed) being run
    finished: bool = False  # sent the stop message


def run_policy_file(
    policy_file: str | Path,
    scenarios: Sequence[Scenario],
    seeds: Sequence[Sequence[int]],
    weights_path: str | Path | None = None,
    workers: int = 1,
    limits: Limits = Limits(),
    progress: bool = True,
    label: str = "replications",
) -> SandboxResult:
    """Run a submission file's policy on each scenario's seeds, in ``workers`` processes.

    Args:
        policy_file: The ``.py`` file defining ``make_policy(weights_path)``.
        scenarios: The scenarios (registered or custom).
        seeds: Per scenario, the seeds to run, in order.
        weights_path: Passed to ``make_policy`` as an absolute path string, or ``None``.
        workers: Worker processes, ``>= 1`` (at most one per replication is started).
        limits: Time limits, enforced here by killing the worker.
        progress: Show a tqdm progress bar on stderr.
        label: The progress bar's description.

    Returns:
        The measures per replication, in seed order, whatever ``workers`` is.

    Raises:
        ValueError: Bad arguments (missing file, ``workers < 1``, unequal lengths).
        SubmissionRejected: The policy failed; every worker has been stopped.
    """
    path = check_policy_path(policy_file)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if len(seeds) != len(scenarios) or not scenarios or not all(len(s) for s in seeds):
        raise ValueError(f"need one non-empty seed list per scenario, got {len(seeds)} for {len(scenarios)} scenarios")
    weights = None if weights_path is None else str(Path(weights_path).resolve())
    scenarios = list(scenarios)
    for scenario in scenarios:
        scenario.load_map()  # a missing or changed map is our error, raised here (MapError), not the policy's
    jobs = [(k, int(seed)) for k, scenario_seeds in enumerate(seeds) for seed in scenario_seeds]
    rows: list = [None] * len(jobs)
    flags: list = [False] * len(jobs)
    queue = deque(range(len(jobs)))
    ctx = multiprocessing.get_context("spawn")
    pool: list[_Worker] = []
    start = time.monotonic()

    def job_where(worker: _Worker) -> str:
        m = worker.marker
        phase = int(m[_M_PHASE])
        if worker.job is None:
            return "while importing the file (before any replication)" if phase == PHASE_IMPORT else "while starting"
        _, k, seed = worker.job
        return where(scenarios[k].id, seed, int(m[_M_DECISION]), int(m[_M_TIME]), int(m[_M_AMR]),
                     phase or PHASE_DECIDE)

    def give_job(worker: _Worker) -> None:
        if queue:
            job_id = queue.popleft()
            worker.job = (job_id, *jobs[job_id])
            message = worker.job
        else:
            worker.job, worker.finished, message = None, True, None
        try:
            worker.conn.send(message)
        except OSError:  # the worker died just now: its pipe reports EOF at the next wait, with the details
            worker.finished = False

    from tqdm import tqdm

    try:
        for _ in range(min(workers, len(jobs))):
            parent_conn, child_conn = ctx.Pipe()
            marker = ctx.RawArray("d", _MARKER_SIZE)
            process = ctx.Process(
                target=_worker_main, args=(child_conn, marker, str(path), weights, scenarios), daemon=True
            )
            process.start()
            child_conn.close()  # so the parent sees EOF when the worker dies
            pool.append(_Worker(process, parent_conn, marker))
        with tqdm(total=len(jobs), desc=label, unit="rep", file=sys.stderr, disable=not progress,
                  dynamic_ncols=True) as bar:
            done = 0
            while done < len(jobs):
                active = [w for w in pool if not w.finished]
                for conn in wait([w.conn for w in active], timeout=_POLL_S):
                    worker = next(w for w in active if w.conn is conn)
                    try:
                        message = conn.recv()
                    except (EOFError, OSError):
                        worker.process.join(5)
                        raise SubmissionRejected(
                            f"{path.name}: {job_where(worker)}: the worker process died "
                            f"(exit code {worker.process.exitcode}); did the policy exit or crash the interpreter?"
                        ) from None
                    if message[0] == "rejected":
                        raise SubmissionRejected(message[2])
                    if message[0] == "result":
                        job_id, row, truncated = message[1:]
                        rows[job_id], flags[job_id] = row, truncated
                        done += 1
                        bar.update(1)
                    give_job(worker)
                now = time.monotonic()
                for worker in pool:
                    # The worker writes a call's start time before its phase, and the phase is read first here:
                    # a call that has just begun shows its new start, so it is never charged for the last one.
                    phase = int(worker.marker[_M_PHASE])
                    started = worker.marker[_M_START]
                    if phase and now - started > limits.for_phase(phase):
                        worker.process.kill()
                        raise SubmissionRejected(
                            f"{path.name}: {job_where(worker)}: {_PHASE_WORDS[phase]} ran past its time limit of "
                            f"{limits.for_phase(phase):g} s; the worker was stopped"
                        )
                if now - start > limits.total_s:
                    raise SubmissionRejected(
                        f"{path.name}: the run passed its total time limit of {limits.total_s:g} s after "
                        f"{done} of {len(jobs)} replications; stopped"
                    )
    finally:
        for worker in pool:
            if worker.process.is_alive():
                if worker.finished and worker.job is None:
                    worker.process.join(2)
                if worker.process.is_alive():
                    worker.process.kill()
            worker.process.join(5)
            worker.conn.close()
    result_rows, truncated, i = [], [], 0
    for scenario_seeds in seeds:
        n = len(scenario_seeds)
        result_rows.append(rows[i : i + n])
        truncated.append(sum(flags[i : i + n]))
        i += n
    return SandboxResult(result_rows, truncated, time.monotonic() - start)


__all__ = [
    "FACTORY_NAME", "Limits", "SandboxResult", "SubmissionRejected", "check_policy_path", "describe_exception",
    "load_policy_factory", "run_policy_file", "run_replication", "short_repr", "where",
]
