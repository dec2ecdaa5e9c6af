"""The numbered map of a layout, for authoring scenarios (``fleet show``).

Cells are numbered row by row from the top left, 1 to ``rows x cols``: cell ``c`` lies in row
``(c - 1) // cols`` and column ``(c - 1) % cols`` (both from 0). State 0 is the waiting area
above the map, ``rows x cols + 1`` delivery below it. In the text map each cell shows its number
and a mark: ``S`` a start cell (robots enter there from the waiting area), ``G`` a goal cell
(they leave there to delivery), ``B`` both, ``[n]`` a shelf cell (an item, picked from its
access cells), ``##`` a wall.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from fleet.models.layout import SHELF, WALL, Layout
from fleet.models.tasks import pickable_items
from fleet.types import Task

__all__ = ["SHOW_NUMBERS_MAX_CELLS", "numbered_map", "write_map_png"]

SHOW_NUMBERS_MAX_CELLS = 2_500
"""Up to this many cells the text map and the PNG show every cell's number; beyond, the text
map is the layout's ASCII form (one character per cell) and the PNG has no numbers."""


def _mark(layout: Layout, c: int, items: set[int]) -> str:
    k = layout.kind(c)
    if k == WALL:
        return "##"
    if k == SHELF:
        return f"[{c}]" if c in items else f"({c})"
    s, g = layout.is_start(c), layout.is_goal(c)
    return f"{c}{'B' if s and g else 'S' if s else 'G' if g else ''}"


def numbered_map(layout: Layout, tasks: Sequence[Task] = (), title: str | None = None) -> str:
    """The text map (module docstring), its legend, and the tasks' cells if any.

    >>> from fleet.models.layout import parse_ascii
    >>> print(numbered_map(parse_ascii(["...", ".#.", "..."])).splitlines()[1])
      1S  2S  3S
    """
    items = set(pickable_items(layout))
    head = (f"{title or layout.name}: {layout.rows} rows x {layout.cols} columns, cells 1-{layout.size} "
            f"row by row (cell c: row (c-1)//{layout.cols}, column (c-1)%{layout.cols}); "
            f"waiting area 0, delivery {layout.delivery}")
    lines = [head]
    if layout.size <= SHOW_NUMBERS_MAX_CELLS:
        marks = [_mark(layout, c, items) for c in range(1, layout.size + 1)]
        w = max(len(m) for m in marks) + 1
        for r in range(layout.rows):
            lines.append("".join(m.rjust(w) for m in marks[r * layout.cols:(r + 1) * layout.cols]))
        lines.append("S start, G goal, B both, [n] shelf with an item, (n) shelf without one "
                     "(no access cell), ## wall")
    else:
        lines += layout.to_ascii()
        lines.append(f"(over {SHOW_NUMBERS_MAX_CELLS:,} cells: the map in its ASCII form, one "
                     "character per cell; numbers by the rule above)")
    lines.append(f"{len(layout.allowed_starts())} start cells, {len(layout.allowed_goals())} goal "
                 f"cells, {len(items)} items, {len(layout.aisle_cells())} aisle cells")
    if tasks:
        lines.append(f"tasks (start -> item -> goal){':' if len(tasks) <= 50 else ', the first 50:'}")
        lines += [f"  robot {t.robot}: {t.start} -> {t.item if t.item is not None else '-'} -> "
                  f"{t.goal}" for t in tasks[:50]]
    return "\n".join(lines)


def write_map_png(layout: Layout, path: Path, tasks: Sequence[Task] = (),
                  title: str | None = None) -> Path:
    """The map as a PNG: kinds coloured, starts green and goals blue along their edges, cell
    numbers up to :data:`SHOW_NUMBERS_MAX_CELLS` cells, the tasks' item cells circled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.run_outputs import _plot_layout, figure_size

    fig, ax = plt.subplots(figsize=figure_size(layout.rows, layout.cols))
    try:
        _plot_layout(ax, layout, [])
        numbers = layout.size <= SHOW_NUMBERS_MAX_CELLS
        items = {t.item for t in tasks if t.item is not None}
        for c in range(1, layout.size + 1):
            x, y = layout.centre(c)
            edge = "#2ca02c" if layout.is_start(c) else "#1f77b4" if layout.is_goal(c) else None
            if edge is not None:
                ax.add_patch(plt.Rectangle((x - 0.45, y - 0.45), 0.9, 0.9, fill=False,
                                           edgecolor=edge, linewidth=1.2))
            if c in items:
                ax.add_patch(plt.Circle((x, y), 0.42, fill=False, edgecolor="#ff7f0e", lw=1.2))
            if numbers:
                ax.text(x, y, str(c), ha="center", va="center", fontsize=6,
                        color="white" if layout.kind(c) != 0 else "black")
        ax.set_title(f"{title or layout.name}: cells 1-{layout.size} row by row (green: start, blue: "
                     "goal)", fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
    finally:
        plt.close(fig)
    return path
