"""The wire between the harness and a policy's worker: requests by pickle, answers as plain data only.

Parent to worker, :func:`dumps_request`: a :class:`~warehouse_marl.core.DispatchRequest` pickled with its map and
route table by reference (their sha256, resolved from the worker's own copies: :func:`register_map`), since they
are tens of MB, and every array read-only when it arrives, as it is in the parent.

Worker to parent, :func:`loads_plain`: plain data only (tuples, lists, dicts, str, numbers), read with an
unpickler that accepts no class at all. A policy can take over its worker process, so what the worker sends is
untrusted; unpickling a class could run its code in the parent. A choice travels as :func:`plain_choice` makes
it and becomes a task id or a :class:`~warehouse_marl.core.Decision` again with :func:`choice_from_plain`.
Both sides refuse a decision with more than :data:`~warehouse_marl.core.MAX_WAYPOINTS` waypoints
(:class:`TooManyWaypoints`): the worker before it reads them (:func:`waypoint_count_error`), the parent in a
message that was forged past that check.
"""

from __future__ import annotations

import copyreg
import io
import pickle
from collections.abc import Sized
from itertools import islice
from typing import Sequence

import numpy as np

from warehouse_marl.core import MAX_WAYPOINTS, Decision, RouteTable, WarehouseMap, route_table
from warehouse_marl.evaluation.rejection import one_line

_REGISTRY: dict[tuple[str, str], object] = {}  # in a worker: ("map" | "routes", sha256) -> its map or route table


def _from_registry(kind: str, sha256: str):
    """Resolve a map or route table sent by reference (:func:`dumps_request`) from this process's registry."""
    try:
        return _REGISTRY[(kind, sha256)]
    except KeyError:
        raise pickle.UnpicklingError(f"no {kind} of sha256 {sha256} in this worker") from None


def register_map(wmap: WarehouseMap) -> None:
    """Put a map and its route table (:func:`warehouse_marl.core.route_table`) in this process's registry.

    A worker registers every scenario's map before its first request, so that requests can name them by sha256.
    """
    _REGISTRY[("map", wmap.sha256)] = wmap
    _REGISTRY[("routes", wmap.sha256)] = route_table(wmap)


def registered() -> list:
    """The maps and route tables in this process's registry (:func:`register_map`), in the order registered."""
    return list(_REGISTRY.values())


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


def dumps_request(message) -> bytes:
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


def loads_plain(data: bytes):
    """Unpickle a worker's message, accepting plain data only.

    Raises:
        pickle.UnpicklingError: The message names a class (any class); other exceptions for bytes that are not
            a pickle at all.
    """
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
        return one_line(repr(value), 2000)
    except BaseException as exc:
        return f"<{type(value).__name__} object; its repr raised {type(exc).__name__}>"


class TooManyWaypoints(ValueError):
    """A decision gives more than :data:`~warehouse_marl.core.MAX_WAYPOINTS` waypoints; the message says how many."""


def _too_many(count: int | None) -> TooManyWaypoints:
    many = f"more than {MAX_WAYPOINTS}" if count is None else str(count)
    return TooManyWaypoints(f"a Decision with {many} waypoints; at most {MAX_WAYPOINTS} are allowed per decision")


def waypoint_count_error(choice) -> TooManyWaypoints | None:
    """The worker's first check of a choice: too many waypoints by ``len()``, before anything reads or copies them.

    Returns:
        The error to report, ``None`` when the choice is not a :class:`Decision` with a sized sequence of more
        than :data:`~warehouse_marl.core.MAX_WAYPOINTS` waypoints (an unsized one is capped as it is read).
    """
    if not isinstance(choice, Decision):
        return None
    waypoints = choice.waypoints
    if waypoints is None or isinstance(waypoints, (str, bytes)) or not isinstance(waypoints, Sized):
        return None
    count = len(waypoints)
    return _too_many(count) if count > MAX_WAYPOINTS else None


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
            error = waypoint_count_error(choice)
            if error is not None:
                raise error
            try:
                points = [tuple(p) for p in islice(waypoints, MAX_WAYPOINTS + 1)]
            except TypeError:
                plain = {"opaque": _safe_repr(waypoints)}
            else:
                if len(points) > MAX_WAYPOINTS:
                    raise _too_many(None)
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
    """The parent's side of :func:`plain_choice`: a task id, a :class:`Decision`, or a stand-in that fails the check.

    Raises:
        TooManyWaypoints: A decision with more than :data:`~warehouse_marl.core.MAX_WAYPOINTS` waypoints.
        ValueError: ``plain`` is not a choice message.
    """
    if not isinstance(plain, tuple) or not plain or plain[0] not in ("task", "decision"):
        raise ValueError("malformed choice message")
    if plain[0] == "task" and len(plain) == 2:
        return _from_plain(plain[1])
    if plain[0] == "decision" and len(plain) == 3:
        waypoints = plain[2]
        if isinstance(waypoints, (tuple, list)) and len(waypoints) > MAX_WAYPOINTS:
            raise _too_many(len(waypoints))
        waypoints = _from_plain(waypoints) if not isinstance(waypoints, (str, bytes)) else waypoints
        return Decision(_from_plain(plain[1]), waypoints)
    raise ValueError("malformed choice message")


__all__ = [
    "TooManyWaypoints", "choice_from_plain", "dumps_request", "freeze_arrays", "loads_plain", "plain_choice",
    "register_map", "registered", "waypoint_count_error",
]
