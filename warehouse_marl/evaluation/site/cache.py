"""The site's cache: replay GIFs and STD's per-seed rows, kept between builds under the user's cache folder.

Each item is a file named by the sha256 of what it depends on (:func:`cache_key`), so a changed policy file,
weights file, scenario, seed or package version misses the cache instead of showing stale pictures.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Callable

from warehouse_marl._version import __version__


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/warehouse_marl`` (``~/.cache/warehouse_marl`` when the variable is unset or empty)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "warehouse_marl"


def cache_key(*parts) -> str:
    """The sha256 of ``parts`` (JSON-encoded) and the package version: an item's file name."""
    text = json.dumps([__version__, *parts], sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def cached(folder: Path | None, name: str, make: Callable[[], bytes]) -> bytes:
    """``folder/name``'s bytes if the file exists, else ``make()``, stored there (atomically) before returning.

    ``folder`` ``None``: no cache; ``make()`` every time. A cache folder that cannot be written is not an error:
    the bytes are returned all the same.
    """
    path = None if folder is None else Path(folder) / name
    if path is not None and path.is_file():
        return path.read_bytes()
    data = make()
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
            tmp.write_bytes(data)
            tmp.replace(path)
        except OSError:
            pass
    return data


__all__ = ["cache_key", "cached", "default_cache_dir"]
