"""Priority inheritance with backtracking (PIBT) over the robots' automata, for robots on the grid.

The prioritized space-time planner (:mod:`fleet.supervision.spacetime`) plans a robot on the
grid only once its automaton avoids the cells of every robot still to plan; in a dense fleet in
one-cell aisles no robot may qualify, and letting robots back off one way at a time
(:mod:`fleet.supervision.yielding`) is slow at hundreds of robots. PIBT (Okumura et al., 2022),
the configuration generator of LaCAM, instead decides one round at a time: robots in priority
order pick their next cell, and a robot that wants the cell of another *pushes* it (the pushed
robot inherits the priority and must move elsewhere; if it cannot, the pusher tries its next
cell: backtracking).

How it keeps to the paper's model. A robot moves along its own automaton (its shortest paths, or
the detour model it has) whenever it moves by itself. Only a robot pushed out of its cell with no
move of its automaton left may leave it, to any free neighbour (backing off, the one place a
robot may reverse, as in :mod:`fleet.supervision.yielding`); its automaton then becomes the chain
of cells it drove so far followed by its model from the cell it backed off to
(:func:`chain_model`), and it goes on along that model. A robot may follow another into the cell
that robot leaves in the same round (the leader's event comes first); swaps and rotations are
refused: a pushed robot never moves into the cell of a robot above it in the chain of pushes.
Robots in the waiting area enter their start cell when it is free and push nobody; robots leave
the grid at their goal, so the highest-priority robot, which every other robot makes way for,
reaches its goal and leaves, and the next one takes its place.

What is guaranteed, and what is not. PIBT reaches every goal on graphs in which every pair of
adjacent cells lies on a cycle; with dead ends, shelves or robots that may not back off (in a
shelf cell, rescuers) it can go round in circles. The planner therefore stops after
``max_rounds`` rounds or at its budget and returns ``None``: no verdict, the caller falls back.
When it returns a plan, every robot is delivered in it, each robot's events are a path of its
(new) automaton, and no two robots ever hold a cell at once: one complete string of events, whose
prefix closure is a nonblocking supervisor, replayed by the independent verifier before any
execution like every plan.
"""

from __future__ import annotations

import random
import sys
from array import array
from collections.abc import Sequence
from dataclasses import replace

from fleet.errors import BudgetExceededError
from fleet.models.automaton import DELIVERED, TO_GOAL, TO_ITEM, RobotModel
from fleet.supervision.budget import Budget
from fleet.supervision.yielding import Sidings, task_from
from fleet.types import Cell, Event

__all__ = ["chain_model", "descent_model", "pibt_plan"]

_DIRECTIONS = (1, 3, 5, 7)  # event code of each row of the neighbour table (N, E, S, W)
_FAR = 1 << 30


def chain_model(
    model: RobotModel, chain: Sequence[tuple[Event, Cell, int]], first: tuple[Cell, int],
    rest: RobotModel,
) -> RobotModel:
    """The automaton of a robot that drove ``chain`` and goes on along ``rest``.

    ``first`` is the (cell, phase) it started from; ``chain`` its moves as (event, cell reached,
    phase there), the last one reaching ``rest``'s initial state. States ``0..len(chain) - 1`` are
    the chain's positions (a cell may come more than once); the model keeps ``model``'s task.
    """
    k = len(chain)
    cells = [first[0]] + [c for _, c, _ in chain[:-1]]
    phases = [first[1]] + [p for _, _, p in chain[:-1]]
    next_states: list[tuple[int, ...]] = [(j + 1 if j + 1 < k else k + rest.initial,)
                                          for j in range(k)]
    next_states += [tuple(map(k.__add__, out)) for out in rest.next_states]  # (shifted by k)
    tail = rest.remaining[rest.initial]
    return RobotModel(
        robot=model.robot, task=model.task, cells=cells + list(rest.cells),
        phases=phases + list(rest.phases),
        next_events=[(e,) for e, _, _ in chain] + list(rest.next_events),
        next_states=next_states,
        remaining=[tail + k - j for j in range(k)] + list(rest.remaining),
        initial=0, marked=rest.marked + k, delivery=model.delivery,
    )


class _Fleet:
    """The robots' state during planning.

    A robot follows its automaton (``models[i]``, state ``q[i]``) until it backs off. A robot
    that backs off while it heads for its goal then follows the shortest paths from its cell,
    read off the distance row of its goal (``row[i]``; ``q[i]`` is -1): its automaton is built
    only once the plan is done (:func:`descent_model`). One heading for its item gets a new
    automaton at once (``sidings.remodel``).
    """

    def __init__(self, models: Sequence[RobotModel], initial: Sequence[int], sidings: Sidings,
                 seed: int | None, budget: Budget | None = None) -> None:
        self.models = list(models)
        self.original = list(models)
        self.q = list(initial)
        self.sd = sidings
        self.nbr: list[list[Cell]] = sidings.neighbours.T.tolist()  # per cell: N, E, S, W
        self.delivery = models[0].delivery if models else 0
        self.rng = random.Random(0 if seed is None else seed)  # None: deterministic too
        self.here = [m.cells[q] for m, q in zip(models, initial, strict=True)]
        self.phase = [m.phases[q] for m, q in zip(models, initial, strict=True)]
        self.done = [q == m.marked for m, q in zip(models, initial, strict=True)]
        self.row: list[array[int] | None] = [None] * len(models)
        self.trail: list[list[tuple[Event, Cell, int]]] = [[] for _ in models]
        self.backed = [0] * len(models)  # moves of the trail up to the last back-off
        self.rest_of: dict[int, RobotModel | None] = {}  # None: shortest paths to its goal
        self.first = list(zip(self.here, self.phase, strict=True))
        self.at = {c: i for i, c in enumerate(self.here) if 0 < c < self.delivery}
        # A failed robot's cell: impassable but to its rescuer, until the rescuer has entered.
        self.locked: dict[Cell, int] = {
            m.task.item: i for i, m in enumerate(models)
            if m.task.rescue and m.task.item is not None and not sidings.passable[m.task.item]}
        self.opened: set[Cell] = set()  # such cells once their rescuer entered
        self._rows_to: dict[Cell, array[int]] = {}
        self._targets: dict[int, tuple[RobotModel, Cell | None]] = {}
        if sidings.paths is not None:
            goals = sorted({m.task.goal for m in models})
            for k in range(0, len(goals), 16):  # (a few ms each: the time limit holds)
                if budget is not None:
                    budget.check("computing distances for PIBT")
                sidings.paths.prefetch(goals[k:k + 16])

    def enterable(self, i: int, v: Cell) -> bool:
        """Robot ``i`` may stand in grid cell ``v`` (a move of its automaton)."""
        if v in self.locked:
            return self.locked[v] == i
        return bool(self.sd.passable[v]) or v in self.opened or v == self.models[i].task.item

    def may_back_off(self, i: int) -> bool:
        return (self.phase[i] in (TO_ITEM, TO_GOAL) and not self.models[i].task.rescue
                and 0 < self.here[i] < self.delivery and self.sd.paths is not None)

    def row_to(self, cell: Cell) -> array[int]:
        """The distances to ``cell`` (a goal, or the cell a robot picks its item from), kept
        for the search: an array, as reading one cell is much faster than numpy's, and read
        from the grid's cache once (a search on a map with more such cells than the cache
        holds would otherwise compute rows again at every step)."""
        row = self._rows_to.get(cell)
        if row is None:
            assert self.sd.paths is not None
            row = self._rows_to[cell] = array("i")
            # (from the bytes: array("i", row) reads the numpy row an element at a time)
            row.frombytes(self.sd.paths.dist(cell).astype(f"i{row.itemsize}").tobytes())
        return row

    def heuristic(self, i: int) -> array[int] | None:
        """Distances to the cell robot ``i`` heads for now (its item's access cell, or its
        goal), ``None`` without grid distances."""
        if self.sd.paths is None:
            return None
        m = self.models[i]
        if self.phase[i] >= TO_GOAL or m.task.item is None:
            return self.row_to(m.task.goal)
        got = self._targets.get(i)
        if got is None or got[0] is not m:  # near the item: a cell whose next state picks it
            got = self._targets[i] = (m, next(
                (m.cells[s] for s in range(m.num_states) if m.phases[s] == TO_ITEM
                 and any(m.phases[t] != TO_ITEM for t in m.next_states[s])), None))
        target = got[1]
        return None if target is None else self.row_to(target)

    def forward(self, i: int) -> list[tuple[Event, int, Cell, int]]:
        """The moves of robot ``i``'s automaton from where it is: (event, next state or -1,
        cell reached, events left after it)."""
        q, D = self.q[i], self.delivery
        if q >= 0:
            m = self.models[i]
            return [(e, t, m.cells[t], m.remaining[t])
                    for e, t in zip(m.next_events[q], m.next_states[q], strict=True)]
        here, row = self.here[i], self.row[i]
        assert row is not None
        d = row[here]
        base = 10 * self.models[i].robot
        if d == 0:
            return [(base + 5, -1, D, 0)]  # the delivery, south of the goal as in its model
        out = []
        for k, v in enumerate(self.nbr[here]):
            if v and row[v] == d - 1:
                out.append((base + _DIRECTIONS[k], -1, v, d))
        return out

    def remodel(self, i: int, v: Cell) -> RobotModel | None:
        """Robot ``i``'s automaton from cell ``v``, in its present phase."""
        return self.sd.remodel(task_from(self.models[i], self.q[i], v))

    def apply(self, i: int, e: Event, t: int, v: Cell, new: RobotModel | None,
              back: bool) -> None:
        """Robot ``i`` takes the move ``e`` to cell ``v`` (state ``t`` of its automaton, or of
        ``new``, or -1: along its goal's distances)."""
        old = self.here[i]
        if self.at.get(old) == i:
            del self.at[old]
        if new is not None:
            self.models[i], self.q[i] = new, new.initial
        elif back:
            self.q[i], self.row[i] = -1, self.row_to(self.models[i].task.goal)
        else:
            self.q[i] = t
        m, q = self.models[i], self.q[i]
        if q >= 0:
            self.phase[i] = m.phases[q]
            self.done[i] = q == m.marked
        else:
            self.done[i] = v == self.delivery
        self.here[i] = v
        if 0 < v < self.delivery:
            self.at[v] = i
            if self.locked.get(v) == i:
                del self.locked[v]
                self.opened.add(v)  # the rescuer docked: an ordinary cell from now on
        phase = DELIVERED if self.done[i] else self.phase[i]
        self.trail[i].append((e, v, phase))
        if back:
            self.backed[i] = len(self.trail[i])
            self.rest_of[i] = new


def pibt_plan(
    models: Sequence[RobotModel],
    initial: Sequence[int] | None = None,
    *,
    sidings: Sidings,
    budget: Budget | None = None,
    max_rounds: int | None = None,
    seed: int | None = None,
) -> tuple[list[Event], list[int], list[RobotModel], list[int]] | None:
    """A complete plan by PIBT (module docstring): ``(plan, rounds, models, initial)``, with the
    automata of the plan (chains for robots that backed off) and their initial states; ``None``
    if it does not deliver every robot within ``max_rounds`` rounds (default: a few times the
    longest trip plus the robots on the grid) or within ``budget`` (no verdict). ``seed`` breaks
    ties between equally good cells (``None`` as 0: the same inputs give the same plan).

    Examples
    --------
    Two robots head-on in the top row of a loop: robot 1 pushes robot 2 back a cell and passes.

    >>> from fleet.models.layout import Layout, parse_ascii
    >>> from fleet.models.batch import build_models
    >>> from fleet.supervision.yielding import grid_sidings
    >>> from fleet.types import Task
    >>> def grid(rows):
    ...     g = parse_ascii(rows)
    ...     return Layout(g.rows, g.cols, g.kinds, None, None, access="adjacent")
    >>> lay = grid([".....", ".###.", "....."])
    >>> ms = build_models(lay, [Task(1, 1, 4, position=2), Task(2, 5, 2, position=4)])
    >>> plan, rounds, ms2, q = pibt_plan(ms, sidings=grid_sidings(lay))
    >>> ms2[1].cells  # robot 2 backs off to 5, then follows its shortest path from there
    [4, 5, 4, 3, 2, 16]

    In a corridor with no way round, pushing gets nowhere (no verdict):

    >>> lay = grid([".....", "##.##"])
    >>> ms = build_models(lay, [Task(1, 1, 5, position=2), Task(2, 5, 1, position=4)])
    >>> pibt_plan(ms, sidings=grid_sidings(lay)) is None
    True
    """
    start = list(initial) if initial is not None else [m.initial for m in models]
    if not models:
        return [], [], [], []
    try:
        fl = _Fleet(models, start, sidings, seed, budget)
    except BudgetExceededError:
        return None  # (out of time while computing distances: no verdict)
    n = len(models)
    if max_rounds is None:
        longest = max(m.remaining[q] for m, q in zip(models, start, strict=True))
        max_rounds = 4 * longest + 2 * len(fl.at) + 100
    # Static priorities: robots on the grid first (the waiting ones push nobody), longest trip
    # first. The robot on top keeps top priority until it leaves the grid.
    order = sorted(range(n), key=lambda i: (fl.here[i] == 0, -fl.models[i].remaining[fl.q[i]],
                                            fl.models[i].robot))
    alive = [i for i in order if not fl.done[i]]
    plan: list[Event] = []
    rounds: list[int] = []
    old_limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old_limit, 4 * n + 100))  # one frame per robot pushed
    try:
        while alive:
            if len(rounds) >= max_rounds or (budget is not None
                                             and not budget.spend(len(alive), check_clock=True)):
                return None
            moves = _round(fl, alive)
            if not moves:
                return None  # nobody can move: it would stay so
            for i in _serialise(fl, moves):
                e, t, v, new, back = moves[i]
                fl.apply(i, e, t, v, new, back)
                plan.append(e)
            rounds.append(len(moves))
            alive = [i for i in alive if not fl.done[i]]
    finally:
        sys.setrecursionlimit(old_limit)
    out_models, out_initial = [], []
    for i in range(n):
        if budget is not None and i % 16 == 0 and budget.expired():
            return None  # (the automata of robots that backed off take a while: the time limit)
        if not fl.backed[i]:
            out_models.append(fl.original[i])
            out_initial.append(start[i])
            continue
        trail = fl.trail[i][: fl.backed[i]]
        rest = fl.rest_of[i]
        if rest is None:
            rest = descent_model(fl.original[i], trail[-1][1],
                                 fl.row_to(fl.original[i].task.goal), fl.nbr)
        out_models.append(chain_model(fl.original[i], trail, fl.first[i], rest))
        out_initial.append(0)
    return plan, rounds, out_models, out_initial


# A decided move: event, next state (-1: off its automaton's states), cell reached, a new
# automaton (a back-off towards its item) or None, and whether it backs off.
_Move = tuple[Event, int, Cell, "RobotModel | None", bool]


def _round(fl: _Fleet, alive: list[int]) -> dict[int, _Move]:
    """One PIBT round: the move of every robot that moves (the others wait)."""
    nxt: dict[int, _Move | None] = {}  # decided robots: their move, or None (waits)
    claim: dict[Cell, int] = {}  # cells held next round -> robot
    stack: set[Cell] = set()  # the cells of the robots pushing the one deciding now
    D, nbr, at, passable = fl.delivery, fl.nbr, fl.at, fl.sd.passable

    def decide(i: int, pushed: bool) -> bool:
        """Pick robot ``i``'s next cell; pushed, it must leave its cell and may not enter one
        in ``stack``. ``False``: it cannot, and waits."""
        here = fl.here[i]
        cands: list[tuple[int, int, _Move]] = []
        ahead = fl.forward(i)
        for e, t, v, left in ahead:
            if v == D:
                nxt[i] = (e, t, v, None, False)
                return True  # delivering is always possible
            if 0 < v < D and fl.enterable(i, v):
                cands.append((left, int(v in at), (e, t, v, None, False)))
        if pushed and fl.may_back_off(i):
            h = fl.heuristic(i)
            robot = fl.models[i].robot
            for k, v in enumerate(nbr[here]):
                if v == 0 or not passable[v] or v in fl.locked or any(v == a[2] for a in ahead):
                    continue
                est = int(h[v]) if h is not None else _FAR
                if est < _FAR:
                    cands.append((_FAR + est, int(v in at),
                                  (10 * robot + _DIRECTIONS[k], -1, v, None, True)))
        if len(cands) > 1:
            fl.rng.shuffle(cands)
            cands.sort(key=lambda x: (x[0], x[1]))
        for _, _, mv in cands:
            v = mv[2]
            if v in claim or v in stack:
                continue
            j = at.get(v)
            if j is not None and j in nxt and nxt[j] is None:
                continue  # it waits there
            if here == 0 and j is not None and j not in nxt:
                continue  # entering robots push nobody
            if mv[4] and fl.phase[i] == TO_ITEM:
                new = fl.remodel(i, v)
                if new is None:
                    continue
                mv = (mv[0], -1, v, new, True)
            claim[v] = i
            nxt[i] = mv
            if j is not None and j not in nxt:
                stack.add(here)
                ok = decide(j, True)  # noqa: F821 (deleted after the round)
                stack.discard(here)
                if not ok:
                    claim[v] = j  # it could not leave: it waits there
                    del nxt[i]
                    continue
            return True
        nxt[i] = None
        if 0 < here < D:
            claim[here] = i
        return False

    try:
        for i in alive:
            if i not in nxt:
                decide(i, False)
    finally:
        # ``decide`` refers to itself through its closure: without this the round's fleet
        # state stays alive in a reference cycle until the garbage collector runs.
        del decide
    return {i: mv for i, mv in nxt.items() if mv is not None}


def _serialise(fl: _Fleet, moves: dict[int, _Move]) -> list[int]:
    """The robots of a round's moves in an order in which each robot enters a cell only after
    the robot leaving it has left (leaders first; the pushes form no cycle)."""
    out: list[int] = []
    done: set[int] = set()
    for i0 in moves:
        chain = []
        i: int | None = i0
        while i is not None and i not in done:  # walk to the leader of its line
            chain.append(i)
            done.add(i)
            j = fl.at.get(moves[i][2])
            i = j if j is not None and j != i else None
        out.extend(reversed(chain))
    return out


def descent_model(model: RobotModel, cell: Cell, row: Sequence[int],
                  neighbours: Sequence[Sequence[int]]) -> RobotModel:
    """The automaton of ``model``'s robot heading for its goal from ``cell``: every shortest
    path there (moves down the goal's distance ``row``), then the delivery, as
    :func:`~fleet.models.automaton.build_model` builds it. ``neighbours[c]``: the neighbours of
    cell ``c`` in directions N, E, S, W (0: none), ``layout.neighbour_table.T.tolist()``."""
    r = model.robot
    goal = model.task.goal
    D = model.delivery
    index = {cell: 0}
    cells, frontier = [cell], [cell]
    # (a state's events by the set of its directions, as a bit mask: one tuple per set)
    events = [tuple(10 * r + d for k, d in enumerate(_DIRECTIONS) if mask >> k & 1)
              for mask in range(16)]
    next_events: list[tuple[Event, ...]] = []
    next_states: list[tuple[int, ...]] = []
    nbr = neighbours
    while frontier:
        nxt_frontier = []
        for c in frontier:
            d = row[c]
            if d == 0:
                next_events.append((10 * r + 5,))  # (the goal: the delivery, numbered last)
                next_states.append((-1,))
                continue
            mask, targets = 0, []
            for k, v in enumerate(nbr[c]):
                if v and row[v] == d - 1:
                    if v not in index:
                        index[v] = len(cells)
                        cells.append(v)
                        nxt_frontier.append(v)
                    mask |= 1 << k
                    targets.append(index[v])
            next_events.append(events[mask])
            next_states.append(tuple(targets))
        frontier = nxt_frontier
    done = len(cells)
    next_states[index[goal]] = (done,)
    remaining = [row[c] + 1 for c in cells] + [0]
    return RobotModel(
        robot=r, task=replace(model.task, position=cell, carrying=model.task.item is not None),
        cells=cells + [D], phases=[TO_GOAL] * len(cells) + [DELIVERED],
        next_events=next_events + [()], next_states=next_states + [()], remaining=remaining,
        initial=0, marked=done, delivery=D,
    )
