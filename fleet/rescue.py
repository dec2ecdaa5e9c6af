"""The rescue of a failed robot: where the rescuer starts and leaves, and a plan that sends it
first.

A failed robot stops in its cell; a rescue robot enters the grid, drives into that cell (it
docks: from then on the failed robot is its load) and leaves by a goal cell. The failed robot's
cell is an obstacle to everyone else until the rescuer has docked (the verifier's check 6,
:func:`fleet.verify.verify_supervisor`), an ordinary cell afterwards.

:func:`rescue_first` is the cheapest reconfiguration after a failure: the rest of the previous
plan, with the failed robot's moves taken out and the rescuer's whole trip put in front of it.
It exists when the rescuer's trip crosses only cells that are free now; then it is valid by
construction: the rescuer's moves are legal moves of its automaton onto free cells, and the
previous plan less one robot stays collision-free (removing a robot only frees cells) while the
robot it no longer has, the failed one, leaves its cell (with the rescuer) before anyone else
enters it. Every robot keeps its automaton and its moves, only later.
"""

from __future__ import annotations

from collections.abc import Sequence

from fleet.automaton import RobotModel
from fleet.clearance import find_path
from fleet.layout import Layout
from fleet.supervisor import Supervisor
from fleet.types import Cell, Event

__all__ = ["rescue_ends", "rescue_first"]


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
    >>> from fleet.layout import parse_ascii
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


def rescue_first(
    prev: Supervisor, models: Sequence[RobotModel], initial: Sequence[int], rescuer: int,
    avoid: set[Cell],
) -> tuple[list[Event], list[int]] | None:
    """``(plan, rounds)``: the rescuer's trip, then the rest of ``prev`` (see the module
    docstring); ``None`` if that plan does not exist.

    Parameters
    ----------
    prev
        The rest of the previous plan, from the robots' states now.
    models, initial
        The robots now: those of ``prev`` (same automata, same states) but the failed one, and
        the rescuer (index ``rescuer``, not in ``prev``).
    avoid
        Cells the rescuer's trip may not cross: those of every robot on the grid now and of the
        other failed robots.
    """
    old = {m.robot: (m, q) for m, q in zip(prev.models, prev.initial, strict=True)}
    for i, (m, q) in enumerate(zip(models, initial, strict=True)):
        o = old.get(m.robot)
        if i != rescuer and (o is None or o[0] is not m or o[1] != q):
            return None  # a robot with a new automaton or state: not the previous plan's
    rm = models[rescuer]
    if rm.robot in old:
        return None
    path = find_path(rm, initial[rescuer], avoid.__contains__, lambda c: 0)
    if path is None:
        return None
    events: list[Event] = []
    s = initial[rescuer]
    for b in path:
        events.append(next(e for e, bb in rm.succ[s] if bb == b))
        s = b
    here = {m.robot for m in models}
    plan, rounds = list(events), [1] * len(events)
    k = 0
    for n in prev.rounds:
        kept = [e for e in prev.plan[k : k + n] if e // 10 in here]
        k += n
        if kept:
            plan += kept
            rounds.append(len(kept))
    return plan, rounds
