"""Grid warehouse layouts (DESIGN.md, "Layout").

A layout is a ``rows x cols`` grid. Cells are numbered row-major from 1 (top-left) to
``rows*cols``; state 0 is the waiting area above the top row and ``rows*cols + 1`` the delivery
destination below the bottom row. Both are shared by any number of robots.

Cell kinds: aisle (free), shelf (item storage, entered only by the robot whose item is stored there)
and wall (never entered). ASCII maps use ``.`` for aisle, ``#`` for shelf and ``@``, ``T`` or ``X``
for wall.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from fleet.errors import LayoutError
from fleet.types import EAST, NORTH, SOUTH, WEST, Cell

__all__ = [
    "AISLE",
    "SHELF",
    "WALL",
    "ACCESS_RULES",
    "MAX_CELLS",
    "Layout",
    "parse_ascii",
]

AISLE, SHELF, WALL = 0, 1, 2
_CHARS = {".": AISLE, "#": SHELF, "@": WALL, "T": WALL, "X": WALL}
_KIND_CHARS = {AISLE: ".", SHELF: "#", WALL: "@"}
ACCESS_RULES = ("above-below", "adjacent")
"""How a robot picks an item: the paper's rule (enter the shelf cell from the cell above, leave to
the cell below), or from an adjacent aisle cell without entering the shelf."""
MAX_CELLS = 2**22
"""The most cells a layout may have (2048 x 2048; the neighbour table takes 32 bytes a cell)."""


@dataclass(frozen=True, eq=False)
class Layout:
    """A grid warehouse.

    Parameters
    ----------
    rows, cols
        Grid size.
    kinds
        ``int8`` array of length ``rows*cols``; ``kinds[c-1]`` is the kind of cell ``c``.
    start_cells, goal_cells
        Cells a robot may enter from the waiting area / leave to delivery. ``None`` means any
        aisle cell (MovingAI instances). Default (``parse_ascii``): aisle cells of the top / bottom
        row.
    access
        Item access rule, one of :data:`ACCESS_RULES`.
    name
        For messages and reports.

    Examples
    --------
    >>> lay = parse_ascii(["...", ".#.", "..."])
    >>> lay.delivery, lay.cell(2, 2), lay.is_shelf(5)
    (10, 5, True)
    """

    rows: int
    cols: int
    kinds: np.ndarray
    start_cells: frozenset[Cell] | None
    goal_cells: frozenset[Cell] | None
    access: str = "above-below"
    name: str = "layout"
    _neighbours: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.rows < 1 or self.cols < 1:
            raise LayoutError(f"layout {self.name!r}: size {self.rows}x{self.cols} is empty")
        if self.rows * self.cols > MAX_CELLS:
            raise LayoutError(f"layout {self.name!r}: size {self.rows}x{self.cols} is more than "
                              f"{MAX_CELLS:,} cells")
        if self.kinds.shape != (self.rows * self.cols,):
            raise LayoutError(
                f"layout {self.name!r}: {self.kinds.shape[0]} cell kinds for a "
                f"{self.rows}x{self.cols} grid"
            )
        if self.access not in ACCESS_RULES:
            raise LayoutError(
                f"layout {self.name!r}: access rule {self.access!r} is not one of "
                f"{', '.join(ACCESS_RULES)}"
            )
        for label, cells in (("start", self.start_cells), ("goal", self.goal_cells)):
            for c in sorted(cells or ()):
                if not self.is_aisle(c):
                    raise LayoutError(
                        f"layout {self.name!r}: {label} cell {c} is not an aisle cell"
                    )
        object.__setattr__(self, "_neighbours", self._neighbour_table())

    # -- numbering --------------------------------------------------------------------------
    @property
    def size(self) -> int:
        """Number of grid cells."""
        return self.rows * self.cols

    @property
    def waiting(self) -> Cell:
        """The waiting area state (0)."""
        return 0

    @property
    def delivery(self) -> Cell:
        """The delivery state (``rows*cols + 1``)."""
        return self.rows * self.cols + 1

    def cell(self, row: int, col: int) -> Cell:
        """Cell number of 1-based ``(row, col)``."""
        return (row - 1) * self.cols + col

    def rc(self, cell: Cell) -> tuple[int, int]:
        """1-based ``(row, col)`` of a grid cell."""
        self.check_cell(cell)
        return (cell - 1) // self.cols + 1, (cell - 1) % self.cols + 1

    def centre(self, cell: Cell) -> tuple[float, float]:
        """Waypoint ``(x, y)`` of a state: cell centre with pitch 1, y growing downwards.

        The waiting area sits one row above the top row and delivery one row below the bottom
        row, both at the column of the cell the robot enters or leaves by (see the executor).
        """
        r, c = self.rc(cell)
        return float(c - 1), float(r - 1)

    def check_cell(self, cell: Cell) -> None:
        """Raise :class:`LayoutError` unless ``cell`` is a grid cell."""
        if not (1 <= cell <= self.size):
            raise LayoutError(f"layout {self.name!r}: cell {cell} is outside 1..{self.size}")

    # -- kinds ------------------------------------------------------------------------------
    def kind(self, cell: Cell) -> int:
        self.check_cell(cell)
        return int(self.kinds[cell - 1])

    def is_aisle(self, cell: Cell) -> bool:
        return 1 <= cell <= self.size and bool(self.kinds[cell - 1] == AISLE)

    def is_shelf(self, cell: Cell) -> bool:
        return 1 <= cell <= self.size and bool(self.kinds[cell - 1] == SHELF)

    def aisle_cells(self) -> list[Cell]:
        return [int(c) + 1 for c in np.flatnonzero(self.kinds == AISLE)]

    def shelf_cells(self) -> list[Cell]:
        return [int(c) + 1 for c in np.flatnonzero(self.kinds == SHELF)]

    def allowed_starts(self) -> list[Cell]:
        return sorted(self.start_cells) if self.start_cells is not None else self.aisle_cells()

    def allowed_goals(self) -> list[Cell]:
        return sorted(self.goal_cells) if self.goal_cells is not None else self.aisle_cells()

    def is_start(self, cell: Cell) -> bool:
        """May a robot enter the grid at ``cell``?"""
        if self.start_cells is not None:
            return cell in self.start_cells
        return self.is_aisle(cell)

    def is_goal(self, cell: Cell) -> bool:
        """May a robot leave the grid to delivery from ``cell``?"""
        if self.goal_cells is not None:
            return cell in self.goal_cells
        return self.is_aisle(cell)

    # -- geometry ---------------------------------------------------------------------------
    def _neighbour_table(self) -> np.ndarray:
        """``table[d, c]``: neighbour of cell ``c`` in direction index d (N, E, S, W) or 0."""
        n, cols = self.size, self.cols
        table = np.zeros((4, n + 2), dtype=np.int64)
        cells = np.arange(1, n + 1)
        col = (cells - 1) % cols
        table[0, 1 : n + 1] = np.where(cells > cols, cells - cols, 0)
        table[1, 1 : n + 1] = np.where(col < cols - 1, cells + 1, 0)
        table[2, 1 : n + 1] = np.where(cells <= n - cols, cells + cols, 0)
        table[3, 1 : n + 1] = np.where(col > 0, cells - 1, 0)
        return table

    @property
    def neighbour_table(self) -> np.ndarray:
        """Array ``(4, rows*cols+2)``: neighbour in direction N, E, S, W (0 where none)."""
        return self._neighbours

    def neighbour(self, cell: Cell, direction: int) -> Cell:
        """Neighbour of ``cell`` in ``direction`` (NORTH, EAST, SOUTH, WEST), or 0 if off grid."""
        return int(self._neighbours[_DIR_INDEX[direction], cell])

    def above(self, cell: Cell) -> Cell:
        return self.neighbour(cell, NORTH)

    def below(self, cell: Cell) -> Cell:
        return self.neighbour(cell, SOUTH)

    def direction(self, a: Cell, b: Cell) -> int:
        """Direction digit of the move from grid cell ``a`` to adjacent grid cell ``b``."""
        for d in (NORTH, EAST, SOUTH, WEST):
            if self.neighbour(a, d) == b and b != 0:
                return d
        raise LayoutError(f"layout {self.name!r}: cells {a} and {b} are not adjacent")

    def access_cells(self, item: Cell) -> list[Cell]:
        """Aisle cells from which ``item`` may be picked under the ``adjacent`` rule."""
        return [
            int(c) for c in self._neighbours[:, item] if c != 0 and self.kinds[int(c) - 1] == AISLE
        ]

    def to_ascii(self) -> list[str]:
        """The map as rows of characters (``.``, ``#``, ``@``)."""
        grid = self.kinds.reshape(self.rows, self.cols)
        return ["".join(_KIND_CHARS[int(k)] for k in row) for row in grid]


_DIR_INDEX = {NORTH: 0, EAST: 1, SOUTH: 2, WEST: 3}


def parse_ascii(
    lines: Sequence[str] | str,
    *,
    start_cells: Iterable[Cell] | None = None,
    goal_cells: Iterable[Cell] | None = None,
    access: str = "above-below",
    name: str = "layout",
    default_ends: bool = True,
) -> Layout:
    """Build a :class:`Layout` from ASCII rows.

    Parameters
    ----------
    lines
        Rows of the map (a list, or one string with newlines). All rows must have equal length.
    start_cells, goal_cells
        Explicit start/goal cells. When omitted and ``default_ends`` is true, the aisle cells of
        the top row and of the bottom row (DESIGN.md); when ``default_ends`` is false, any aisle.
    access, name
        See :class:`Layout`.

    Raises
    ------
    LayoutError
        Ragged rows, an unknown character (named with its row and column), or an empty map.
    """
    rows = [ln.rstrip("\r") for ln in (lines.splitlines() if isinstance(lines, str) else lines)]
    rows = [r.strip() for r in rows if r.strip()]
    if not rows:
        raise LayoutError(f"layout {name!r}: the map has no rows")
    width = len(rows[0])
    kinds = np.empty(len(rows) * width, dtype=np.int8)
    for i, row in enumerate(rows):
        if len(row) != width:
            raise LayoutError(
                f"layout {name!r}: row {i + 1} has {len(row)} characters, row 1 has {width}"
            )
        for j, ch in enumerate(row):
            if ch not in _CHARS:
                raise LayoutError(
                    f"layout {name!r}: unknown map character {ch!r} at row {i + 1}, column "
                    f"{j + 1} (allowed: '.' aisle, '#' shelf, '@' 'T' 'X' wall)"
                )
            kinds[i * width + j] = _CHARS[ch]
    n_rows = len(rows)

    def row_aisles(r: int) -> frozenset[Cell]:
        return frozenset(
            (r - 1) * width + c + 1 for c in range(width) if kinds[(r - 1) * width + c] == AISLE
        )

    starts: frozenset[Cell] | None
    goals: frozenset[Cell] | None
    if start_cells is not None:
        starts = frozenset(int(c) for c in start_cells)
    else:
        starts = row_aisles(1) if default_ends else None
    if goal_cells is not None:
        goals = frozenset(int(c) for c in goal_cells)
    else:
        goals = row_aisles(n_rows) if default_ends else None
    return Layout(n_rows, width, kinds, starts, goals, access=access, name=name)
