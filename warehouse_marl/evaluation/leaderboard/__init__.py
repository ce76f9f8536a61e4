"""The leaderboard: entry schema and validator, the entry store, the two tracks, ranking, tables and charts.

A leaderboard is a folder (``leaderboard/`` in the repository)::

    README.md             hand-written part, GENERATED_MARKER, then both tracks' generated tables
    chart.png             the paper track's paired differences to STD with 95% confidence intervals
    compute-paper.png     the paper track's score against CPU ms per decision, its Pareto front marked
    compute-lifelong.png  the same for the lifelong track
    entries/NAME.json     the paper track's entries (schema: :mod:`.schema`; leaderboard/README.md)
    lifelong/entries/NAME.json, lifelong/chart.png   the lifelong track's entries and chart
    baselines/            the policy files of the entries that can be re-scored from the repository

Entries are written by ``warehouse-marl submit``
(:mod:`warehouse_marl.evaluation.submission`); this package only reads them.
Every entry is checked against the schema by a hand-written validator
(:func:`validate_entry`) before anything is rendered, and the checks go past
types: the entry's track must be its folder's, the seeds must be the published
seed set, the means and stds must be those of the per-replication numbers, the
paired differences must agree with the entry's own means, and all entries of a
track must share one STD baseline. So a hand-edited or stale entry is refused
with a message naming the file and the field, rather than shown.

Ranking (documented in ``leaderboard/README.md``; :func:`rank_track`): an
entry's **score** is the mean, over its track's scenarios, of its mean on the
scenario's primary measure relative to STD's on the same seeds (paper:
makespan, entry / STD; lifelong: mean flow time, entry / STD, or throughput,
STD / entry). Lower is better; STD scores 1.000. The tables also show each
entry's look-ahead, compute per decision and, where bounds exist, the gap
closed.

The modules, each importing only those before it:

- :mod:`.schema`: :data:`SCHEMA_VERSION`, the field tuples, :class:`EntryError`, :func:`validate_entry`.
- :mod:`.store`: reading entries (:func:`load_entry`, :func:`load_entries`),
  :func:`check_compatible`, :class:`LeaderboardError`.
- :mod:`.ranking`: the paper-only :func:`rank`, :func:`relative_makespan`, :func:`lower_bounds`,
  :func:`best_known_means`, :func:`entry_gap_closed`, :func:`format_lookahead`.
- :mod:`.tracks`: :data:`TRACKS`, :data:`TRACK_SCENARIOS`, :func:`track_dir`, :func:`load_track`,
  :func:`rank_track`, :func:`track_bound_rows`, :func:`policy_committed`.
- :mod:`.pareto`: :func:`pareto_front`.
- :mod:`.tables`: :func:`render_markdown`, :func:`render_track_markdown`, :func:`render_text`.
- :mod:`.chart`: :func:`render_chart`, :func:`render_compute_chart` (matplotlib, imported when a chart is drawn).
- :mod:`.readme`: :data:`GENERATED_MARKER`, :func:`readme_text`, :func:`board_files`, :func:`regenerate`.
"""

from warehouse_marl.core.files import atomic_write
from warehouse_marl.evaluation.leaderboard.chart import render_chart, render_compute_chart
from warehouse_marl.evaluation.leaderboard.pareto import pareto_front
from warehouse_marl.evaluation.leaderboard.ranking import (
    best_known_means,
    entry_gap_closed,
    format_lookahead,
    lower_bounds,
    rank,
    relative_makespan,
    scenario_ids_of,
)
from warehouse_marl.evaluation.leaderboard.readme import (
    COMPUTE_CHARTS,
    GENERATED_MARKER,
    LIFELONG_CHART,
    board_files,
    readme_text,
    regenerate,
    write_board_files,
)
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
    iter_entry_json,
    load_entries,
    load_entry,
    write_entry,
)
from warehouse_marl.evaluation.leaderboard.tables import (
    BEST_KNOWN_LABEL,
    BOUND_LABEL,
    LIFELONG_BOUND_LABEL,
    MEASURE_TITLES,
    TRACK_MEASURES,
    TRACK_TITLES,
    UNCOMMITTED_MARK,
    render_markdown,
    render_text,
    render_track_markdown,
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

__all__ = [
    "BEST_KNOWN_LABEL",
    "BOUND_LABEL",
    "COMPUTE_CHARTS",
    "COMPUTE_COLUMNS",
    "CONFIDENCE",
    "DATE_FORMAT",
    "DIFF_FIELDS",
    "GENERATED_MARKER",
    "LIFELONG_BOUND_LABEL",
    "LIFELONG_CHART",
    "LIFELONG_REPLICATION_FIELDS",
    "LIFELONG_SCENARIO_FIELDS",
    "LIMIT_FIELDS",
    "LOOKAHEAD_FIELDS",
    "MEASURE_TITLES",
    "NAME_PATTERN",
    "REPLICATION_FIELDS",
    "SCENARIO_FIELDS",
    "SCHEMA_VERSION",
    "SIMULATOR_FIELDS",
    "SIMULATOR_SCENARIO_FIELDS",
    "TOP_LEVEL_FIELDS",
    "TRACKS",
    "TRACK_FOLDERS",
    "TRACK_MEASURES",
    "TRACK_SCENARIOS",
    "TRACK_TITLES",
    "UNCOMMITTED_MARK",
    "EntryError",
    "LeaderboardError",
    "atomic_write",
    "baseline_files",
    "block_gap_closed",
    "block_measures",
    "block_primary",
    "board_files",
    "check_compatible",
    "entries_dir",
    "entry_gap_closed",
    "entry_path",
    "format_lookahead",
    "higher_is_better",
    "iter_entry_json",
    "load_entries",
    "load_entry",
    "load_track",
    "lower_bounds",
    "best_known_means",
    "pareto_front",
    "policy_committed",
    "primary_ratio",
    "rank",
    "rank_track",
    "readme_text",
    "regenerate",
    "relative_makespan",
    "render_chart",
    "render_compute_chart",
    "render_markdown",
    "render_text",
    "render_track_markdown",
    "replication_fields",
    "scenario_fields",
    "scenario_ids_of",
    "track_bound_rows",
    "track_dir",
    "track_scenario_ids",
    "validate_entry",
    "write_board_files",
    "write_entry",
]
