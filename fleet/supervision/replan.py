"""What a replan keeps: pure functions over robot automata and timed plans.

Used by the controller (:mod:`fleet.operations.control`) on every change: whether a robot's automaton
survives a cleared box (:func:`clears_off_paths`), whether its planned moves survive a rebuilt
automaton (:func:`replay`), and which kept robots are in the way of a robot the incremental
search could not plan (:func:`in_the_way`).
"""

from __future__ import annotations

from fleet.models.automaton import TO_GOAL, GridPaths, RobotModel
from fleet.supervision.timed import Timed
from fleet.supervision.walks import postorder
from fleet.types import Cell, RobotId, Task

__all__ = [
    "WAY_WINDOW", "clears_off_paths", "in_the_way", "reachable_cells", "replay", "same_task",
]

WAY_WINDOW = 16
"""Rounds either side of a stuck robot's earliest arrival at a cell within which a kept robot
holding that cell counts as in its way (see :func:`in_the_way`); the controller doubles it each
time the same robot is stuck again."""


def same_task(a: Task, b: Task) -> bool:
    """Same trip (start, item, goal, rescue): the model's position fields may be older."""
    return (a.start, a.item, a.goal, a.rescue) == (b.start, b.item, b.goal, b.rescue)


def clears_off_paths(
    m: RobotModel, state: int, cleared: frozenset[Cell], slack: int, paths: GridPaths
) -> bool:
    """No path through a ``cleared`` cell fits robot ``m``'s model from ``state``.

    A model from ``state`` holds every path of at most ``remaining[state] + slack`` events
    (the fewest events left, plus its detour allowance). A path from the robot's cell ``c`` (or
    its start, from the waiting area) through ``x`` to its goal takes at least
    ``d(c, x) + d(x, goal) + 1`` events (the item only adds to it; the grid is undirected, so
    one distance row from ``x`` serves every robot). If that exceeds the allowance for every
    cleared ``x``, the cleared cells add no path and shorten none (a shorter path would pass
    through one of them), so a shortest-path model built now would be this one (a detour model
    built now would differ only in forgetting the robot's heading). The bound holds for a robot
    with no item left to pick; a robot still heading for its item (a shelf item is picked by
    passing through the shelf cell, which the aisle distances do not see), a robot in a cell
    the grid cannot reach (inside a shelf) and a rescue robot (its item, the failed robot's
    cell, is a wall of ``paths``) are rebuilt.
    """
    c = m.cells[state]
    if c == m.delivery:
        return True
    if m.task.rescue or (m.task.item is not None and m.phases[state] < TO_GOAL):
        return False
    here = c if c != 0 else m.task.start
    goal = m.task.goal
    if not (paths.passable[here] and paths.passable[goal]):
        return False
    # (A robot whose automaton is a chain it was planned to drive, longer than its shortest
    # paths, after backing off: the cleared cells count only if they lie on a path as short as
    # its shortest plus its allowance; otherwise it keeps its chain, still a valid route.)
    shortest = int(paths.dist(goal)[here]) + 1
    allowed = min(m.remaining[state], shortest) + slack
    for x in cleared:
        row = paths.dist(x)
        # Unreachable (the int32 maximum) from here or the goal: on no path at all.
        if int(row[here]) + int(row[goal]) + 1 <= allowed:
            return False
    return True


def replay(m: RobotModel, q: int, timed: Timed, *, whole: bool = True) -> Timed | None:
    """``timed``'s events replayed in automaton ``m`` from state ``q``, with ``m``'s states;
    ``None`` unless every event is defined there and the last one delivers. With ``whole``
    false: the longest prefix defined there."""
    out: Timed = []
    s = q
    for t, e, _ in timed:
        nxt = m.after_or_none(s, e)
        if nxt is None:
            return None if whole else out
        out.append((t, e, nxt))
        s = nxt
    return out if s == m.marked or not whole else None


def in_the_way(
    keep: dict[int, Timed], stuck: tuple[RobotId, ...], models: list[RobotModel],
    initial: list[int], window: int = WAY_WINDOW, widest: int = WAY_WINDOW * 64,
) -> set[int]:
    """Indices of kept robots in the way of the ``stuck`` robots.

    A stuck robot's least contested route is the path of its automaton through the fewest cells
    that a kept robot holds within ``window`` rounds of the stuck robot's earliest arrival
    there (its own cell from round 0); the kept robots holding a cell of that route then are in
    the way. If none is, the window doubles, up to ``widest`` rounds.
    """
    spans: dict[Cell, list[tuple[int, int, int]]] = {}
    for i, timed in keep.items():
        m = models[i]
        c, since = m.cells[initial[i]], 0
        for t, _, b in timed:
            if 0 < c < m.delivery:
                spans.setdefault(c, []).append((since, t + 1, i))
            c, since = m.cells[b], t + 1
    index = {m.robot: i for i, m in enumerate(models)}
    todo = [k for r in stuck if (k := index.get(r)) is not None and k not in keep]
    while True:
        out: set[int] = set()
        for k in todo:
            out |= _least_contested(models[k], initial[k], spans, window)
        if out or window >= widest:
            return out
        window *= 2


def _least_contested(
    m: RobotModel, q: int, spans: dict[Cell, list[tuple[int, int, int]]], window: int
) -> set[int]:
    """The kept robots on the least contested route of ``m`` from ``q`` (see
    :func:`_in_the_way`), by dynamic programming over the acyclic automaton; the round of a
    state is estimated as the fewest events taken to reach it."""
    def holders(s: int) -> set[int]:
        k = m.remaining[q] - m.remaining[s]
        return {j for a, b, j in spans.get(m.cells[s], ())
                if a <= k + window and b >= k - window}

    order = postorder(m, q)
    cost: dict[int, int] = {}
    best: dict[int, int] = {}
    held: dict[int, set[int]] = {}
    for s in order:
        held[s] = holders(s)
        options = [(cost[t], t) for t in m.next_states[s]]
        cost[s] = len(held[s]) + (min(options)[0] if options else 0)
        if options:
            best[s] = min(options)[1]
    out: set[int] = set()
    at: int | None = q
    while at is not None:
        out |= held[at]
        at = best.get(at)
    return out


def reachable_cells(m: RobotModel, state: int) -> set[Cell]:
    """Grid cells the robot can still occupy from its local ``state``."""
    seen = {state}
    stack = [state]
    while stack:
        for t in m.next_states[stack.pop()]:
            if t not in seen:
                seen.add(t)
                stack.append(t)
    return {m.cells[s] for s in seen if 0 < m.cells[s] < m.delivery}
