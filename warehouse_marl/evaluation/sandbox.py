"""Run a user's policy file in a separate, contained process, with time and memory limits.

A submission is a Python file that defines ``make_policy(weights_path)``
(``leaderboard/README.md`` documents the contract). :func:`run_policy_file`
splits the roles:

- The **parent** (this process) runs every replication's
  :class:`~warehouse_marl.core.Simulation`, computes the measures and holds the
  clock. For each dispatch request it sends the request to a worker and
  applies the choice that comes back with ``sim.dispatch``, which validates it.
- A **worker** (a process started with ``spawn``) imports the file and holds
  only the policy. It receives each :class:`~warehouse_marl.core.DispatchRequest`
  over a pipe, with the map and route table sent by reference (their sha256,
  resolved from the worker's own copies) and every array made read-only, and
  returns the choice as plain data, with the simulator forks the policy made
  (its look-ahead, information and not a measure).

So nothing a policy does in its own process (patching ``Simulation.metrics``,
this module, or ``time.monotonic``) changes a measure or a time limit: the
parent's clock times each call and kills a worker whose call runs past its
limit. The parent reads the worker's messages with an unpickler that accepts no
class at all.

A worker is contained (:func:`_contain`): its own session and process group,
killed as a group at the end and on every rejection (no child it spawned
survives); an address-space limit (``RLIMIT_AS``, :data:`DEFAULT_MEMORY_LIMIT`);
its stdout and stderr, at the file-descriptor level, to a log file in a scratch
folder; a fresh empty working directory. The file and the weights are hashed
before the run, and each worker runs its own copy of those exact bytes.

A policy that raises, runs out of memory, returns something that is not an
unassigned task id or a :class:`~warehouse_marl.core.Decision` with valid
waypoints (:class:`~warehouse_marl.core.InvalidDecision`), or kills its own
process is rejected: :class:`SubmissionRejected`, with one line that says
where and what.

This is isolation, not a security sandbox: the worker runs with the user's
permissions and can still read and write any file they can (the board itself,
by its absolute path), use the network, or start a process in a new session.
The guarantee is about the measures, the clock and the terminal.

Results do not depend on the number of workers: every replication gets a
fresh policy from ``make_policy`` and a generator from the replication's own
policy stream, exactly as :meth:`warehouse_marl.core.Simulation.run` does, so a
replication is a pure function of (policy file, scenario, seed).
"""

from __future__ import annotations

import copyreg
import hashlib
import importlib.util
import inspect
import io
import math
import multiprocessing
import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from warehouse_marl.core import Decision, InvalidDecision, Simulation, WarehouseMap, fork_count, route_table
from warehouse_marl.core.routing import RouteTable
from warehouse_marl.core.scenarios import Scenario

FACTORY_NAME = "make_policy"
"""The function a submission file must define: ``make_policy(weights_path) -> policy``."""

MODULE_NAME = "warehouse_marl_submission"
"""The module name a submission file is imported under in a worker."""

# What a worker is doing, as the parent tracks it.
PHASE_IDLE, PHASE_IMPORT, PHASE_MAKE, PHASE_RESET, PHASE_DECIDE = 0, 1, 2, 3, 4
_PHASE_WORDS = {
    PHASE_IMPORT: "importing the file",
    PHASE_MAKE: f"{FACTORY_NAME}(weights_path)",
    PHASE_RESET: "policy.reset(rng)",
    PHASE_DECIDE: "policy(request)",
}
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
        policy_sha256: The sha256 of the policy file's bytes as read before the run (the bytes that ran).
        weights_sha256: The same of the weights file, ``None`` without one.
        workers: The worker processes that held the policy (on Ray, the policy hosts); ``None`` if not told.
    """

    per_replication: list[list[dict]]
    truncated: list[int]
    wall_time_s: float
    policy_sha256: str = ""
    weights_sha256: str | None = None
    workers: int | None = None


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


# --------------------------------------------------------------------------- one replication, in process
def run_replication(
    factory: Callable,
    weights_path: str | None,
    scenario: Scenario,
    seed: int,
    policy_file: str | None = None,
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

    Returns:
        ``({"seed", "traffic", "distance", "makespan", "mft", "forks", "decisions"}, truncated)``.

    Raises:
        SubmissionRejected: The policy raised or returned an invalid choice.
    """
    sim = scenario.simulation(seed)
    name = Path(policy_file).name if policy_file else "policy"

    def fail(phase: int, what: str, decision: int = 0, t: int = -1, amr: int = -1) -> SubmissionRejected:
        return SubmissionRejected(f"{name}: {where(scenario.id, seed, decision, t, amr, phase)}: {what}")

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
        try:
            reset(np.random.default_rng(sim.policy_seed))
        except BaseException as exc:
            raise fail(PHASE_RESET, f"policy.reset(rng) raised {describe_exception(exc, policy_file)}")
    decision = forks = 0
    while sim.request is not None:
        decision += 1
        request = sim.request
        t, amr = int(request.time), int(request.amr)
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
    metrics = sim.metrics()
    return {"seed": int(seed), **metrics.summary(), "forks": forks, "decisions": decision}, bool(metrics.truncated)


# --------------------------------------------------------------------------- the wire between parent and worker
DEFAULT_MEMORY_LIMIT = 4 * 1024**3
"""The worker's default address-space limit (``RLIMIT_AS``) in bytes: 4 GiB."""


_REGISTRY: dict[tuple[str, str], object] = {}  # in a worker: ("map" | "routes", sha256) -> its map or route table


def _from_registry(kind: str, sha256: str):
    """Resolve a map or route table sent by reference (:func:`_dumps_request`) from this process's registry."""
    try:
        return _REGISTRY[(kind, sha256)]
    except KeyError:
        raise pickle.UnpicklingError(f"no {kind} of sha256 {sha256} in this worker") from None


def _register(wmap: WarehouseMap) -> None:
    """Put a map and its route table (:func:`warehouse_marl.core.route_table`) in this process's registry."""
    _REGISTRY[("map", wmap.sha256)] = wmap
    _REGISTRY[("routes", wmap.sha256)] = route_table(wmap)


def _read_only_array(data: bytes, dtype: str, shape: tuple[int, ...]) -> np.ndarray:
    """An array over ``data`` (immutable ``bytes``): read-only from birth."""
    return np.frombuffer(data, dtype=dtype).reshape(shape)


def _reduce_array(array: np.ndarray):
    if array.dtype.hasobject:
        return array.__reduce_ex__(pickle.HIGHEST_PROTOCOL)
    return (_read_only_array, (array.tobytes(), array.dtype.str, array.shape))


# Reduce hooks: the map and the route table (tens of MB) go by their sha256, never by value. A dispatch table
# is looked up by type in C, so the rest of the request pickles at full speed.
_BY_REFERENCE = {
    WarehouseMap: lambda wmap: (_from_registry, ("map", wmap.sha256)),
    RouteTable: lambda table: (_from_registry, ("routes", table.map.sha256)),
    np.ndarray: _reduce_array,  # numpy's own reduce is slower, and its arrays unpickle writeable
}


def _dumps_request(message) -> bytes:
    """Pickle a message to a worker with its maps and route tables by reference."""
    buffer = io.BytesIO()
    pickler = pickle.Pickler(buffer, protocol=pickle.HIGHEST_PROTOCOL)
    pickler.dispatch_table = {**copyreg.dispatch_table, **_BY_REFERENCE}
    pickler.dump(message)
    return buffer.getvalue()


class _PlainUnpickler(pickle.Unpickler):
    """The parent reads the worker's messages with this: plain data only, no class of any module.

    A policy can take over its worker process, so what the worker sends is
    untrusted; unpickling a user class could run its code in the parent.
    """

    def find_class(self, module, name):
        raise pickle.UnpicklingError(f"the worker sent an object of {module}.{name}; only plain data is accepted")


def _loads_plain(data: bytes):
    return _PlainUnpickler(io.BytesIO(data)).load()


def freeze_arrays(obj, skip: Sequence = ()) -> None:
    """Make every NumPy array reachable from ``obj`` read-only (dataclasses, tuples, lists, dicts, ``__dict__``).

    Unpickled arrays are writeable; a request in the worker must be as
    read-only as one in the parent. ``skip``: objects not to walk into (the
    worker's maps and route tables, frozen once when they were loaded).
    """
    seen = {id(o) for o in skip}
    stack = [obj]
    while stack:
        value = stack.pop()
        if id(value) in seen:
            continue
        seen.add(id(value))
        if isinstance(value, np.ndarray):
            if value.flags.writeable:
                value.setflags(write=False)
            if value.dtype == object:
                stack.extend(value.ravel().tolist())
        elif isinstance(value, (tuple, list, set, frozenset)):
            stack.extend(value)
        elif isinstance(value, dict):
            stack.extend(value.values())
        elif hasattr(value, "__dict__") and not isinstance(value, type):
            stack.extend(vars(value).values())


class _Opaque:
    """The parent's stand-in for a value the worker could not send as plain data; ``repr`` is the worker's."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


def _plain_int(value):
    """A task id or coordinate as a plain ``int`` (may run the policy's ``__int__``), else ``{"opaque": repr}``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        return {"opaque": _safe_repr(value)}
    return int(value)


def _safe_repr(value) -> str:
    try:
        return _cut(repr(value), 2000)
    except BaseException as exc:
        return f"<{type(value).__name__} object; its repr raised {type(exc).__name__}>"


def plain_choice(choice):
    """The worker's side: a policy's choice as plain data the parent can check with ``sim.dispatch``.

    Runs the policy's own conversions (``__int__``, ``__iter__``) here, in the
    worker, so their failures are the policy's; anything that is not an int
    travels as its ``repr`` and fails the parent's check with the same message.
    """
    if isinstance(choice, Decision):
        task, waypoints = choice.task, choice.waypoints
        if waypoints is None:
            plain = None
        elif isinstance(waypoints, (str, bytes)):
            plain = waypoints
        else:
            try:
                points = [tuple(p) for p in waypoints]
            except TypeError:
                plain = {"opaque": _safe_repr(waypoints)}
            else:
                plain = [tuple(_plain_int(v) for v in p) for p in points]
        return ("decision", _plain_int(task), plain)
    return ("task", _plain_int(choice))


def _from_plain(value):
    if isinstance(value, dict):
        return _Opaque(str(value.get("opaque")))
    if isinstance(value, (tuple, list)):
        return type(value)(_from_plain(v) for v in value)
    return value


def choice_from_plain(plain):
    """The parent's side of :func:`plain_choice`: a task id, a :class:`Decision`, or a stand-in that fails the check."""
    if not isinstance(plain, tuple) or not plain or plain[0] not in ("task", "decision"):
        raise ValueError("malformed choice message")
    if plain[0] == "task" and len(plain) == 2:
        return _from_plain(plain[1])
    if plain[0] == "decision" and len(plain) == 3:
        waypoints = plain[2]
        waypoints = _from_plain(waypoints) if not isinstance(waypoints, (str, bytes)) else waypoints
        return Decision(_from_plain(plain[1]), waypoints)
    raise ValueError("malformed choice message")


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


def _contain(workdir: str, log_path: str) -> None:
    """The worker's containment, first thing, before any of the policy's code runs.

    Its own session and process group (the parent kills the group, so no child
    it spawns survives), its output at the file-descriptor level to a log file
    (never the CLI's stdout), and a fresh empty working directory. The memory
    limit follows once the worker's own setup is done (:func:`_limit_memory`).
    """
    os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    os.chdir(workdir)


def _limit_memory(memory_limit: int | None) -> None:
    """An address-space limit (``RLIMIT_AS``), soft and hard: the policy cannot raise it again."""
    if memory_limit is not None:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))


def _failure(what: str, exc: BaseException, policy_file: str, memory_limit: int | None) -> str:
    if isinstance(exc, MemoryError):
        limit = "its" if memory_limit is None else f"the memory limit of {_format_bytes(memory_limit)} (--memory-limit)"
        return f"{what} ran out of memory: {describe_exception(exc, policy_file)}; it exceeded {limit}"
    return f"{what} raised {describe_exception(exc, policy_file)}"


def _format_bytes(n: int) -> str:
    for unit, size in (("GiB", 1024**3), ("MiB", 1024**2), ("KiB", 1024)):
        if n >= size and n % size == 0:
            return f"{n // size} {unit}"
    return f"{n} bytes"


def _worker_main(conn, policy_file: str, weights_path: str | None, scenarios: list[Scenario], workdir: str,
                 log_path: str, memory_limit: int | None) -> None:
    """A worker: import the file, then answer the parent's messages until ``None``.

    The parent runs the simulation; the worker only holds the policy. From the
    parent: ``("start", seed, policy_seed, request)`` (make the policy, reset it,
    answer the replication's first request), ``("decide", request)``, ``None``
    (stop); requests are pickled with the map and route table by reference. To
    the parent, plain data only: ``("booted",)``, ``("ready",)``,
    ``("made", has_reset)``, ``("reset",)``, ``("choice", plain_choice, repr_text, forks)``,
    ``("error", text)``.
    """
    _contain(workdir, log_path)
    _exit_with_parent()
    for scenario in scenarios:  # our own setup (maps, route tables), before the limits
        _register(scenario.load_map())
    frozen = list(_REGISTRY.values())
    freeze_arrays(frozen)
    _limit_memory(memory_limit)

    def send(*message) -> None:
        conn.send_bytes(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))

    send("booted")
    try:
        factory = load_policy_factory(policy_file)
    except SubmissionRejected as exc:
        send("error", str(exc))
        return
    send("ready")
    policy = None
    while True:
        data = conn.recv_bytes()
        message = pickle.loads(data)
        if message is None:
            return
        kind = message[0]
        if kind == "start":  # a new replication: make the policy, reset it, and answer the first request
            _, seed, policy_seed, request = message
            try:
                policy = factory(weights_path)
            except BaseException as exc:
                send("error", _failure(f"{FACTORY_NAME}({weights_path!r})", exc, policy_file, memory_limit))
                return
            if not callable(policy):
                send("error", f"{FACTORY_NAME}({weights_path!r}) returned {short_repr(policy)}, which is not "
                              "callable (a policy is called as policy(request))")
                return
            try:
                reset = getattr(policy, "reset", None)
            except BaseException as exc:
                send("error", _failure("reading policy.reset", exc, policy_file, memory_limit))
                return
            send("made", callable(reset))
            if callable(reset):
                try:
                    reset(np.random.default_rng(policy_seed))
                except BaseException as exc:
                    send("error", _failure("policy.reset(rng)", exc, policy_file, memory_limit))
                    return
                send("reset")
        if not decide(policy, message[-1], send, frozen, policy_file, memory_limit):
            return


def decide(policy, request, send, frozen: list, policy_file: str, memory_limit: int | None) -> bool:
    """The worker's side of one decision: call the policy, send its choice as plain data; ``False`` on a failure."""
    freeze_arrays(request, frozen)
    before = fork_count()
    try:
        choice = policy(request)
    except BaseException as exc:
        send("error", _failure("the policy", exc, policy_file, memory_limit))
        return False
    forks = fork_count() - before
    text = short_repr(choice)
    try:
        plain = plain_choice(choice)
    except BaseException as exc:
        # The choice's own code raised while it was read (a task id whose __index__ raises, waypoints whose
        # iteration raises), even KeyboardInterrupt or SystemExit: that is the policy's failure too.
        send("error", f"the policy returned {text}, which could not be applied: {describe_exception(exc, policy_file)}")
        return False
    send("choice", plain, text, forks)
    return True


# --------------------------------------------------------------------------- the parent
_EXPECTED = {PHASE_IMPORT: "ready", PHASE_MAKE: "made", PHASE_RESET: "reset", PHASE_DECIDE: "choice"}


@dataclass
class _Worker:
    """The parent's handle on one worker, and the replication it is running (simulation and clock are here)."""

    process: multiprocessing.process.BaseProcess
    conn: object
    phase: int = PHASE_IDLE  # waiting for: 0 boot (or nothing), else the call the worker is in
    started: float = 0.0  # the parent's time.monotonic() when that call began
    job: tuple[int, int, int] | None = None  # (job id, scenario index, seed) being run
    sim: Simulation | None = None
    decision: int = 0
    forks: int = 0
    t: int = -1
    amr: int = -1
    finished: bool = False  # sent the stop message
    booted: bool = False  # sent "booted" (accepted once)
    ready: bool = False  # imported the file: can take a replication


def _kill_group(process) -> None:
    """Kill a worker and every process in its group (its own session: :func:`_contain`)."""
    if process.pid is not None:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):  # no such group (already gone, or before setsid)
            pass
    if process.is_alive():
        process.kill()


def _keep_log(logs: list[Path]) -> str | None:
    """On a rejection, the policy's output (the first worker log that is not empty), kept outside the scratch."""
    for log in logs:
        if log.is_file() and log.stat().st_size:
            fd, kept = tempfile.mkstemp(prefix="warehouse-marl-policy-", suffix=".log")
            with os.fdopen(fd, "wb") as out, open(log, "rb") as src:
                shutil.copyfileobj(src, out)
            return kept
    return None


def _write_copy(data: bytes, folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_bytes(data)
    path.chmod(0o444)
    return path


class PolicyHarness:
    """The parent's side of a sandboxed run: contained workers that hold the policy; the simulation, the measures
    and the clock here.

    :func:`run_policy_file` makes one, runs every replication through it and closes it. The Ray backend
    (:mod:`warehouse_marl.evaluation.backends`) keeps one per Ray actor and runs one replication per Ray task
    through it, so a worker's start (a fresh interpreter, the maps, the route tables, the file's import) is paid
    once per actor, not once per replication. Either way it is the same code: the same containment, the same
    wire, the same checks of every choice and the same clock.

    Args:
        policy_name: The file name the workers' copies get (and the messages name).
        policy_bytes: The file's bytes, read once by the caller: hashed here, and what every worker runs.
        weights_name: The weights file's name, ``None`` without one.
        weights_bytes: Its bytes.
        scenarios: The scenarios (registered or custom) whose maps the workers load; jobs name them by index.
        workers: Worker processes to start, ``>= 1``.
        limits: Time limits, measured by this process's clock and enforced by killing the worker.
        memory_limit: Each worker's address-space limit in bytes (``RLIMIT_AS``), ``None`` for none.

    Attributes:
        policy_sha256: The sha256 of ``policy_bytes``.
        weights_sha256: The sha256 of ``weights_bytes``, ``None`` without weights.
        start: This process's ``time.monotonic()`` when the harness was made (the total limit counts from it).
    """

    def __init__(
        self,
        policy_name: str,
        policy_bytes: bytes,
        weights_name: str | None,
        weights_bytes: bytes | None,
        scenarios: Sequence[Scenario],
        workers: int = 1,
        limits: Limits = Limits(),
        memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
    ) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        if memory_limit is not None and memory_limit <= 0:
            raise ValueError(f"memory_limit must be > 0 bytes or None, got {memory_limit}")
        if (weights_name is None) != (weights_bytes is None):
            raise ValueError("weights_name and weights_bytes go together")
        self.name = policy_name
        self.scenarios = list(scenarios)
        self.limits = limits
        self.memory_limit = memory_limit
        self.policy_sha256 = hashlib.sha256(policy_bytes).hexdigest()
        self.weights_sha256 = None if weights_bytes is None else hashlib.sha256(weights_bytes).hexdigest()
        self.start = time.monotonic()
        self._pool: list[_Worker] = []
        self._logs: list[Path] = []
        self._rejected = False
        self._closed = False
        self._scratch = Path(tempfile.mkdtemp(prefix="warehouse-marl-submit-"))
        ctx = multiprocessing.get_context("spawn")
        try:
            for i in range(workers):
                home = self._scratch / f"worker-{i}"
                copy = _write_copy(policy_bytes, home / "policy", policy_name)
                weights_copy = None if weights_bytes is None else str(
                    _write_copy(weights_bytes, home / "weights", weights_name))
                workdir = home / "cwd"
                workdir.mkdir()
                self._logs.append(self._scratch / f"worker-{i}.log")
                parent_conn, child_conn = ctx.Pipe()
                process = ctx.Process(
                    target=_worker_main,
                    args=(child_conn, str(copy), weights_copy, self.scenarios, str(workdir), str(self._logs[-1]),
                          memory_limit),
                    daemon=True,
                )
                process.start()
                child_conn.close()  # so the parent sees EOF when the worker dies
                self._pool.append(_Worker(process, parent_conn))
        except BaseException:
            self.close()
            raise

    @property
    def alive(self) -> bool:
        """Whether more replications can be run (not closed, nothing rejected)."""
        return not (self._closed or self._rejected)

    def run(
        self,
        jobs: Sequence[tuple[int, int]],
        progress: bool = False,
        label: str = "replications",
        stop_when_done: bool = False,
    ) -> tuple[list[dict], list[bool]]:
        """Run replications through the workers, each worker one at a time, as they come free.

        Args:
            jobs: ``(scenario index, seed)`` pairs.
            progress: Show a tqdm progress bar on stderr.
            label: Its description.
            stop_when_done: Tell each worker to exit once no job is left for it (the last run of a harness);
                otherwise the workers wait, idle and off the clock, for the next :meth:`run`.

        Returns:
            ``(rows, truncated flags)`` in the order of ``jobs``: ``{"seed", "traffic", "distance", "makespan",
            "mft", "forks", "decisions"}`` as :func:`warehouse_marl.evaluation.run_replication` gives them.

        Raises:
            SubmissionRejected: The policy failed; every worker and its children have been stopped and the
                harness can run nothing more.
            RuntimeError: The harness was closed, or an earlier run was rejected.
        """
        if not self.alive:
            raise RuntimeError("this policy harness was closed or has rejected the policy; make a new one")
        scenarios, limits, name, pool = self.scenarios, self.limits, self.name, self._pool
        jobs = [(int(k), int(seed)) for k, seed in jobs]
        rows: list = [None] * len(jobs)
        flags: list = [False] * len(jobs)
        queue = deque(range(len(jobs)))

        def job_where(worker: _Worker) -> str:
            if worker.job is None:
                return "while importing the file (before any replication)" if worker.phase == PHASE_IMPORT \
                    else "while starting"
            _, k, seed = worker.job
            return where(scenarios[k].id, seed, worker.decision, worker.t, worker.amr, worker.phase or PHASE_DECIDE)

        def reject(worker: _Worker, what: str) -> SubmissionRejected:
            return SubmissionRejected(f"{name}: {job_where(worker)}: {_cut(what)}")

        def send(worker: _Worker, message, phase: int) -> None:
            data = _dumps_request(message)
            worker.phase, worker.started = phase, time.monotonic()
            try:
                worker.conn.send_bytes(data)
            except OSError:  # the worker died just now: its pipe reports EOF at the next wait, with the details
                pass

        def give_job(worker: _Worker) -> None:
            if queue:
                job_id = queue.popleft()
                k, seed = jobs[job_id]
                sim = scenarios[k].simulation(seed)
                worker.job, worker.sim = (job_id, k, seed), sim
                worker.decision, worker.forks = 1, 0
                request = sim.request  # every replication asks at t = 0; the worker answers after make and reset
                worker.t, worker.amr = int(request.time), int(request.amr)
                send(worker, ("start", seed, sim.policy_seed, request), PHASE_MAKE)
            elif stop_when_done:
                worker.job, worker.sim, worker.finished = None, None, True
                send(worker, None, PHASE_IDLE)
            else:  # idle until the next run: off the clock (phase idle), ready for a "start"
                worker.job, worker.sim, worker.phase = None, None, PHASE_IDLE

        def next_request(worker: _Worker) -> bool:
            """Send the next request; ``False`` when the replication is over."""
            request = worker.sim.request
            if request is None:
                return False
            worker.decision += 1
            worker.t, worker.amr = int(request.time), int(request.amr)
            send(worker, ("decide", request), PHASE_DECIDE)
            return True

        def handle(worker: _Worker, message) -> bool:
            """Act on one message; ``True`` when a replication finished."""
            if not isinstance(message, tuple) or not message or not isinstance(message[0], str):
                raise reject(worker, f"the worker sent a malformed message {short_repr(message)}")
            kind = message[0]
            if kind == "error" and len(message) == 2:
                raise reject(worker, str(message[1])) if worker.job is not None or worker.phase != PHASE_IMPORT \
                    else SubmissionRejected(_cut(str(message[1])))
            if kind == "booted" and worker.phase == PHASE_IDLE and worker.job is None and not worker.finished \
                    and not worker.booted:
                worker.booted = True
                worker.phase, worker.started = PHASE_IMPORT, time.monotonic()
                return False
            if kind != _EXPECTED.get(worker.phase):
                raise reject(worker, f"the worker sent an unexpected message {short_repr(kind)}")
            if kind == "ready":
                worker.phase, worker.ready = PHASE_IDLE, True
                give_job(worker)
                return False
            if kind in ("made", "reset"):  # the worker goes on by itself: the next call's clock starts now
                has_reset = kind == "made" and len(message) == 2 and message[1] is True
                worker.phase, worker.started = (PHASE_RESET if has_reset else PHASE_DECIDE), time.monotonic()
                return False
            if kind == "choice":
                if len(message) != 4 or type(message[3]) is not int or message[3] < 0 \
                        or not isinstance(message[2], str):
                    raise reject(worker, f"the worker sent a malformed choice {short_repr(message)}")
                _, plain, text, forks = message
                worker.forks += forks
                try:
                    choice = choice_from_plain(plain)
                except ValueError:
                    raise reject(worker, f"the worker sent a malformed choice {short_repr(plain)}") from None
                try:
                    worker.sim.dispatch(choice)
                except InvalidDecision as exc:
                    raise reject(worker, f"the policy returned {_cut(text, _REPR_LIMIT + 40)}, which is not a "
                                         f"valid choice: {_cut(exc)}") from None
            if next_request(worker):
                return False
            metrics = worker.sim.metrics()
            job_id = worker.job[0]
            rows[job_id] = {"seed": int(worker.job[2]), **metrics.summary(), "forks": worker.forks,
                            "decisions": worker.decision}
            flags[job_id] = bool(metrics.truncated)
            worker.phase = PHASE_IDLE
            give_job(worker)
            return True

        from tqdm import tqdm

        try:
            for worker in pool:  # workers left idle by an earlier run start now; the others on their "ready"
                if worker.ready and worker.job is None and not worker.finished:
                    give_job(worker)
            with tqdm(total=len(jobs), desc=label, unit="rep", file=sys.stderr, disable=not progress,
                      dynamic_ncols=True) as bar:
                done = 0
                while done < len(jobs):
                    active = [w for w in pool if not w.finished]
                    for conn in wait([w.conn for w in active], timeout=_POLL_S):
                        worker = next(w for w in active if w.conn is conn)
                        try:
                            data = conn.recv_bytes()
                        except (EOFError, OSError):
                            worker.process.join(5)
                            raise reject(worker, f"the worker process died (exit code {worker.process.exitcode}); "
                                                 "did the policy exit or crash the interpreter?") from None
                        try:
                            message = _loads_plain(data)
                        except Exception as exc:
                            raise reject(worker, f"the worker sent a message that is not plain data: {exc}") \
                                from None
                        if handle(worker, message):
                            done += 1
                            bar.update(1)
                    now = time.monotonic()
                    for worker in pool:
                        phase = worker.phase
                        if phase and not worker.finished and now - worker.started > limits.for_phase(phase):
                            _kill_group(worker.process)
                            raise reject(worker, f"{_PHASE_WORDS[phase]} ran past its time limit of "
                                                 f"{limits.for_phase(phase):g} s; the worker was stopped")
                    if now - self.start > limits.total_s:
                        raise SubmissionRejected(
                            f"{name}: the run passed its total time limit of {limits.total_s:g} s after "
                            f"{done} of {len(jobs)} replications; stopped"
                        )
        except SubmissionRejected as exc:
            self._rejected = True
            for worker in pool:
                _kill_group(worker.process)
            kept = _keep_log(self._logs)
            if kept is not None:
                raise SubmissionRejected(f"{exc} (the policy's output: {kept})") from None
            raise
        except BaseException:  # Ctrl-C, or our own error: the workers are in an unknown state, stop them
            self._rejected = True
            for worker in pool:
                _kill_group(worker.process)
            raise
        return rows, flags

    def close(self) -> None:
        """Stop every worker (a clean exit first where one was told to stop) and remove the scratch folder."""
        if self._closed:
            return
        self._closed = True
        for worker in self._pool:
            if worker.finished and worker.job is None and not self._rejected:
                worker.process.join(2)  # a clean exit first
            _kill_group(worker.process)  # then whatever it left behind
            worker.process.join(5)
            worker.conn.close()
        shutil.rmtree(self._scratch, ignore_errors=True)

    def __enter__(self) -> "PolicyHarness":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_policy_files(policy_file: str | Path, weights_path: str | Path | None = None
                      ) -> tuple[Path, bytes, Path | None, bytes | None]:
    """The policy file (checked: :func:`check_policy_path`) and the weights, each read once.

    Returns:
        ``(policy path, its bytes, weights path or None, its bytes or None)``: hashed and run are these bytes.

    Raises:
        ValueError: A bad policy path (the message names it).
        OSError: A file that cannot be read.
    """
    path = check_policy_path(policy_file)
    policy_bytes = path.read_bytes()  # read once: hashed and run are the same bytes
    weights = None if weights_path is None else Path(weights_path).resolve()
    weights_bytes = None if weights is None else weights.read_bytes()
    return path, policy_bytes, weights, weights_bytes


def run_policy_file(
    policy_file: str | Path,
    scenarios: Sequence[Scenario],
    seeds: Sequence[Sequence[int]],
    weights_path: str | Path | None = None,
    workers: int = 1,
    limits: Limits = Limits(),
    progress: bool = True,
    label: str = "replications",
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
) -> SandboxResult:
    """Run a submission file's policy on each scenario's seeds, in ``workers`` processes.

    The simulation, the measures and the clock stay in this process; each
    worker holds only the policy and answers one request at a time. The file
    and the weights are read and hashed once, before the run, and each worker
    runs its own copy of those bytes from a scratch folder (so a file that
    changes itself, or the original, changes nothing). The parent's side is a
    :class:`PolicyHarness`.

    Args:
        policy_file: The ``.py`` file defining ``make_policy(weights_path)``.
        scenarios: The scenarios (registered or custom).
        seeds: Per scenario, the seeds to run, in order.
        weights_path: A file passed to ``make_policy`` (as the absolute path of the worker's copy), or ``None``.
        workers: Worker processes, ``>= 1`` (at most one per replication is started).
        limits: Time limits, measured by this process's clock and enforced by killing the worker.
        progress: Show a tqdm progress bar on stderr.
        label: The progress bar's description.
        memory_limit: Each worker's address-space limit in bytes (``RLIMIT_AS``), ``None`` for none.

    Returns:
        The measures per replication, in seed order, whatever ``workers`` is, and the files' sha256.

    Raises:
        ValueError: Bad arguments (missing file, ``workers < 1``, unequal lengths).
        SubmissionRejected: The policy failed; every worker and its children have been stopped.
    """
    check_policy_path(policy_file)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if memory_limit is not None and memory_limit <= 0:
        raise ValueError(f"memory_limit must be > 0 bytes or None, got {memory_limit}")
    if len(seeds) != len(scenarios) or not scenarios or not all(len(s) for s in seeds):
        raise ValueError(f"need one non-empty seed list per scenario, got {len(seeds)} for {len(scenarios)} scenarios")
    path, policy_bytes, weights, weights_bytes = read_policy_files(policy_file, weights_path)
    scenarios = list(scenarios)
    for scenario in scenarios:
        scenario.load_map()  # a missing or changed map is our error, raised here (MapError), not the policy's
    jobs = [(k, int(seed)) for k, scenario_seeds in enumerate(seeds) for seed in scenario_seeds]
    harness = PolicyHarness(path.name, policy_bytes, None if weights is None else weights.name, weights_bytes,
                            scenarios, min(workers, len(jobs)), limits, memory_limit)
    try:
        rows, flags = harness.run(jobs, progress, label, stop_when_done=True)
    finally:
        harness.close()
    result_rows, truncated, i = [], [], 0
    for scenario_seeds in seeds:
        n = len(scenario_seeds)
        result_rows.append(rows[i : i + n])
        truncated.append(sum(flags[i : i + n]))
        i += n
    return SandboxResult(result_rows, truncated, time.monotonic() - harness.start, harness.policy_sha256,
                         harness.weights_sha256, min(workers, len(jobs)))


__all__ = [
    "DEFAULT_MEMORY_LIMIT", "FACTORY_NAME", "Limits", "PolicyHarness", "SandboxResult", "SubmissionRejected",
    "check_policy_path", "choice_from_plain", "describe_exception", "freeze_arrays", "load_policy_factory",
    "plain_choice", "read_policy_files", "run_policy_file", "run_replication", "short_repr", "where",
]
