"""The leaderboard entry's schema and its validator.

An entry (``leaderboard/entries/NAME.json``) is checked by a hand-written
validator, :func:`validate_entry`, and the checks go past types: the seeds must
be the published seed set, the means and stds must be those of the
per-replication numbers, and the paired differences must agree with the
entry's own means. So a hand-edited or stale entry is refused with a message
naming the file and the field, rather than shown. The field tuples here are
also the order in which :mod:`warehouse_marl.evaluation.submission` writes an
entry.
"""

from __future__ import annotations

import json
import math
import re
from datetime import datetime
from typing import Sequence

from warehouse_marl.core.config import is_int
from warehouse_marl.core.scenarios import TRACKS, get_scenario, scenario_ids
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.evaluation.compute import COMPUTE_FIELDS
from warehouse_marl.evaluation.runner import LIFELONG_MEASURES, MEASURES, forks_per_decision
from warehouse_marl.evaluation.stats import summarize

SCHEMA_VERSION = 4
"""The version of the entry JSON schema written and accepted here.

2 added ``lookahead`` and per-replication forks; 3 added ``simulator`` (the
package version and each scenario's map and rules hashes that produced the
numbers); 4 added ``track`` (the entry's) and each scenario's ``compute`` (the
policy's CPU and wall milliseconds per decision, measured by the harness), and
lifelong entries are checked by the same validator.
"""

NAME_PATTERN = re.compile(r"^[a-z0-9][a-z0-9._-]{0,63}$")
"""Entry names: lowercase letters, digits, ``.``, ``_``, ``-``; 1 to 64 characters; no leading ``.`` or ``-``."""

CONFIDENCE = 0.95
"""The confidence level of every interval on the leaderboard."""

DATE_FORMAT = "%Y-%m-%dT%H:%M:%SZ"
"""An entry's ``date``: UTC, ISO 8601, to the second."""

_HEX64 = re.compile(r"^[0-9a-f]{64}$")
_SCENARIO_ID = re.compile(r"^[A-Za-z0-9_.]+(-[A-Za-z0-9_.]+)*-v[0-9]+$")
_REL_TOL = 1e-9

TOP_LEVEL_FIELDS = (
    "schema_version", "track", "name", "policy_file", "policy_sha256", "weights_file", "weights_sha256",
    "package_version", "simulator", "seed_set", "replications", "date", "wall_time_s", "workers", "limits",
    "lookahead", "scenarios",
)
"""The keys of an entry, in the order they are written."""

SCENARIO_FIELDS = ("map_sha256", "truncated", "lookahead", "compute", "metrics", "per_replication", "vs_std")
"""The keys of a paper scenario's ``scenarios[ID]``, in the order they are written."""

LIFELONG_SCENARIO_FIELDS = ("track", "primary", *SCENARIO_FIELDS)
"""The keys of a lifelong scenario's ``scenarios[ID]``: its ``track`` (``"lifelong"``) and ``primary`` measure
first, then those of :data:`SCENARIO_FIELDS`."""

REPLICATION_FIELDS = ("seed", *MEASURES, "forks", "decisions")
"""The keys of one ``per_replication`` item of a paper scenario (as ``warehouse-marl evaluate --json`` gives
them)."""

LIFELONG_REPLICATION_FIELDS = ("seed", *MEASURES, *LIFELONG_MEASURES, "arrivals", "deliveries", "forks", "decisions")
"""The keys of one ``per_replication`` item of a lifelong scenario: the paper's measures, the lifelong ones, the
tasks that arrived and were delivered in the measured window, forks and decisions."""

_INTEGER_FIELDS = frozenset(("seed", "traffic", "distance", "makespan", "backlog", "lost_steps", "arrivals",
                             "deliveries", "forks", "decisions"))
# Every other replication field is a number >= 0, or null where it is undefined (mft with nothing delivered, a
# flow time with no task in the window).

SIMULATOR_FIELDS = ("package_version", "scenarios")
"""The keys of ``simulator``; ``simulator.scenarios[ID]`` has :data:`SIMULATOR_SCENARIO_FIELDS`."""

SIMULATOR_SCENARIO_FIELDS = ("map_sha256", "config_sha256")
"""The keys of ``simulator.scenarios[ID]``: the map's bytes and the rules and fleet (``Scenario.config_sha256``)."""

LOOKAHEAD_FIELDS = ("forks", "decisions", "forks_per_decision")
"""The keys of ``lookahead`` (the entry's, over every scenario) and of ``scenarios[ID].lookahead``."""

DIFF_FIELDS = ("std_mean", "n", "mean", "std", "percent", "ci_low", "ci_high", "confidence")
"""The keys of ``vs_std[MEASURE]``: STD's mean, then :class:`~warehouse_marl.evaluation.stats.PairedDifference`."""

LIMIT_FIELDS = ("decision_s", "setup_s", "total_s")
"""The keys of ``limits``."""

TRACK_FOLDERS = {"paper": "", "lifelong": "lifelong"}
"""Where each track's entries live inside a leaderboard folder: ``<folder>/entries/NAME.json``."""


def scenario_fields(lifelong: bool) -> tuple[str, ...]:
    """The keys of ``scenarios[ID]``: :data:`LIFELONG_SCENARIO_FIELDS` or :data:`SCENARIO_FIELDS`."""
    return LIFELONG_SCENARIO_FIELDS if lifelong else SCENARIO_FIELDS


def replication_fields(lifelong: bool) -> tuple[str, ...]:
    """The keys of one ``per_replication`` item: :data:`LIFELONG_REPLICATION_FIELDS` or :data:`REPLICATION_FIELDS`."""
    return LIFELONG_REPLICATION_FIELDS if lifelong else REPLICATION_FIELDS


def block_measures(block: dict) -> tuple[str, ...]:
    """The measures summarised in a scenario block (``metrics`` and ``vs_std``): the paper's, and for a lifelong
    block (one with ``track``) the lifelong ones after them."""
    return MEASURES + LIFELONG_MEASURES if block.get("track") == "lifelong" else MEASURES


def block_primary(block: dict) -> str:
    """The measure a scenario block is ranked by: its ``primary`` (lifelong), else ``"makespan"``."""
    return block.get("primary", "makespan")


class EntryError(ValueError):
    """An entry (or the set of entries) does not match the schema; the message names the file and the field."""


def _fail(source: str, field: str, problem: str) -> EntryError:
    return EntryError(f"{source}: field {field}: {problem}")


def _is_num(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _close(a: float, b: float, scale: float = 1.0) -> bool:
    return abs(a - b) <= _REL_TOL * max(1.0, abs(a), abs(b), abs(scale))


def _keys(source: str, field: str, value, expected: Sequence[str]) -> None:
    if not isinstance(value, dict):
        raise _fail(source, field, f"expected an object with keys {', '.join(expected)}, got {_kind(value)}")
    missing = [k for k in expected if k not in value]
    if missing:
        raise _fail(source, f"{field}.{missing[0]}" if field else missing[0], "missing")
    extra = [k for k in value if k not in expected]
    if extra:
        prefix = f"{field}." if field else ""
        raise _fail(source, f"{prefix}{extra[0]}", f"unknown field (allowed: {', '.join(expected)})")


def _kind(value) -> str:
    if value is None:
        return "null"
    text = json.dumps(value) if isinstance(value, (str, int, float, bool)) else type(value).__name__
    return text if len(text) <= 60 else text[:57] + "..."


def _want(source: str, field: str, ok: bool, what: str, value) -> None:
    if not ok:
        raise _fail(source, field, f"expected {what}, got {_kind(value)}")


def validate_entry(data, source: str = "<entry>", registry_check: bool = True, track: str | None = None) -> dict:
    """Check an entry against the schema (``leaderboard/README.md``, "Entry schema").

    Beyond types and ranges it checks that the entry is internally consistent:
    the seeds are the first ``replications`` of the published seed set, the
    means and stds are those of the per-replication numbers, each paired
    difference agrees with STD's mean minus the entry's mean, and each
    scenario's ``compute`` counts that scenario's decisions. Every scenario
    must be of the entry's ``track`` (a lifelong scenario's block carries
    ``track`` and ``primary`` and the lifelong measures). With
    ``registry_check``, a scenario that is registered must have the same map
    sha256 as the entry (a changed map makes an entry stale).

    Args:
        data: The parsed JSON.
        source: The file, for messages.
        registry_check: Compare map hashes with the scenario registry.
        track: The track of the folder the entry was read from (``None``: any); the entry's must be it.

    Returns:
        ``data``, unchanged.

    Raises:
        EntryError: The first problem found, naming ``source`` and the field.
    """
    if isinstance(data, dict) and "schema_version" in data:  # first: another version has other fields
        version = data["schema_version"]
        older = is_int(version) and version < SCHEMA_VERSION
        _want(source, "schema_version", is_int(version) and version == SCHEMA_VERSION,
              f"{SCHEMA_VERSION}" + (" (the entry was written by an older version: score it again)" if older else ""),
              version)
    _keys(source, "", data, TOP_LEVEL_FIELDS)
    entry_track = data["track"]
    _want(source, "track", entry_track in TRACKS, " or ".join(f'"{t}"' for t in TRACKS), entry_track)
    if track is not None and entry_track != track:
        where = f"{TRACK_FOLDERS[track]}/entries/" if TRACK_FOLDERS.get(track) else "entries/"
        raise _fail(source, "track", f"{entry_track!r} is not the track of the folder it was read from "
                                     f"({track!r}: {where}); move the entry to its track's folder")
    name = data["name"]
    _want(source, "name", isinstance(name, str) and bool(NAME_PATTERN.match(name)),
          "a name of lowercase letters, digits, '.', '_', '-' (1-64 characters, starting with a letter or digit)",
          name)
    _want(source, "policy_file", isinstance(data["policy_file"], str) and bool(data["policy_file"]),
          "the policy file's name", data["policy_file"])
    _want(source, "policy_sha256", isinstance(data["policy_sha256"], str) and bool(_HEX64.match(data["policy_sha256"])),
          "64 lowercase hex digits", data["policy_sha256"])
    weights, weights_sha = data["weights_file"], data["weights_sha256"]
    _want(source, "weights_file", weights is None or (isinstance(weights, str) and bool(weights)),
          "null or the weights file's name", weights)
    if weights is None:
        _want(source, "weights_sha256", weights_sha is None, "null (weights_file is null)", weights_sha)
    else:
        _want(source, "weights_sha256", isinstance(weights_sha, str) and bool(_HEX64.match(weights_sha)),
              "64 lowercase hex digits", weights_sha)
    _want(source, "package_version", isinstance(data["package_version"], str) and bool(data["package_version"]),
          "a version string", data["package_version"])
    seed_set = data["seed_set"]
    _want(source, "seed_set", seed_set == "official", "\"official\" (entries are scored on the official seeds)",
          seed_set)
    n = data["replications"]
    _want(source, "replications", is_int(n) and n >= 1, "an integer >= 1", n)
    date = data["date"]
    ok = isinstance(date, str)
    if ok:
        try:
            datetime.strptime(date, DATE_FORMAT)
        except ValueError:
            ok = False
    _want(source, "date", ok, "a UTC date like \"2025-01-31T12:00:00Z\"", date)
    _want(source, "wall_time_s", _is_num(data["wall_time_s"]) and data["wall_time_s"] >= 0, "a number >= 0",
          data["wall_time_s"])
    _want(source, "workers", is_int(data["workers"]) and data["workers"] >= 1, "an integer >= 1", data["workers"])
    _keys(source, "limits", data["limits"], LIMIT_FIELDS)
    for key in LIMIT_FIELDS:
        value = data["limits"][key]
        _want(source, f"limits.{key}", _is_num(value) and value > 0, "a number of seconds > 0", value)
    scenarios = data["scenarios"]
    _want(source, "scenarios", isinstance(scenarios, dict) and bool(scenarios),
          "an object with one key per scenario id", scenarios)
    for sid, block in scenarios.items():
        _validate_scenario(source, sid, block, n, seed_set, registry_check, entry_track)
    _validate_simulator(source, data["simulator"], data["package_version"], scenarios, registry_check)
    blocks = [block["lookahead"] for block in scenarios.values()]
    _validate_lookahead(source, "lookahead", data["lookahead"], sum(b["forks"] for b in blocks),
                        sum(b["decisions"] for b in blocks), "scenarios.*.lookahead")
    return data


def _validate_simulator(source: str, value, package_version: str, scenarios: dict, registry_check: bool) -> None:
    """``simulator``: the package and, per scenario, the map and rules the numbers came from."""
    _keys(source, "simulator", value, SIMULATOR_FIELDS)
    _want(source, "simulator.package_version", value["package_version"] == package_version,
          f"{package_version!r} (the entry's package_version)", value["package_version"])
    _keys(source, "simulator.scenarios", value["scenarios"], list(scenarios))
    for sid, hashes in value["scenarios"].items():
        field = f"simulator.scenarios.{sid}"
        _keys(source, field, hashes, SIMULATOR_SCENARIO_FIELDS)
        for key in SIMULATOR_SCENARIO_FIELDS:
            _want(source, f"{field}.{key}", isinstance(hashes[key], str) and bool(_HEX64.match(hashes[key])),
                  "64 lowercase hex digits", hashes[key])
        if hashes["map_sha256"] != scenarios[sid]["map_sha256"]:
            raise _fail(source, f"{field}.map_sha256", f"is not scenarios.{sid}.map_sha256")
        if registry_check:
            registered = _registered(sid)
            if registered is not None and registered.config_sha256 != hashes["config_sha256"]:
                raise _fail(source, f"{field}.config_sha256",
                            f"{hashes['config_sha256'][:12]}... is not the rules of the registered {sid} "
                            f"({registered.config_sha256[:12]}...); the entry is stale and must be scored again")


def _validate_lookahead(source: str, field: str, value, forks: int, decisions: int, parts: str) -> None:
    """A ``lookahead`` object: integer counts equal to the sums over ``parts``, and their ratio."""
    _keys(source, field, value, LOOKAHEAD_FIELDS)
    for key, want in (("forks", forks), ("decisions", decisions)):
        got = value[key]
        _want(source, f"{field}.{key}", is_int(got) and got >= 0, "an integer >= 0", got)
        if got != want:
            raise _fail(source, f"{field}.{key}", f"{got} is not the sum of {parts}.{key} ({want})")
    ratio = value["forks_per_decision"]
    _want(source, f"{field}.forks_per_decision", _is_num(ratio) and ratio >= 0, "a number >= 0", ratio)
    want = forks_per_decision(forks, decisions)
    if not _close(ratio, want):
        raise _fail(source, f"{field}.forks_per_decision", f"{ratio!r} is not forks / decisions ({want!r})")


def _scenario_track(sid: str, block) -> str:
    """A scenario's track: the registered scenario's, else ``"lifelong"`` for a block that says so, else paper."""
    registered = _registered(sid)
    if registered is not None:
        return registered.track
    return "lifelong" if isinstance(block, dict) and block.get("track") == "lifelong" else "paper"


def _validate_scenario(source: str, sid: str, block, n: int, seed_set: str, registry_check: bool,
                       entry_track: str = "paper") -> None:
    base = f"scenarios.{sid}"
    if not _SCENARIO_ID.match(sid):
        raise _fail(source, base, "the key must be a versioned scenario id such as \"S2A4-v0\"")
    track = _scenario_track(sid, block)
    if track != entry_track:
        raise _fail(source, base, f"a scenario of the {track} track, in an entry of the {entry_track} track; "
                                  "each track's entries hold its own scenarios only")
    lifelong = track == "lifelong"
    _keys(source, base, block, scenario_fields(lifelong))
    if lifelong:
        _validate_lifelong_header(source, sid, block)
    sha = block["map_sha256"]
    _want(source, f"{base}.map_sha256", isinstance(sha, str) and bool(_HEX64.match(sha)), "64 lowercase hex digits",
          sha)
    if registry_check:
        registered = _registered(sid)
        if registered is not None and registered.map_sha256 is not None and registered.map_sha256 != sha:
            raise _fail(source, f"{base}.map_sha256",
                        f"{sha[:12]}... is not the map of the registered {sid} ({registered.map_sha256[:12]}...); "
                        "the entry is stale and must be scored again")
    truncated = block["truncated"]
    _want(source, f"{base}.truncated", is_int(truncated) and 0 <= truncated <= n, f"an integer in 0..{n}", truncated)

    reps = block["per_replication"]
    _want(source, f"{base}.per_replication", isinstance(reps, list) and len(reps) == n,
          f"a list of {n} replications (the entry's replications)", reps if not isinstance(reps, list) else
          f"a list of {len(reps)}")
    fields = replication_fields(lifelong)
    for i, rep in enumerate(reps):
        field = f"{base}.per_replication[{i}]"
        _keys(source, field, rep, fields)
        for key in fields:
            value = rep[key]
            if key in _INTEGER_FIELDS:
                _want(source, f"{field}.{key}", is_int(value) and value >= 0, "an integer >= 0", value)
            else:
                _want(source, f"{field}.{key}", value is None or (_is_num(value) and value >= 0),
                      "a number >= 0, or null (nothing delivered)", value)
    expected = list(seeds_for(sid, seed_set, n))
    for i, (rep, seed) in enumerate(zip(reps, expected)):
        if rep["seed"] != seed:
            raise _fail(source, f"{base}.per_replication[{i}].seed",
                        f"{rep['seed']} is not seed {i + 1} of the {seed_set!r} seed set of {sid} ({seed})")
    _validate_lookahead(source, f"{base}.lookahead", block["lookahead"], sum(r["forks"] for r in reps),
                        sum(r["decisions"] for r in reps), "per_replication[*]")
    _validate_compute(source, f"{base}.compute", block["compute"], block["lookahead"]["decisions"])

    measures = block_measures(block)
    metrics = block["metrics"]
    _keys(source, f"{base}.metrics", metrics, measures)
    for m in measures:
        field = f"{base}.metrics.{m}"
        _keys(source, field, metrics[m], ("mean", "std"))
        values = [rep[m] for rep in reps]
        if any(v is None for v in values):
            want = {"mean": None, "std": None}
        else:
            want = summarize(values)
        for key in ("mean", "std"):
            got = metrics[m][key]
            if want[key] is None:
                _want(source, f"{field}.{key}", got is None, "null (a replication's value is null)", got)
                continue
            _want(source, f"{field}.{key}", _is_num(got), "a number", got)
            if not _close(got, want[key]):
                raise _fail(source, f"{field}.{key}",
                            f"{got!r} is not the {key} of per_replication[*].{m} ({want[key]!r})")

    diffs = block["vs_std"]
    _keys(source, f"{base}.vs_std", diffs, measures)
    for m in measures:
        field = f"{base}.vs_std.{m}"
        d = diffs[m]
        _keys(source, field, d, DIFF_FIELDS)
        _want(source, f"{field}.n", is_int(d["n"]) and d["n"] == n, f"{n} (the entry's replications)", d["n"])
        _want(source, f"{field}.confidence", d["confidence"] == CONFIDENCE, f"{CONFIDENCE}", d["confidence"])
        for key in ("std_mean", "mean", "std", "percent", "ci_low", "ci_high"):
            _want(source, f"{field}.{key}", d[key] is None or _is_num(d[key]), "a number or null", d[key])
        own = metrics[m]["mean"]
        if d["std_mean"] is not None and own is not None:
            _want(source, f"{field}.mean", d["mean"] is not None, "a number (both means are numbers)", d["mean"])
            if not _close(d["mean"], d["std_mean"] - own, d["std_mean"]):
                raise _fail(source, f"{field}.mean",
                            f"{d['mean']!r} is not std_mean - metrics.{m}.mean ({d['std_mean'] - own!r})")
        if d["std"] is not None:
            _want(source, f"{field}.std", d["std"] >= 0, "a number >= 0", d["std"])
        if None not in (d["ci_low"], d["ci_high"], d["mean"]) and not d["ci_low"] <= d["mean"] <= d["ci_high"]:
            raise _fail(source, f"{field}.ci_low", f"[{d['ci_low']}, {d['ci_high']}] does not contain mean {d['mean']}")
        if None not in (d["percent"], d["mean"], d["std_mean"]) and d["std_mean"] != 0:
            if not _close(d["percent"], 100.0 * d["mean"] / d["std_mean"]):
                raise _fail(source, f"{field}.percent", f"{d['percent']!r} is not 100 * mean / std_mean")


def _validate_lifelong_header(source: str, sid: str, block: dict) -> None:
    """A lifelong block's ``track`` and ``primary`` (the registered scenario's primary measure, where registered)."""
    base = f"scenarios.{sid}"
    _want(source, f"{base}.track", block["track"] == "lifelong", '"lifelong"', block["track"])
    registered = _registered(sid)
    if registered is not None:
        want = registered.primary
        _want(source, f"{base}.primary", block["primary"] == want, f'"{want}" (the primary measure of {sid})',
              block["primary"])
    else:
        _want(source, f"{base}.primary", block["primary"] in ("flow_mean", "throughput"),
              '"flow_mean" or "throughput"', block["primary"])


def _validate_compute(source: str, field: str, value, decisions: int) -> None:
    """A ``compute`` object: the scenario's decisions, and per clock a median no larger than its 99th percentile."""
    _keys(source, field, value, COMPUTE_FIELDS)
    got = value["decisions"]
    _want(source, f"{field}.decisions", is_int(got) and got >= 0, "an integer >= 0", got)
    if got != decisions:
        raise _fail(source, f"{field}.decisions", f"{got} is not the scenario's lookahead.decisions ({decisions})")
    for key in COMPUTE_FIELDS[1:]:
        _want(source, f"{field}.{key}", _is_num(value[key]) and value[key] >= 0, "a number of milliseconds >= 0",
              value[key])
    for clock in ("cpu", "wall"):
        median, p99 = value[f"{clock}_ms_median"], value[f"{clock}_ms_p99"]
        if median > p99:
            raise _fail(source, f"{field}.{clock}_ms_median", f"{median!r} is above {clock}_ms_p99 ({p99!r})")


def _registered(sid: str):
    """The registered scenario with exactly this id, or ``None``."""
    return get_scenario(sid) if sid in scenario_ids(None) else None
