"""The leaderboard as a static web site: ``warehouse-marl leaderboard --html DIR`` (docs/site.md).

Pages (all links relative, so the site works from ``file://`` and any static host; no scripts beyond a few lines
that sort tables, nothing fetched):

- ``index.html``: both tracks, a sortable table each, the compute chart and the paired-difference chart.
- ``entries/<track>/<name>.html``: an entry's per-scenario table with intervals, a per-seed scatter against STD,
  its look-ahead and compute, its policy file, and a replay GIF of one fixed seed.
- ``scenarios/<id>.html``: the map, the rules, STD's mean and the bound, and that scenario's entries.

Modules: :mod:`.build` (:func:`build_site`), :mod:`.pages` (the Jinja2 templates in ``templates/``),
:mod:`.plots` (matplotlib pictures and STD's per-seed rows), :mod:`.replays` (replay GIFs), :mod:`.cache`.
"""

from warehouse_marl.evaluation.site.build import MARKER, SiteError, SiteResult, build_site, check_target

__all__ = ["MARKER", "SiteError", "SiteResult", "build_site", "check_target"]
