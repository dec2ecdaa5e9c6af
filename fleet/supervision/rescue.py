"""The rescue of a failed robot: where the rescuer starts and leaves, and its trip woven into the
running plan.

A failed robot stops in its cell; a rescue robot enters the grid, drives into that cell (it
docks: from then on the failed robot is its load) and leaves by a goal cell. The failed robot's
cell is an obstacle to everyone else until the rescuer has docked (the verifier's check 6,
:func:`fleet.supervision.verify.verify_supervisor`), an ordinary cell afterwards.

:func:`rescue_plan` is the cheapest reconfiguration after a failure: the rest of the previous
plan, the failed robot's moves taken out and the rescuer's trip woven in
(:func:`fleet.supervision.weave.weave`), every other robot keeping its automaton and its moves; the robots
whose way crosses the failed robot's cell wait for the rescue.
"""

from __future__ import annotations

from collections.abc import Sequence

from fleet.models.automaton import RobotModel
from fleet.models.layout import Layout
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.weave import weave
from fleet.types import Cell, Event

__all__ = ["rescue_ends", "rescue_plan"]


def rescue_ends(
    layout: Layout, cell: Cell, blocked: set[Cell], occupied: set[Cell]
) -> tuple[Cell, Cell]:
    """Start and goal cell of the rescuer of a robot failed in ``cell``.

    The ones nearest to it on the grid (breadth first over aisle cells not ``blocked``), a start
    not ``occupied`` by a robot now preferred (entering there would wait for that robot), the
    failed robot's own cell a goal if it is one. On the paper's layouts (starts on the top row,
    goals on the bottom row) that is about what the nearest column gives; on a map whose every
    aisle cell is a start, nearest by column would send the rescuer the length of a column and
    past the robots queued behind the failed one.

    Examples
    --------
    >>> from fleet.models.layout import parse_ascii
    >>> lay = parse_ascii(["....."] * 3, default_ends=False)
    >>> rescue_ends(lay, 8, set(), occupied={7})  # 7 is held: enter at 3, leave from 8 itself
    (3, 8)
    """
    nbr = layout.neighbour_table
    dist = {cell: 0}
    frontier = [cell]
    while frontier:
        nxt = []
        for c in frontier:
            for d in range(4):
                n = int(nbr[d, c])
                if n and n not in dist and n not in blocked and layout.is_aisle(n):
                    dist[n] = dist[c] + 1
                    nxt.append(n)
        frontier = nxt
    starts = [c for c in layout.allowed_starts() if c in dist and c != cell]
    goals = [c for c in layout.allowed_goals() if c in dist]
    if not starts or not goals:  # cut off: validating the rescue task names the problem
        return layout.allowed_starts()[0], layout.allowed_goals()[0]
    start = min(starts, key=lambda c: (dist[c] + (layout.cols if c in occupied else 0), c))
    return start, min(goals, key=lambda c: (dist[c], c))


def rescue_plan(
    prev: Supervisor, models: Sequence[RobotModel], initial: Sequence[int], rescuer: int,
    avoid: set[Cell], max_expansions: int | None = None,
) -> tuple[list[Event], list[int]] | None:
    """``(plan, rounds)``: the rest of ``prev`` with the rescuer's trip woven in (see the module
    docstring); ``None`` if the rescuer finds no way.

    Parameters
    ----------
    prev
        The rest of the previous plan, from the robots' states now.
    models, initial
        The robots now: those of ``prev`` but the failed one (their moves in ``prev`` still
        theirs), and the rescuer (index ``rescuer``, its ``task.item`` the failed robot's cell).
    avoid
        Cells the rescuer may not enter (the other failed robots').
    max_expansions
        Bound of the rescuer's space-time search (default: as for any robot,
        :data:`~fleet.supervision.spacetime.EXPANSIONS_PER_EVENT` per event and round).
    """
    item = models[rescuer].task.item
    if item is None or models[rescuer].robot in prev.robots:
        return None
    return weave(prev, models, initial, rescuer, {item}, avoid=avoid,
                 max_expansions=max_expansions)
