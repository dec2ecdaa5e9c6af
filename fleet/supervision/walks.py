"""Paths of one robot through its own automaton to delivery.

The automata are acyclic (shortest paths, or detour states counting the events taken), so a
depth-first search with a memo of dead states finds a path avoiding given cells in time linear in
the automaton (:func:`find_path`), and dynamic programming in :func:`postorder` finds the path
through the fewest of some cells (:func:`least_walled_path`).
"""

from __future__ import annotations

from collections.abc import Callable

from fleet.models.automaton import RobotModel

__all__ = ["depth_first", "find_path", "least_walled_path", "postorder"]


def least_walled_path(
    m: RobotModel, start: int, walls: set[int], forbidden: frozenset[int] | set[int] = frozenset(),
) -> list[int] | None:
    """The grid cells after ``start`` of the path of ``m`` to its marked state through the fewest
    cells in ``walls`` and none in ``forbidden`` (``None``: no such path); dynamic programming
    over the acyclic automaton (ties: lowest successor state)."""
    cells, succ = m.cells, m.next_states
    big = len(cells) + 1
    cost: dict[int, int] = {}
    best: dict[int, int] = {}
    for s in postorder(m, start):
        here = big if cells[s] in forbidden else int(cells[s] in walls and s != start)
        if s == m.marked:
            cost[s] = here
            continue
        opts = [(cost[t], t) for t in succ[s]]
        c, t = min(opts) if opts else (big, -1)
        cost[s], best[s] = min(big, here + c), t
    if cost[start] >= big:
        return None
    out, at = [], start
    while at in best:
        at = best[at]
        if 0 < cells[at] < m.delivery:
            out.append(cells[at])
    return out


def find_path(
    model: RobotModel, start: int, forbidden: Callable[[int], bool], prefer: Callable[[int], int]
) -> list[int] | None:
    """A path of local states from ``start`` (exclusive) to the marked state, or ``None``.

    States whose cell satisfies ``forbidden`` are avoided; among successors, lower
    ``prefer(cell)`` is tried first. Depth first with a memo of dead states: O(model size).
    """
    cells, succ, marked, remaining = model.cells, model.next_states, model.marked, model.remaining
    if start == marked:
        return []
    dead: set[int] = set()

    def options(s: int) -> list[int]:
        opts = [t for t in succ[s] if t not in dead and not forbidden(cells[t])]
        if len(opts) > 1:  # popped from the end: fewest remaining events (no detour) first
            opts.sort(key=lambda t: (remaining[t], prefer(cells[t])), reverse=True)
        return opts

    return depth_first(options, start, marked, dead)


def depth_first(options: Callable[[int], list[int]], start: int, marked: int, dead: set[int],
                limit: int | None = None) -> list[int] | None:
    """The path of local states after ``start`` to ``marked`` that a depth-first walk finds
    trying ``options(s)`` from its end (``options`` leaves out the states in ``dead``, where
    the walk records each state it backs out of), or ``None``: none, or past ``limit`` steps
    of the walk (forward or back)."""
    path: list[int] = []
    stack = [options(start)]
    while stack:
        if limit is not None:
            limit -= 1
            if limit < 0:
                return None
        opts = stack[-1]
        if not opts:
            stack.pop()
            if path:
                dead.add(path.pop())
            continue
        t = opts.pop()
        path.append(t)
        if t == marked:
            return path
        stack.append(options(t))
    return None


def postorder(model: RobotModel, start: int) -> list[int]:
    """The local states reachable from ``start``, every state after all its successors (a
    reverse topological order of the acyclic automaton, by depth-first search): the order in
    which dynamic programming over paths to the marked state visits them."""
    succ = model.next_states
    order: list[int] = []
    seen = {start}
    stack = [(start, iter(succ[start]))]
    while stack:
        s, it = stack[-1]
        nxt = next(it, None)
        if nxt is None:
            order.append(s)
            stack.pop()
        elif nxt not in seen:
            seen.add(nxt)
            stack.append((nxt, iter(succ[nxt])))
    return order
