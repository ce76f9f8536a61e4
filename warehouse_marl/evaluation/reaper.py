"""No process a policy starts outlives its run: the harness as child subreaper, and the sweep of a worker's tree.

A worker runs in its own session and process group, which the harness kills as a group
(:func:`~warehouse_marl.evaluation.worker.kill_group`). A process the policy starts in a new session
(``start_new_session=True``, ``setsid``), or one that double-forks so that its parent exits, leaves that group; on
its own it would be re-parented to ``init`` and outlive the run. So, on Linux, while any
:class:`~warehouse_marl.evaluation.harness.PolicyHarness` is open its process is a *child subreaper*
(``prctl(PR_SET_CHILD_SUBREAPER)``, :func:`enter`): an orphan anywhere below a worker is re-parented to the
harness, not to ``init``. At close, and on every rejection, the harness :func:`sweep`\\s: it walks ``/proc``
(the parent links) from the worker pids to every descendant, however many sessions deep, and kills them all
with ``SIGKILL``, before and after killing the workers' groups; once the workers are reaped, :func:`reap_orphans`
kills and reaps every *escaped* child: a direct child of the harness's process that it did not start, i.e. one
that is in another session than the harness's own (a descendant of a worker can never rejoin it: a worker calls
``setsid`` before any of the policy's code runs), started after the harness was opened, not a worker of any open
harness, and not one of the children the process had when the harness was opened or right after it spawned its
workers (multiprocessing's resource tracker, among them). Only those pids are waited for (``os.waitpid`` with
``WNOHANG``, a short deadline), so no other child's exit status is taken.

The previous subreaper setting is read (``PR_GET_CHILD_SUBREAPER``) and restored when the last open harness
closes, if it was off. Elsewhere than Linux every function here does nothing; the process-group kill still runs.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from typing import Iterable

_PR_SET_CHILD_SUBREAPER, _PR_GET_CHILD_SUBREAPER = 36, 37
_LINUX = sys.platform.startswith("linux")
_lock = threading.Lock()
_open = 0  # harnesses open in this process
_previous: int | None = None  # the subreaper setting before the first of them opened
_workers: set[int] = set()  # the worker pids of every open harness
_known: set[int] = set()  # children this process had when a harness opened or spawned its workers: never swept


def _prctl(option: int, *args) -> int:
    libc = ctypes.CDLL(None, use_errno=True)
    return libc.prctl(option, *args)


def _get_subreaper() -> int | None:
    value = ctypes.c_int(0)
    try:
        if _prctl(_PR_GET_CHILD_SUBREAPER, ctypes.byref(value), 0, 0, 0) != 0:
            return None
    except (OSError, AttributeError):
        return None
    return value.value


def _set_subreaper(on: bool) -> None:
    try:
        _prctl(_PR_SET_CHILD_SUBREAPER, ctypes.c_ulong(1 if on else 0), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - no prctl: nothing to set
        pass


def _table() -> dict[int, tuple[int, int, int]]:
    """Every process visible in ``/proc``: ``pid -> (ppid, session id, start time in ticks since boot)``."""
    table = {}
    try:
        names = os.listdir("/proc")
    except OSError:
        return table
    for name in names:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as stat:
                fields = stat.read().rsplit(b")", 1)[1].split()  # after the name, which may hold spaces
            table[int(name)] = (int(fields[1]), int(fields[3]), int(fields[19]))
        except (OSError, ValueError, IndexError):  # gone meanwhile
            continue
    return table


def _children(table: dict, pid: int) -> set[int]:
    return {p for p, (ppid, _, _) in table.items() if ppid == pid}


def enter() -> int:
    """A harness opens: become the child subreaper (the first one), note the children we already have.

    Returns:
        The start-time mark (clock ticks since boot) below which no process is ever swept.
    """
    global _open, _previous
    if not _LINUX:
        return 0
    with _lock:
        if _open == 0:
            _previous = _get_subreaper()
            _set_subreaper(True)
        _open += 1
        _known.update(_children(_table(), os.getpid()))
    return _since()


def _since() -> int:
    """Clock ticks since boot (``/proc``'s start-time unit), a tick before now: children started from here on may
    be swept (those we had already are in ``_known``)."""
    try:
        with open("/proc/uptime") as uptime:
            return max(0, int(float(uptime.read().split()[0]) * os.sysconf("SC_CLK_TCK")) - 1)
    except (OSError, ValueError):
        return 0


def spawned(worker_pids: Iterable[int]) -> None:
    """Right after a harness spawned its workers (before any policy code can run): note them, and every other
    child we have now (the resource tracker multiprocessing started with them) as never to be swept."""
    if not _LINUX:
        return
    pids = {int(p) for p in worker_pids if p is not None}
    with _lock:
        _workers.update(pids)
        _known.update(_children(_table(), os.getpid()) - pids)


def leave(worker_pids: Iterable[int]) -> None:
    """A harness closed (its workers reaped): forget them; the last one restores the subreaper setting."""
    global _open
    if not _LINUX:
        return
    with _lock:
        _workers.difference_update(int(p) for p in worker_pids if p is not None)
        _open = max(0, _open - 1)
        if _open == 0 and _previous == 0:
            _set_subreaper(False)


def _escaped(table: dict, since: int) -> set[int]:
    """Our direct children that no harness started (the module docstring's rule)."""
    me = os.getpid()
    own_session = os.getsid(0)
    with _lock:
        excluded = _workers | _known
    return {pid for pid, (ppid, sid, start) in table.items()
            if ppid == me and pid not in excluded and sid != own_session and start >= since}


def _descendants(table: dict, roots: Iterable[int]) -> set[int]:
    """Every process below ``roots`` by the parent links (``roots`` not included)."""
    below: dict[int, list[int]] = {}
    for pid, (ppid, _, _) in table.items():
        below.setdefault(ppid, []).append(pid)
    found, stack = set(), list(roots)
    while stack:
        for child in below.get(stack.pop(), ()):
            if child not in found:
                found.add(child)
                stack.append(child)
    return found


def _kill(pids: Iterable[int]) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def sweep(worker_pids: Iterable[int], since: int, rounds: int = 5) -> None:
    """Kill (``SIGKILL``) every descendant of the workers, and every escaped child of ours, until none is left.

    Walks ``/proc`` again after each kill (a process may fork while the walk runs), at most ``rounds`` times.
    The workers themselves are not killed here (their groups are, by the caller).
    """
    if not _LINUX:
        return
    roots = [int(p) for p in worker_pids if p is not None]
    killed: set[int] = set()
    for _ in range(rounds):
        table = _table()
        escaped = _escaped(table, since)
        targets = (_descendants(table, roots) | escaped | _descendants(table, escaped)) - set(roots)
        fresh = targets - killed
        if not fresh:
            return
        _kill(fresh)
        killed |= fresh


def reap_orphans(since: int, deadline_s: float = 2.0) -> None:
    """After the workers are reaped: kill and reap every escaped child of ours (``os.waitpid`` on those pids only).

    Waits at most ``deadline_s`` for them to exit; what is then still there is left to ``init`` once we exit.
    """
    if not _LINUX:
        return
    end = time.monotonic() + deadline_s
    while True:
        table = _table()
        escaped = _escaped(table, since)
        _kill(escaped | _descendants(table, escaped))
        for pid in escaped:
            try:
                os.waitpid(pid, os.WNOHANG)
            except ChildProcessError:
                pass
        if not (_escaped(_table(), since)) or time.monotonic() > end:
            return
        time.sleep(0.01)


__all__ = ["enter", "leave", "reap_orphans", "spawned", "sweep"]
