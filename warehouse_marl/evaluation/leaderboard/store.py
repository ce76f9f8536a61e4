"""Reading and writing a leaderboard folder: entry files, validated on read, and written atomically.

A leaderboard is a folder (``leaderboard/`` in the repository)::

    README.md          hand-written part, GENERATED_MARKER, then generated tables
    chart.png          paired differences to STD with 95% confidence intervals
    entries/NAME.json  one scored submission each (schema: :mod:`.schema`)

Every entry is validated (:func:`~.schema.validate_entry`) when it is read, and
the entries of a folder must share one seed set and one STD baseline
(:func:`check_compatible`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterator, Sequence

from warehouse_marl.core.files import atomic_write
from warehouse_marl.evaluation.leaderboard.schema import EntryError, _close, _fail, block_measures, validate_entry


class LeaderboardError(ValueError):
    """The leaderboard folder cannot be read or rendered (e.g. entries that do not share one baseline)."""


def entries_dir(directory: str | Path) -> Path:
    """The ``entries/`` folder of a leaderboard folder."""
    return Path(directory) / "entries"


def entry_path(directory: str | Path, name: str) -> Path:
    """Where entry ``name`` lives: ``DIRECTORY/entries/NAME.json``."""
    return entries_dir(directory) / f"{name}.json"


def load_entry(path: str | Path, registry_check: bool = True, track: str | None = None) -> dict:
    """Read and validate one entry file; its ``name`` must be the file's stem, its ``track`` ``track`` if given.

    Raises:
        EntryError: Not valid JSON (with line and column), or not the schema.
    """
    path = Path(path)
    source = str(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise EntryError(f"{source}: not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}") from None
    except ValueError as exc:
        raise EntryError(f"{source}: not valid JSON: {exc}") from None
    validate_entry(data, source, registry_check, track)
    if data["name"] != path.stem:
        raise _fail(source, "name", f"{data['name']!r} is not the file's name ({path.stem!r})")
    return data


def _no_constant(text: str):
    raise ValueError(f"{text} is not allowed (JSON has no NaN or infinity; use null)")


def load_entries(directory: str | Path, registry_check: bool = True, track: str | None = "paper") -> list[dict]:
    """Every entry of a track's folder (``DIRECTORY/entries/*.json``), validated, sorted by name.

    ``track``: the folder's track, which every entry's must be (``None``: not checked). Also checks
    that the entries can share a table: one track, the same seed set and
    number of replications, and, per scenario, the same STD baseline (entries
    scored by different simulator versions disagree there).

    Raises:
        EntryError: An entry does not match the schema.
        LeaderboardError: Entries that cannot share a table.
    """
    folder = entries_dir(directory)
    paths = sorted(folder.glob("*.json")) if folder.is_dir() else []
    entries = [load_entry(p, registry_check, track) for p in paths]
    check_compatible(entries, [str(p) for p in paths])
    return entries


def check_compatible(entries: Sequence[dict], sources: Sequence[str] | None = None) -> None:
    """Raise :class:`LeaderboardError` if the entries cannot share one table (see :func:`load_entries`)."""
    sources = list(sources) if sources is not None else [f"entry {e['name']!r}" for e in entries]
    if not entries:
        return
    first, first_src = entries[0], sources[0]
    for entry, src in zip(entries[1:], sources[1:]):
        if entry.get("track") != first.get("track"):
            raise LeaderboardError(f"{src}: field track: {entry.get('track')!r} differs from {first_src}'s "
                                   f"{first.get('track')!r}; a table holds one track's entries")
        for key in ("seed_set", "replications"):
            if entry[key] != first[key]:
                raise LeaderboardError(
                    f"{src}: field {key}: {entry[key]!r} differs from {first_src}'s {first[key]!r}; "
                    "entries in one table must be scored on the same seeds"
                )
    baseline: dict[tuple[str, str], tuple[float | None, str]] = {}
    for entry, src in zip(entries, sources):
        for sid, block in entry["scenarios"].items():
            for m in block_measures(block):
                value = block["vs_std"][m]["std_mean"]
                key = (sid, m)
                if key not in baseline:
                    baseline[key] = (value, src)
                    continue
                other, other_src = baseline[key]
                same = (value is None and other is None) or (
                    value is not None and other is not None and _close(value, other)
                )
                if not same:
                    raise LeaderboardError(
                        f"{src}: field scenarios.{sid}.vs_std.{m}.std_mean: {value!r} differs from {other_src}'s "
                        f"{other!r}; the entries were scored by different simulator versions: score them again"
                    )


def iter_entry_json(entry: dict) -> Iterator[str]:
    """The entry as JSON text, in pieces: two-space indents, one line per replication and per leaf object.

    Raises:
        ValueError: A NaN or infinite number (JSON has none), at the point it is reached.
    """
    import json

    def leafy(value) -> bool:
        if isinstance(value, dict):
            return all(not isinstance(v, (dict, list)) for v in value.values())
        if isinstance(value, list):
            return all(not isinstance(v, (dict, list)) for v in value)
        return True

    def walk(value, pad: str) -> Iterator[str]:
        if leafy(value):
            yield json.dumps(value, allow_nan=False)
            return
        inner = pad + "  "
        items = list(value.items()) if isinstance(value, dict) else list(enumerate(value))
        yield "{\n" if isinstance(value, dict) else "[\n"
        for i, (key, item) in enumerate(items):
            yield inner + (json.dumps(key) + ": " if isinstance(value, dict) else "")
            yield from walk(item, inner)
            yield ",\n" if i < len(items) - 1 else "\n"
        yield pad + ("}" if isinstance(value, dict) else "]")

    yield from walk(entry, "")
    yield "\n"


def write_entry(entry: dict, path: str | Path) -> Path:
    """Write an entry atomically: a crash or an error midway leaves no partial file (and any old one intact)."""
    return atomic_write(path, iter_entry_json(entry))
