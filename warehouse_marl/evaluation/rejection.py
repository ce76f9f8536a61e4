"""Rejecting a submission: :class:`SubmissionRejected` and the one line of text that says what the policy did.

Every failure of a submission's code (it does not import, raises, hangs, returns an invalid choice) ends the run
with one line naming where and what. The text is made from objects the policy controls (its exceptions, the values
it returns), whose ``repr`` and ``str`` may raise or run to megabytes; these helpers never raise and cut it short.
"""

from __future__ import annotations

import traceback
from pathlib import Path

REPR_LIMIT = 160
"""The most characters of a value's ``repr`` a message quotes (:func:`short_repr`)."""

MESSAGE_LIMIT = 400
"""The most characters of one part of a message, an exception's text for one (:func:`one_line`)."""


class SubmissionRejected(Exception):
    """The policy failed: it did not import, raised, hung, or returned an invalid choice.

    The message is one line naming the scenario, seed and decision (where
    there is one) and what the policy did or returned.
    """


def short_repr(value, limit: int = REPR_LIMIT) -> str:
    """``repr(value)`` cut to ``limit`` characters, with its type; never raises."""
    try:
        text = repr(value)
    except BaseException as exc:  # a user object whose __repr__ fails
        text = f"<{type(value).__name__} object; its repr raised {type(exc).__name__}>"
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return f"{text} ({type(value).__name__})"


def one_line(text, limit: int = MESSAGE_LIMIT) -> str:
    """``str(text)`` on one line (every run of whitespace one space), cut to ``limit`` characters."""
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
        return one_line(text)
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if not f.filename.startswith("<frozen")]
    if policy_file is not None:
        own = [f for f in frames if Path(f.filename).resolve() == Path(policy_file).resolve()]
        frames = own or frames
    if frames:
        frame = frames[-1]
        text += f" (at {Path(frame.filename).name}:{frame.lineno}, in {frame.name})"
    return one_line(text)


__all__ = ["MESSAGE_LIMIT", "REPR_LIMIT", "SubmissionRejected", "describe_exception", "one_line", "short_repr"]
