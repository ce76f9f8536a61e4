"""Plain-text tables for terminals: the one renderer behind every table the command line prints.

Pure Python (no numpy), so any layer can use it. The layout is fixed: columns
two spaces apart, a rule of dashes under the header, no trailing spaces.
``warehouse-marl evaluate``, ``scenarios``, ``submit --check`` and
``leaderboard`` print through :func:`text_table`, so they line up the same way.
"""

from __future__ import annotations

from typing import Sequence

GAP = "  "
"""The space between two columns."""

_JUSTIFY = {"l": str.ljust, "r": str.rjust, "c": str.center}


def text_table(
    header: Sequence[str],
    rows: Sequence[Sequence[str]],
    align: str | None = None,
    groups: Sequence[tuple[str, int]] | None = None,
) -> list[str]:
    """The lines of a text table, each without a trailing newline or trailing spaces.

    Args:
        header: The column titles.
        rows: The cells, one list of strings per row, as many as ``header``.
        align: One letter per column, ``l`` (left), ``r`` (right) or ``c``
            (centre); default: the first column left, the others right.
        groups: An optional line above the header of ``(label, number of
            columns)`` pairs covering the columns left to right; each label is
            centred over its columns (``""`` for none). Where a label is wider
            than its columns, the last of them is widened.

    Returns:
        The group line (if ``groups``), the header, a rule of dashes, then one
        line per row.

    Raises:
        ValueError: ``align`` or ``groups`` does not match the number of columns.
    """
    n = len(header)
    if align is None:
        align = "l" + "r" * (n - 1)
    if len(align) != n or set(align) - set(_JUSTIFY):
        raise ValueError(f"align must be {n} letters of l, r, c; got {align!r}")
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(n)]
    out = []
    if groups is not None:
        if sum(span for _, span in groups) != n or any(span < 1 for _, span in groups):
            raise ValueError(f"groups must cover the {n} columns, got spans {[span for _, span in groups]}")
        cells, start = [], 0
        for label, span in groups:
            width = sum(widths[start : start + span]) + len(GAP) * (span - 1)
            if len(label) > width:
                widths[start + span - 1] += len(label) - width
                width = len(label)
            cells.append(label.center(width))
            start += span
        out.append(GAP.join(cells).rstrip())

    def line(row: Sequence[str]) -> str:
        return GAP.join(_JUSTIFY[a](c, w) for a, c, w in zip(align, row, widths)).rstrip()

    out.append(line(header))
    out.append(GAP.join("-" * w for w in widths))
    out += [line(row) for row in rows]
    return out


__all__ = ["GAP", "text_table"]
