"""Robots backing off so that others can pass (yielding).

The prioritized planner (:mod:`fleet.supervision.spacetime`) plans a robot on the grid only once
its automaton has a path avoiding the cells of every robot still to plan. Two robots heading
towards each other in a one-cell-wide aisle each have the other's cell on every path: neither can
go first, and no automaton of shortest paths, nor of detours that never reverse, gets them past
each other. One of them has to back off.

When no robot on the grid can be planned, :func:`make_way` takes the first of them (in the
planner's order) whose way can be cleared: its path through the fewest cells of robots still to
plan, every robot standing on that path backing off along the grid to the nearest free cell off
the path (a *siding*) and holding it there. The automaton of a robot that backs off becomes the
chain of cells to its siding followed by its model from the siding (:func:`yield_model`); the
chain may reverse, the only place a robot ever does, and only when the planner is stuck. Its moves
to the siding are planned at once in space-time, around the robots planned so far, arriving when
the siding is free for good (:func:`reach_and_hold`); the rest of its trip is planned later, from
the siding, like that of any robot still to plan.

Why the planner's guarantee survives (:mod:`fleet.supervision.spacetime`, point 2.): a robot
still to plan is a wall, for every robot planned after it moved, at the cell where it waits (its
siding, once it backed off), and the robots planned before it hold no cell it enters on its way
there, nor the siding from its arrival on. So every robot still to plan can wait where it stands
and leave later along a path avoiding the walls. When nothing is kept, the way to the siding
always exists in time: once the last planned robot has left the grid the chain is free. Each call
that succeeds clears a robot's whole path of walls, so that robot is planned next, and a robot
backs off at most once per plan: the planner progresses and stops. The result is one complete
plan over the robots' (new) automata, verified before execution like every plan.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from fleet.errors import FleetError
from fleet.models.automaton import TO_GOAL, TO_ITEM, GridPaths, RobotModel, build_model
from fleet.models.layout import Layout
from fleet.supervision.reservations import Reservations, cycle_free
from fleet.supervision.walks import least_walled_path
from fleet.types import Cell, Task

__all__ = ["BackedOff", "Sidings", "SIDING_REACH", "grid_sidings", "make_way", "reach_and_hold",
           "siding_chains", "task_from", "yield_model"]

SIDING_REACH = 30
"""Farthest siding, in moves from the robot's cell."""
SIDINGS_TRIED = 6
"""Sidings tried per robot backing off, nearest first."""
MAX_BACK_OFFS = 3
"""Times a robot may back off in one plan (each time from the siding it reached before)."""
_DIRECTIONS = (1, 3, 5, 7)  # event code of each row of the neighbour table (N, E, S, W)


class BackedOff(NamedTuple):
    """A robot that backed off in this plan: its automaton and state before it first did, its
    chain of cells so far (from its cell then to the siding it holds), and how many times."""

    model: RobotModel
    state: int
    chain: list[Cell]
    times: int


@dataclass(frozen=True)
class Sidings:
    """What the planner needs to let robots back off: the grid and the robots' models.

    Attributes
    ----------
    neighbours
        ``neighbours[k, c]``: the neighbour of cell ``c`` in direction N, E, S, W (0: none), as
        :attr:`fleet.models.layout.Layout.neighbour_table`.
    passable
        ``passable[c]``: a robot may stand in cell ``c`` (aisle, no box, no failed robot).
    remodel
        The automaton of a robot's task from the cell ``task.position`` (``task.carrying``
        saying whether it has picked its item), or ``None`` if the task cannot be done from
        there.
    reach
        Farthest siding, in moves.
    paths
        The grid distances the robots' automata are built over, or ``None``: which way a robot
        pushed out of its cell backs off, and its automaton from there
        (:mod:`fleet.supervision.pibt`).
    """

    neighbours: np.ndarray
    passable: np.ndarray
    remodel: Callable[[Task], RobotModel | None]
    reach: int = SIDING_REACH
    paths: GridPaths | None = None


def grid_sidings(layout: Layout, paths: GridPaths | None = None) -> Sidings:
    """Sidings on the whole free grid of ``layout`` (``paths``: its distances with the blocked
    cells, default none blocked), a robot's automaton from a siding being its shortest paths
    (:func:`~fleet.models.automaton.build_model`). The controller builds its own, with detours."""
    paths = paths if paths is not None else GridPaths(layout)

    def remodel(task: Task) -> RobotModel | None:
        try:
            return build_model(layout, task, blocked=paths.blocked, paths=paths)
        except FleetError:
            return None

    return Sidings(layout.neighbour_table, paths.passable, remodel, paths=paths)


def siding_chains(
    sidings: Sidings, start: Cell, walls: set[Cell], avoid: set[Cell]
) -> Iterator[list[Cell]]:
    """Shortest chains of cells from ``start`` to free cells off ``avoid``, nearest first.

    Breadth first over passable cells that are not ``walls``; a chain ends at a cell in neither
    ``walls`` nor ``avoid`` (it may pass ``avoid`` cells on the way). At most
    :data:`SIDINGS_TRIED` chains, within ``sidings.reach`` moves.
    """
    nbr, ok = sidings.neighbours, sidings.passable
    parent = {start: start}
    frontier = deque([(start, 0)])
    found = 0
    while frontier and found < SIDINGS_TRIED:
        c, d = frontier.popleft()
        if d >= sidings.reach:
            continue
        for k in range(4):
            v = int(nbr[k, c])
            if v == 0 or v in parent or not ok[v] or v in walls:
                continue
            parent[v] = c
            if v not in avoid:
                chain = [v]
                while chain[-1] != start:
                    chain.append(parent[chain[-1]])
                chain.reverse()
                yield chain
                found += 1
                if found == SIDINGS_TRIED:
                    return
            frontier.append((v, d + 1))


def task_from(model: RobotModel, state: int, cell: Cell) -> Task:
    """The task of ``model`` from ``cell``, in the phase of ``state`` (carrying or not)."""
    carrying = model.phases[state] >= TO_GOAL and model.task.item is not None
    return replace(model.task, position=cell, carrying=carrying)


def yield_model(
    model: RobotModel, state: int, chain: Sequence[Cell], rest: RobotModel, neighbours: np.ndarray
) -> RobotModel:
    """The automaton of a robot that backs off: from ``state`` of ``model`` along ``chain`` (its
    cell first, the siding last) and on from the siding along ``rest`` (its model from there).

    The chain's states keep the phase of ``state``; the model keeps ``model``'s task. State 0 is
    the robot's cell, state ``len(chain) - 1 + rest.initial`` the siding. The chain may pass a
    cell more than once (a robot backing off again): its states are its positions.
    """
    k = len(chain) - 1
    r = model.robot
    off = k
    next_events: list[tuple[int, ...]] = []
    for j in range(k):
        a, b = chain[j], chain[j + 1]
        d = next(_DIRECTIONS[i] for i in range(4) if int(neighbours[i, a]) == b)
        next_events.append((10 * r + d,))
    next_states: list[tuple[int, ...]] = [(j + 1 if j + 1 < k else off + rest.initial,)
                                          for j in range(k)]
    next_states += [tuple(map(off.__add__, out)) for out in rest.next_states]  # (shifted)
    start_rem = rest.remaining[rest.initial]
    return RobotModel(
        robot=r, task=model.task, cells=list(chain[:-1]) + list(rest.cells),
        phases=[model.phases[state]] * k + list(rest.phases),
        next_events=next_events + list(rest.next_events), next_states=next_states,
        remaining=[start_rem + k - j for j in range(k)] + list(rest.remaining),
        initial=0, marked=rest.marked + off, delivery=model.delivery,
    )


def reach_and_hold(
    chain: Sequence[Cell], res: Reservations, limit: int, t0: int = 0, me: int | None = None
) -> list[Cell] | None:
    """Cells at rounds ``t0, t0 + 1, ..., T`` of a robot driving along ``chain`` (waiting where
    it must) around the reservations, arriving at the chain's end in the first round ``T`` from
    which no other reserved robot (than ``me``) enters it; ``None`` if that takes until round
    ``limit``."""
    stride, occ = res.stride, res.occ
    n = len(chain) - 1
    end = chain[-1]
    last = max((t for t in range(res.horizon + 1)
                if occ.get(t * stride + end, me) != me), default=-1)
    layers: list[dict[int, int]] = [{0: -1}]  # per round: chain index -> index a round before
    for t in range(t0, limit):
        cur = layers[-1]
        if n in cur and t > last:
            out, k = [], n
            for layer in reversed(layers):
                out.append(chain[k])
                k = layer[k]
            out.reverse()
            return out
        nxt: dict[int, int] = {}
        for k in sorted(cur, reverse=True):  # driving on before waiting
            c = chain[k]
            if k < n:
                c2 = chain[k + 1]
                if (t + 1) * stride + c2 not in occ and cycle_free(res, c, c2, t):
                    nxt.setdefault(k + 1, k)
            if (t + 1) * stride + c not in occ:
                nxt.setdefault(k, k)
        if not nxt:
            return None
        layers.append(nxt)
    return None


def make_way(
    stuck: Sequence[int], models: list[RobotModel], pos: list[int],
    heads: dict[int, list[int]], res: Reservations, walls: set[Cell], sidings: Sidings,
    chains: dict[int, BackedOff],
) -> bool:
    """Clear the way of one of the robots ``stuck`` (indices, in priority order) by letting the
    robots on it back off (module docstring); ``True`` if one robot's way is now free of walls.

    Updates in place: ``models`` and ``pos`` (a robot that backs off gets :func:`yield_model`,
    starting in its state 0), ``heads`` (its local states at rounds ``0..T``, ending at its
    siding), ``res`` (those rounds reserved), ``walls`` (its siding instead of its cell) and
    ``chains`` (:class:`BackedOff`). A robot that backs off but does not clear a whole way keeps its siding (still valid).
    """
    def state(i: int) -> int:
        return heads[i][-1] if i in heads else pos[i]

    at = {models[i].cells[state(i)]: i for i in stuck}
    for a in stuck:
        m, here = models[a], models[a].cells[state(a)]
        path = least_walled_path(m, state(a), walls - {here})
        if path is None:
            continue
        blockers = [at.get(c) for c in path if c in walls]
        if not blockers or any(b is None or not _may_back_off(b, models, state(b), chains)
                               for b in blockers):
            continue
        avoid = set(path) | {here}
        todo = [b for b in reversed(blockers) if b is not None]  # the farthest first
        moved = True
        while todo and moved:
            moved = False
            for b in list(todo):
                if _back_off(b, models, pos, heads, res, walls, sidings, avoid, chains):
                    todo.remove(b)
                    moved = True
        if not todo:
            return True
    return False


def _may_back_off(
    b: int, models: Sequence[RobotModel], q: int, chains: dict[int, BackedOff],
) -> bool:
    m = models[b]
    times = chains[b].times if b in chains else 0
    return times < MAX_BACK_OFFS and not m.task.rescue and m.phases[q] in (TO_ITEM, TO_GOAL)


def _back_off(
    b: int, models: list[RobotModel], pos: list[int], heads: dict[int, list[int]],
    res: Reservations, walls: set[Cell], sidings: Sidings, avoid: set[Cell],
    chains: dict[int, BackedOff],
) -> bool:
    m = models[b]
    head = heads.get(b, [pos[b]])
    here = m.cells[head[-1]]
    # Its automaton and state before it first backed off, and its chain of cells so far (to
    # the siding it holds); the states of its head so far are positions on that chain too.
    was = chains.get(b, BackedOff(m, pos[b], [here], 0))
    k1 = len(was.chain) - 1
    prior = [min(x, k1) for x in head] if b in chains else [0]
    for chain in siding_chains(sidings, here, walls - {here}, avoid):
        rest = sidings.remodel(task_from(was.model, was.state, chain[-1]))
        if rest is None:
            continue
        t0 = len(head) - 1
        track = reach_and_hold(chain, res, res.horizon + t0 + len(chain) + 2, t0, b)
        if track is None:
            return False  # waiting longer would not help: the chain's first cell is taken
        whole = was.chain + chain[1:]
        ym = yield_model(was.model, was.state, whole, rest, sidings.neighbours)
        off = len(whole) - len(chain)
        siding = len(whole) - 1 + rest.initial
        steps, k = [], 0
        for c in track[1:]:
            if c != chain[k]:
                k += 1
            steps.append(siding if k == len(chain) - 1 else off + k)
        models[b], pos[b] = ym, 0
        heads[b] = prior + steps
        res.reserve(b, [ym.cells[x] for x in heads[b]])
        walls.discard(here)
        walls.add(chain[-1])
        chains[b] = BackedOff(was.model, was.state, whole, was.times + 1)
        return True
    return False
