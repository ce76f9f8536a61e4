"""A submission's policy file: checking its path, reading its bytes, importing it for its ``make_policy``.

A submission is a Python file that defines ``make_policy(weights_path)``
(``leaderboard/README.md`` documents the contract). The parent only checks the
path and reads the bytes (:func:`read_policy_files`), once, so that what is
hashed is what runs; a worker imports its own copy of those bytes
(:func:`load_policy_factory`), the only place the file's code runs.
"""

from __future__ import annotations

import importlib.util
import inspect
import sys
from pathlib import Path
from typing import Callable

from warehouse_marl.evaluation.rejection import SubmissionRejected, describe_exception, short_repr

FACTORY_NAME = "make_policy"
"""The function a submission file must define: ``make_policy(weights_path) -> policy``."""

MODULE_NAME = "warehouse_marl_submission"
"""The module name a submission file is imported under in a worker."""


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


__all__ = ["FACTORY_NAME", "MODULE_NAME", "check_policy_path", "load_policy_factory", "read_policy_files"]
