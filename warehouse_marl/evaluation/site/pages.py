"""The site's pages: Jinja2 templates shipped in the package, filled from plain view dicts.

Every link is relative to the page (``root`` is the way back to the site's top, e.g. ``"../../"`` from
``entries/paper/std.html``), so the site works from ``file://`` and from any static host.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

_TEMPLATE_PACKAGE = __name__.rpartition(".")[0]  # this package: its templates/ ship inside it


@lru_cache(maxsize=1)
def environment():
    """The Jinja2 environment: the package's ``templates/``, HTML autoescaped, undefined names an error."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader(_TEMPLATE_PACKAGE, "templates"),
        autoescape=jinja2.select_autoescape(["html"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    env.filters["num"] = num
    env.filters["sortkey"] = sortkey
    return env


def num(value, digits: int = 2) -> str:
    """A number for a cell: ``digits`` decimals, ``"n/a"`` for ``None`` or NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}f}"


def sortkey(value) -> str:
    """A ``data-sort`` attribute's value: the number, or ``""`` (sorted last) for ``None`` or NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    return repr(float(value))


def root_of(relpath: str) -> str:
    """The relative way from page ``relpath`` back to the site's top: ``""``, ``"../"``, ``"../../"``..."""
    return "../" * relpath.count("/")


def write_page(site: Path, relpath: str, template: str, **context) -> str:
    """Render ``template`` with ``context`` (plus ``root``) into ``site/relpath``; return ``relpath``."""
    html = environment().get_template(template).render(root=root_of(relpath), page=relpath, **context)
    path = Path(site) / relpath
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(html, encoding="utf-8")  # into the build's temporary folder: the whole site moves at once
    return relpath


__all__ = ["environment", "num", "root_of", "sortkey", "write_page"]
