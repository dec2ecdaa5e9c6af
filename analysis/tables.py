"""Plain-text tables and summary statistics for benchmark and run reports."""

from __future__ import annotations

from collections.abc import Sequence

from fleet.operations.stats import percentile

__all__ = ["markdown_table", "percentile"]


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub-flavoured Markdown table.

    >>> print(markdown_table(["n", "t"], [[1, "2 ms"]]))
    | n | t |
    |---|---|
    | 1 | 2 ms |
    """
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join("" if c is None else str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)
