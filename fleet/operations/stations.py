"""Where an order's robot enters and leaves the grid, and whether known boxes hold the order.

The stochastic world's dispatcher (:mod:`fleet.operations.world`) and the scheduling service
(:mod:`fleet.service`) turn an order for an item into a task the same way: the robot enters at
the start cell nearest to the item and leaves at the goal cell nearest to it (grid distance;
ties: the lowest cell number), and an order whose way the known boxes cut waits for a clear
instead of being dispatched and found impossible.
"""

from __future__ import annotations

from collections.abc import Set

from fleet.models.layout import Layout
from fleet.models.paths import INF
from fleet.operations.control.remodel import PathCache
from fleet.types import Cell

__all__ = ["Stations", "manhattan"]


def manhattan(lay: Layout, a: Cell, b: Cell) -> int:
    """Grid distance between cells ``a`` and ``b`` ignoring obstacles.

    >>> from fleet.models.layout import parse_ascii
    >>> manhattan(parse_ascii(["....", "...."]), 1, 8)
    4
    """
    (ra, ca), (rb, cb) = divmod(a - 1, lay.cols), divmod(b - 1, lay.cols)
    return abs(ra - rb) + abs(ca - cb)


class Stations:
    """The start and goal cells of orders for items of one layout.

    Parameters
    ----------
    layout
        The warehouse; its allowed start and goal cells are the stations.
    """

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self.starts, self.goals = layout.allowed_starts(), layout.allowed_goals()
        self._of: dict[Cell, tuple[Cell, Cell]] = {}
        self._paths = PathCache(layout)  # (distances around the known boxes)

    def ends(self, item: Cell) -> tuple[Cell, Cell]:
        """The start and goal nearest the item (found once per item)."""
        got = self._of.get(item)
        if got is None:
            lay = self.layout
            got = (min(self.starts, key=lambda s: (manhattan(lay, s, item), s)),
                   min(self.goals, key=lambda g: (manhattan(lay, g, item), g)))
            self._of[item] = got
        return got

    def boxed(self, item: Cell, boxes: Set[Cell]) -> bool:
        """Whether a box stands on the item's cell or on every cell it is picked from."""
        lay = self.layout
        if item in boxes:
            return True
        if lay.access == "above-below":
            return lay.above(item) in boxes or lay.below(item) in boxes
        cells = lay.access_cells(item)
        return bool(cells) and all(c in boxes for c in cells)

    def held_by_boxes(self, item: Cell, boxes: Set[Cell]) -> bool:
        """Whether the known ``boxes`` cut the order's way: on the item's cell or every cell it
        is picked from (:meth:`boxed`), or every way from its start to those cells or from them
        to its goal (the robots aside: they move on)."""
        if self.boxed(item, boxes):
            return True
        if not boxes:
            return False
        lay = self.layout
        paths = self._paths(frozenset(boxes))
        start, goal = self.ends(item)
        from_start, to_goal = paths.dist(start), paths.dist(goal)
        if lay.access == "above-below":  # in from above, out below
            ways = [(lay.above(item), lay.below(item))]
        else:
            ways = [(c, c) for c in lay.access_cells(item) if c not in boxes]
        return not any(from_start[a] < INF and to_goal[b] < INF for a, b in ways)
