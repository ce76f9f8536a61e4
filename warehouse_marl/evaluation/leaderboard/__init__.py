"""The leaderboard: entry schema and validator, the entry store, ranking, tables and chart.

A leaderboard is a folder (``leaderboard/`` in the repository)::

    README.md          hand-written part, GENERATED_MARKER, then generated tables
    chart.png          paired differences to STD with 95% confidence intervals
    entries/NAME.json  one scored submission each (schema: :mod:`.schema`; leaderboard/README.md)

Entries are written by ``warehouse-marl submit``
(:mod:`warehouse_marl.evaluation.submission`); this package only reads them.
Every entry is checked against the schema by a hand-written validator
(:func:`validate_entry`) before anything is rendered, and the checks go past
types: the seeds must be the published seed set, the means and stds must be
those of the per-replication numbers, the paired differences must agree with
the entry's own means, and all entries must share one STD baseline. So a
hand-edited or stale entry is refused with a message naming the file and the
field, rather than shown.

Ranking (documented in ``leaderboard/README.md``): an entry's **score** is the
mean, over the scenarios, of its mean makespan divided by STD's mean makespan
on the same seeds. Lower is better; STD scores 1.000. The tables also show each
entry's look-ahead and, where lower bounds are shipped, the gap closed
(:mod:`.ranking`).

The modules, each importing only those before it:

- :mod:`.schema`: :data:`SCHEMA_VERSION`, the field tuples, :class:`EntryError`, :func:`validate_entry`.
- :mod:`.store`: reading entries (:func:`load_entry`, :func:`load_entries`),
  :func:`check_compatible`, :class:`LeaderboardError`.
- :mod:`.ranking`: :func:`rank`, :func:`relative_makespan`, :func:`lower_bounds`, :func:`entry_gap_closed`,
  :func:`format_lookahead`.
- :mod:`.tables`: :func:`render_markdown`, :func:`render_text`.
- :mod:`.chart`: :func:`render_chart` (matplotlib, imported when a chart is drawn).
- :mod:`.readme`: :data:`GENERATED_MARKER`, :func:`readme_text`, :func:`regenerate`.
"""

from warehouse_marl.core.files import atomic_write
from warehouse_marl.evaluation.leaderboard.chart import render_chart, render_compute_chart
from warehouse_marl.evaluation.leaderboard.ranking import (
    entry_gap_closed,
    format_lookahead,
    lower_bounds,
    rank,
    relative_makespan,
    scenario_ids_of,
)
from warehouse_marl.evaluation.leaderboard.pareto import pareto_front
from warehouse_marl.evaluation.leaderboard.readme import GENERATED_MARKER, readme_text, regenerate
from warehouse_marl.evaluation.leaderboard.schema import (
    CONFIDENCE,
    DATE_FORMAT,
    DIFF_FIELDS,
    LIFELONG_REPLICATION_FIELDS,
    LIFELONG_SCENARIO_FIELDS,
    LIMIT_FIELDS,
    LOOKAHEAD_FIELDS,
    NAME_PATTERN,
    REPLICATION_FIELDS,
    SCENARIO_FIELDS,
    SCHEMA_VERSION,
    SIMULATOR_FIELDS,
    SIMULATOR_SCENARIO_FIELDS,
    TOP_LEVEL_FIELDS,
    TRACK_FOLDERS,
    EntryError,
    block_measures,
    block_primary,
    replication_fields,
    scenario_fields,
    validate_entry,
)
from warehouse_marl.evaluation.leaderboard.store import (
    LeaderboardError,
    check_compatible,
    entries_dir,
    entry_path,
    load_entries,
    load_entry,
)
from warehouse_marl.evaluation.leaderboard.tracks import (
    COMPUTE_COLUMNS,
    TRACK_SCENARIOS,
    TRACKS,
    baseline_files,
    block_gap_closed,
    higher_is_better,
    load_track,
    policy_committed,
    primary_ratio,
    rank_track,
    track_bound_rows,
    track_dir,
    track_scenario_ids,
)
from warehouse_marl.evaluation.leaderboard.tables import BOUND_LABEL, MEASURE_TITLES, render_markdown, render_text

__all__ = [
    "BOUND_LABEL", "COMPUTE_COLUMNS", "CONFIDENCE", "DATE_FORMAT", "DIFF_FIELDS", "GENERATED_MARKER",
    "LIFELONG_REPLICATION_FIELDS", "LIFELONG_SCENARIO_FIELDS", "LIMIT_FIELDS",
    "LOOKAHEAD_FIELDS", "MEASURE_TITLES", "NAME_PATTERN", "REPLICATION_FIELDS", "SCENARIO_FIELDS", "SCHEMA_VERSION",
    "SIMULATOR_FIELDS", "SIMULATOR_SCENARIO_FIELDS", "TOP_LEVEL_FIELDS", "TRACKS", "TRACK_FOLDERS",
    "TRACK_SCENARIOS", "EntryError", "LeaderboardError", "atomic_write", "baseline_files", "block_gap_closed",
    "block_measures", "block_primary", "check_compatible", "entries_dir", "entry_gap_closed", "entry_path",
    "format_lookahead", "higher_is_better", "load_entries", "load_entry", "load_track", "lower_bounds",
    "pareto_front", "policy_committed", "primary_ratio", "rank", "rank_track", "readme_text", "regenerate",
    "relative_makespan", "render_chart", "render_compute_chart", "render_markdown", "render_text",
    "replication_fields", "scenario_fields", "scenario_ids_of", "track_bound_rows", "track_dir",
    "track_scenario_ids", "validate_entry",
]
