"""Writing files whole or not at all (leaderboard entries and tables, the shipped bounds, model checkpoints)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path


def atomic_write(path: str | Path, chunks: bytes | str | Iterable[bytes | str]) -> Path:
    """Write a file so that readers see the old content or the new, never a part.

    The chunks go to a temporary file in the same folder, which is flushed,
    synced and then renamed over ``path`` (``os.replace`` is atomic on POSIX
    and Windows). If anything fails, even midway through the chunks, the
    temporary file is removed and ``path`` is left as it was.

    Args:
        path: The file to write; its folder must exist.
        chunks: The content, whole or as an iterable of pieces (``str`` is UTF-8).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    if isinstance(chunks, (bytes, str)):
        chunks = [chunks]
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            for chunk in chunks:
                f.write(chunk.encode("utf-8") if isinstance(chunk, str) else chunk)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


__all__ = ["atomic_write"]
