"""Detour models: every walk at most ``slack`` events longer than the shortest, never reversing.

Reconfiguration gives such models to robots that shortest paths cannot get past each other (a
deviation from the paper, which keeps shortest paths only; see
:func:`fleet.supervision.detours.supervise_with_detours`). A model is the part of the graph of
``(phase, cell, heading)`` nodes on those walks, unrolled by the events taken so far. Only that
part is explored: the nodes whose distance from the start plus a lower bound of the rest (grid
distances) fits the walks kept, rather than the whole map's graph (four headings and two
phases of every cell).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable

from fleet.errors import ScenarioError, UnreachableError
from fleet.models.automaton import (
    AT_ITEM,
    DELIVERED,
    MAX_MODEL_STATES,
    REVERSE,
    TO_GOAL,
    TO_ITEM,
    WAITING,
    GridPaths,
    RobotModel,
    _best_access,
    _Builder,
    _freeze,
    validate_task,
)
from fleet.models.layout import Layout
from fleet.types import SOUTH, Cell, Task

__all__ = ["build_detour_model"]

_Node = tuple[int, int, int]
"""A node of the detour graph: (phase, cell, heading), heading 0 = none yet."""


def _detour_lower_bound(paths: GridPaths, layout: Layout, task: Task, access: Cell | None,
                        first: int) -> Callable[[_Node], float]:
    """A lower bound of the events from a detour-graph node to the goal cell, from grid
    distances over the passable cells (every move of the detour graph is such a grid move,
    except the step into a shelf item from above): never more than the graph's own distance.
    ``first``: the phase in which a robot enters from the waiting area."""
    dg = paths.dist(task.goal).tolist()
    to_access = paths.dist(access).tolist() if access is not None else None
    item = task.item
    up = down = 0
    if item is not None and layout.is_shelf(item) and layout.access == "above-below":
        up, down = layout.above(item), layout.below(item)
    to_up = paths.dist(up).tolist() if up and down else None
    via_item = 2 + dg[down] if to_up is not None else 0

    def lower(x: _Node) -> float:
        phase, c, _ = x
        if phase == TO_GOAL:
            return float(dg[c])
        if phase == TO_ITEM:
            if to_access is not None:
                return float(to_access[c] + dg[access])
            return float(to_up[c] + via_item) if to_up is not None else 0.0
        if phase == AT_ITEM:
            b = layout.below(c)
            return float(1 + dg[b]) if b else math.inf
        if phase == WAITING:
            return 1.0 + lower((first, task.start, SOUTH))
        return 0.0

    return lower


def _explore_detours(
    succ: Callable[[_Node], list[tuple[int, _Node]]], start: _Node, goal: _Node,
    lower: Callable[[_Node], float], bound: float,
) -> tuple[dict[_Node, list[tuple[int, _Node]]], dict[_Node, int]]:
    """Breadth-first from ``start`` over the nodes ``y`` whose depth plus ``lower(y)`` is at
    most ``bound``; their out-edges, and their distances to ``goal`` over those edges.

    Every walk from ``start`` to ``goal`` of at most ``bound`` events lies in the explored
    part (its ``i``-th node is first reached at depth at most ``i``, and ``i`` plus the bound of
    what is left is at most its length), so a node on such a walk has its exact distance to
    ``goal`` here: the explored part holds every walk the model keeps when ``bound`` is at least
    the shortest walk plus the slack.
    """
    fwd: dict[_Node, int] = {start: 0}
    edges: dict[_Node, list[tuple[int, _Node]]] = {}
    queue = deque([start])
    while queue:
        x = queue.popleft()
        edges[x] = outs = succ(x)
        depth = fwd[x] + 1
        for _, y in outs:
            if y not in fwd and depth + lower(y) <= bound:
                fwd[y] = depth
                queue.append(y)
    back: dict[_Node, list[_Node]] = {}
    for x, outs in edges.items():
        for _, y in outs:
            back.setdefault(y, []).append(x)
    dist: dict[_Node, int] = {goal: 0}
    queue = deque([goal])
    while queue:
        y = queue.popleft()
        for x in back.get(y, ()):
            if x not in dist:
                dist[x] = dist[y] + 1
                queue.append(x)
    return edges, dist


def build_detour_model(
    layout: Layout, task: Task, *, blocked: Iterable[Cell] = (), slack: int = 2, heading: int = 0,
) -> RobotModel:
    """A model that also allows detours: every path at most ``slack`` events longer than the
    shortest, on which the robot never reverses (it turns left or right or goes on, never back).

    ``heading`` is the direction (event code 1, 3, 5 or 7) of the robot's last move, or 0: its
    first move then does not reverse it either (a robot rerouted mid-way keeps going forward).

    Used by reconfiguration when the shortest-path models admit no supervisor (two robots that
    would have to pass each other head-on): a deviation from the paper, which keeps shortest paths
    only. States are ``(phase, cell, heading, k)`` with ``k`` the events taken so far, so the
    automaton stays acyclic even where a detour loops round a block; all delivered states are
    merged into one. ``remaining`` is the *fewest* events left. With ``slack=0`` it has the same
    language as :func:`build_model` but more states; use that instead.

    At its goal cell (after the item) the robot's only event is the delivery: moving on from the
    goal would give the goal state two "south" transitions, and the search and the executor could
    then read the same plan differently (see :mod:`fleet.supervision.clearance`, "Why the result is sound").
    """
    blocked_set = frozenset(int(c) for c in blocked)
    validate_task(layout, task, blocked_set)
    if slack < 0:
        raise ScenarioError(f"detour slack {slack} must be >= 0")
    if task.rescue and task.item is not None:
        blocked_set = blocked_set - {task.item}
    paths = GridPaths(layout, blocked_set)
    passable = paths.passable
    nbr = layout.neighbour_table
    D = layout.delivery
    r = task.robot
    here = task.position
    carrying = task.carrying or task.item is None
    at_item = here is not None and task.item is not None and here == task.item and not task.carrying
    access: Cell | None = None
    if task.item is not None and not carrying and not at_item:
        if task.rescue and layout.is_aisle(task.item):
            access = task.item
        elif layout.access == "adjacent":
            access = _best_access(paths, layout, task, here if here is not None else task.start)
    # The phase in which the robot enters from the waiting area.
    first = TO_GOAL if carrying or access == task.start else TO_ITEM
    # A shelf item picked from above: entered by "south" from the cell above it.
    shelf_item = task.item if (task.item is not None and layout.is_shelf(task.item)
                               and layout.access == "above-below") else -1

    def succ(x: _Node) -> list[tuple[int, _Node]]:
        phase, c, h = x
        out: list[tuple[int, _Node]] = []
        if phase == WAITING:
            return [(SOUTH, (first, task.start, SOUTH))] if passable[task.start] else []
        if phase == AT_ITEM:
            down = layout.below(c)
            return [(SOUTH, (TO_GOAL, down, SOUTH))] if down and passable[down] else []
        if phase == TO_GOAL and c == task.goal:
            # At its goal the robot leaves the grid, and does nothing else: a move on from the
            # goal would share the event "south" with the delivery (a nondeterministic model).
            return [(SOUTH, (DELIVERED, D, 0))]
        for k, d in enumerate((1, 3, 5, 7)):
            if h and d == REVERSE[h]:
                continue
            v = int(nbr[k, c])
            if v == 0:
                continue
            if phase == TO_ITEM and v == shelf_item and d == SOUTH:
                out.append((d, (AT_ITEM, v, d)))
                continue
            if not passable[v]:
                continue
            np_ = TO_GOAL if (phase == TO_ITEM and v == access) else phase
            out.append((d, (np_, v, d)))
        return out

    if here is None:
        start: _Node = (WAITING, 0, 0)
    elif at_item:
        start = (AT_ITEM, here, SOUTH)
    else:
        start = (TO_GOAL if carrying or here == access else TO_ITEM, here,
                 heading if heading in REVERSE else 0)
    lower = _detour_lower_bound(paths, layout, task, access, first)
    goal = (DELIVERED, D, 0)
    # Only the nodes on walks at most ``slack`` longer than the shortest are wanted: explore
    # the nodes whose distance from the start plus a lower bound of what is left stays within a
    # bound, widened until it holds the shortest walk plus the slack (see _explore_detours).
    bound: float = lower(start) + slack
    while True:
        edges, dist = _explore_detours(succ, start, goal, lower, bound)
        if start in dist and dist[start] + slack <= bound:
            break
        if bound == math.inf:
            raise UnreachableError(
                f"robot {r}: goal cell {task.goal} cannot be reached (detours)")
        bound = dist[start] + slack if start in dist else math.inf
    limit = dist[start] + slack
    b = _Builder(r, D, MAX_MODEL_STATES)
    ids: dict[tuple[_Node, int], int] = {}

    def state(x: _Node, k: int) -> int:
        key = (x, 0) if x == goal else (x, k)
        i = ids.get(key)
        if i is None:
            i = len(b.cells)
            ids[key] = i
            b.cells.append(x[1])
            b.phases.append(x[0])
            b.remaining.append(dist[x])
            b.succ.append([])
        return i

    s0 = state(start, 0)
    layer = [(start, 0)]
    seen = {(start, 0)}
    while layer:
        nxt_layer = []
        for x, k in layer:
            if x == goal:
                continue
            for d, y in edges[x]:
                if y in dist and k + 1 + dist[y] <= limit:
                    b.edge(state(x, k), d, state(y, k + 1))
                    if (y, k + 1) not in seen and y != goal:
                        seen.add((y, k + 1))
                        nxt_layer.append((y, k + 1))
        layer = nxt_layer
    return _freeze(b, task, s0, ids[(goal, 0)])
