"""A policy's worker process: how it is started and contained, and its loop that answers dispatch requests.

:func:`spawn_worker` gives a worker a scratch home with its own read-only copy of the policy file (and the
weights) and starts it with ``spawn``: a fresh interpreter, nothing inherited from the parent but its arguments.
Before any of the policy's code runs, the worker contains itself (:func:`_contain`): its own session and process
group, which the parent kills as a group at the end and on every rejection (:func:`kill_group`: no child it
spawned survives); its stdout and stderr, at the file-descriptor level, to a log file (kept on a rejection:
:func:`keep_log`); a fresh empty working directory; and, once its own setup is done, an address-space limit
(``RLIMIT_AS``, :data:`DEFAULT_MEMORY_LIMIT`).

Then it imports the file and holds only the policy: the simulation, the measures and the clock stay in the
parent (:mod:`warehouse_marl.evaluation.harness`), and the worker answers one request at a time over the wire
(:mod:`warehouse_marl.evaluation.wire`), with the simulator forks the policy made during the call.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
from multiprocessing.connection import wait
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from warehouse_marl.core import fork_count
from warehouse_marl.core.scenarios import Scenario
from warehouse_marl.evaluation.policy_file import FACTORY_NAME, load_policy_factory
from warehouse_marl.evaluation.rejection import SubmissionRejected, describe_exception, short_repr
from warehouse_marl.evaluation.wire import (
    TooManyWaypoints,
    freeze_arrays,
    plain_choice,
    register_map,
    registered,
    waypoint_count_error,
)

DEFAULT_MEMORY_LIMIT = 4 * 1024**3
"""The worker's default address-space limit (``RLIMIT_AS``) in bytes: 4 GiB."""


# --------------------------------------------------------------------------- the parent's side: start, stop, log
def _write_copy(data: bytes, folder: Path, name: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_bytes(data)
    path.chmod(0o444)
    return path


def spawn_worker(
    scratch: Path,
    index: int,
    policy_name: str,
    policy_bytes: bytes,
    weights_name: str | None,
    weights_bytes: bytes | None,
    scenarios: Sequence[Scenario],
    memory_limit: int | None,
) -> tuple[multiprocessing.process.BaseProcess, object, Path]:
    """Start worker ``index`` in ``scratch``: its copies of the files, its working directory, its process.

    Each worker runs its own copy of the bytes that were hashed, so a file that changes itself, or the original,
    changes nothing.

    Args:
        scratch: The harness's scratch folder; the worker's home is ``scratch/worker-INDEX``.
        index: The worker's number in its harness.
        policy_name: The file name its copy of the policy gets.
        policy_bytes: The policy file's bytes.
        weights_name: The weights file's name, ``None`` without one.
        weights_bytes: Its bytes.
        scenarios: The scenarios whose maps and route tables the worker loads before the policy runs.
        memory_limit: Its address-space limit in bytes, ``None`` for none.

    Returns:
        ``(process, the parent's end of its pipe, its log file)``.
    """
    home = scratch / f"worker-{index}"
    copy = _write_copy(policy_bytes, home / "policy", policy_name)
    weights_copy = None if weights_bytes is None else str(_write_copy(weights_bytes, home / "weights", weights_name))
    workdir = home / "cwd"
    workdir.mkdir()
    log = scratch / f"worker-{index}.log"
    ctx = multiprocessing.get_context("spawn")
    parent_conn, child_conn = ctx.Pipe()
    process = ctx.Process(
        target=_worker_main,
        args=(child_conn, str(copy), weights_copy, list(scenarios), str(workdir), str(log), memory_limit),
        daemon=True,
    )
    process.start()
    child_conn.close()  # so the parent sees EOF when the worker dies
    return process, parent_conn, log


def kill_group(process) -> None:
    """Kill a worker and every process in its group (its own session: :func:`_contain`)."""
    if process.pid is not None:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):  # no such group (already gone, or before setsid)
            pass
    if process.is_alive():
        process.kill()


def keep_log(logs: Sequence[Path]) -> str | None:
    """On a rejection, the policy's output (the first worker log that is not empty), kept outside the scratch.

    Returns:
        The kept copy's path, ``None`` when every log is empty.
    """
    for log in logs:
        if log.is_file() and log.stat().st_size:
            fd, kept = tempfile.mkstemp(prefix="warehouse-marl-policy-", suffix=".log")
            with os.fdopen(fd, "wb") as out, open(log, "rb") as src:
                shutil.copyfileobj(src, out)
            return kept
    return None


# --------------------------------------------------------------------------- the worker's side: containment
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


# --------------------------------------------------------------------------- the worker's side: its loop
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
        register_map(scenario.load_map())
    frozen = registered()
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
        if message[0] == "start":  # a new replication: make the policy, reset it, and answer the first request
            policy_seed = message[2]
            policy = _new_policy(factory, weights_path, policy_seed, send, policy_file, memory_limit)
            if policy is None:
                return
        if not decide(policy, message[-1], send, frozen, policy_file, memory_limit):
            return


def _new_policy(factory: Callable, weights_path: str | None, policy_seed: int, send: Callable, policy_file: str,
                memory_limit: int | None):
    """A replication's fresh policy, made and reset as ``Simulation.run`` does; ``None`` after sending a failure.

    A policy that is returned is callable, so ``None`` never stands for a policy.
    """
    try:
        policy = factory(weights_path)
    except BaseException as exc:
        send("error", _failure(f"{FACTORY_NAME}({weights_path!r})", exc, policy_file, memory_limit))
        return None
    if not callable(policy):
        send("error", f"{FACTORY_NAME}({weights_path!r}) returned {short_repr(policy)}, which is not "
                      "callable (a policy is called as policy(request))")
        return None
    try:
        reset = getattr(policy, "reset", None)
    except BaseException as exc:
        send("error", _failure("reading policy.reset", exc, policy_file, memory_limit))
        return None
    send("made", callable(reset))
    if callable(reset):
        try:
            reset(np.random.default_rng(policy_seed))
        except BaseException as exc:
            send("error", _failure("policy.reset(rng)", exc, policy_file, memory_limit))
            return None
        send("reset")
    return policy


def decide(policy, request, send: Callable, frozen: list, policy_file: str, memory_limit: int | None) -> bool:
    """The worker's side of one decision: call the policy, send its choice as plain data; ``False`` on a failure.

    The forks counted are those made inside the call (the policy's look-ahead); the choice's own conversions run
    here too, so that a choice whose ``__index__`` or iteration raises is the policy's failure, not the parent's.
    """
    freeze_arrays(request, frozen)
    before = fork_count()
    try:
        choice = policy(request)
    except BaseException as exc:
        send("error", _failure("the policy", exc, policy_file, memory_limit))
        return False
    forks = fork_count() - before
    try:  # the cap on waypoints first, by len(): an over-long list is neither copied nor even repr'd
        too_many = waypoint_count_error(choice)
    except BaseException as exc:
        send("error", f"the policy returned a Decision whose waypoints' len() raised "
                      f"{describe_exception(exc, policy_file)}")
        return False
    if too_many is not None:
        send("error", f"the policy returned {too_many}")
        return False
    text = short_repr(choice)
    try:
        plain = plain_choice(choice)
    except TooManyWaypoints as exc:  # an unsized sequence of waypoints, capped as it was read
        send("error", f"the policy returned {exc}")
        return False
    except BaseException as exc:
        # The choice's own code raised while it was read (a task id whose __index__ raises, waypoints whose
        # iteration raises), even KeyboardInterrupt or SystemExit: that is the policy's failure too.
        send("error", f"the policy returned {text}, which could not be applied: {describe_exception(exc, policy_file)}")
        return False
    send("choice", plain, text, forks)
    return True


__all__ = ["DEFAULT_MEMORY_LIMIT", "decide", "keep_log", "kill_group", "spawn_worker"]
