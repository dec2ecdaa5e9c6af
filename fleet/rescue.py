"""The rescue of a failed robot: where the rescuer starts and leaves, and a plan that sends it
first.

A failed robot stops in its cell; a rescue robot enters the grid, drives into that cell (it
docks: from then on the failed robot is its load) and leaves by a goal cell. The failed robot's
cell is an obstacle to everyone else until the rescuer has docked (the verifier's check 6,
:func:`fleet.verify.verify_supervisor`), an ordinary cell afterwards.

:func:`rescue_plan` is the cheapest reconfiguration after a failure: the rest of the previous
plan, the failed robot's moves taken out and the rescuer's trip woven in, every other robot keeping
its automaton and its moves. It sees the plan as the order of its moves per robot and per cell
(each robot enters a cell after the one before it has left): any plan that keeps these orders is
collision-free. The moves that have to wait for the rescue are those entering the failed robot's
cell and all that follow them in either order; the others keep their rounds. The rescuer is
planned in space-time around the others as they were planned, up to where a robot waits for the
rescue (there it holds its cell for good), and enters each cell after those others, before the
robots that wait. Each waiting move then takes the first round its robot and its cell allow, after
the rescuer. So nothing waits for anything that waits for it: the plan is valid by construction
(and verified like every plan). It fails only when the rescuer finds no way around the robots that
wait.
"""

from __future__ import annotations

from collections.abc import Sequence

from fleet.automaton import RobotModel
from fleet.layout import Layout
from fleet.spacetime import EXPANSIONS_PER_EVENT, Reservations, order_round, plan_robot
from fleet.supervisor import Supervisor
from fleet.types import Cell, Event

__all__ = ["rescue_ends", "rescue_plan", "weave"]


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
        :data:`~fleet.spacetime.EXPANSIONS_PER_EVENT` per event and round).
    """
    item = models[rescuer].task.item
    if item is None or models[rescuer].robot in prev.robots:
        return None
    return weave(prev, models, initial, rescuer, {item}, avoid=avoid,
                 max_expansions=max_expansions)


def weave(
    prev: Supervisor, models: Sequence[RobotModel], initial: Sequence[int], new: int,
    roots: set[Cell], frozen: Sequence[int] = (), avoid: set[Cell] | frozenset[Cell] = frozenset(),
    max_expansions: int | None = None,
) -> tuple[list[Event], list[int]] | None:
    """``(plan, rounds)``: the rest of ``prev`` with robot ``new``'s trip (along its automaton in
    ``models``) woven in; ``None`` if it finds no way or ``prev`` is not the others' plan.

    The moves of the others that enter a cell of ``roots`` (for a rescuer, the failed robot's
    cell; for a robot with a new route, the cell it stands in), and all that follow them, wait
    for ``new`` (module docstring). The robots ``frozen`` stand in their cells with no plan yet
    (to be woven next): their cells are held for good and entering them waits too, so the plan
    returned is complete only when ``frozen`` is empty. The others must have their moves of
    ``prev`` defined in their automata in ``models`` (robots of ``prev`` not in ``models`` drop
    out).
    """
    got = _steps(prev, models, initial, {new, *frozen})
    if got is None:
        return None  # a robot whose moves in prev are not its automaton's: not its plan
    steps, events = got
    rm = models[new]
    delivery = rm.delivery
    held_now = {models[i].cells[initial[i]] for i in frozen}
    waits = _waiting(steps, roots | held_now, delivery)
    # The robot's way, in time, around every robot as planned up to where it would wait for it:
    # there it holds its cell from its arrival on, for good (the frozen ones from the start).
    res = Reservations(delivery)
    held: set[Cell] = set(held_now)
    tracks: dict[int, list[Cell]] = {i: [models[i].cells[initial[i]]]
                                     for i in {s[0] for s in steps} | set(frozen)}
    for k, (i, a, b, t) in enumerate(steps):
        if i in waits and k >= waits[i]:
            if k == waits[i]:
                held.add(a)
            continue
        tr = tracks[i]
        tr.extend([tr[-1]] * (t + 1 - len(tr)))
        tr.append(b)
    end = max((len(tr) for tr in tracks.values()), default=0) + 1
    for i, tr in tracks.items():
        if i in waits or i in frozen:
            tr.extend([tr[-1]] * (end - len(tr)))  # held until the horizon (then: tail walls)
        res.reserve(i, tr)
    if max_expansions is None:
        max_expansions = EXPANSIONS_PER_EVENT * (rm.remaining[initial[new]] + res.horizon + 1)
    states, _ = plan_robot(rm, initial[new], res, set(avoid), max_expansions, tail_walls=held)
    if states is None:
        return None
    mine = [(t, next(e for e, b in rm.succ[states[t]] if b == states[t + 1]),
             rm.cells[states[t]], rm.cells[states[t + 1]])
            for t in range(len(states) - 1) if states[t] != states[t + 1]]
    return _woven(steps, events, waits, mine, delivery)


Step = tuple[int, Cell, Cell, int]
"""One event of a plan: (robot index, cell it leaves, cell it enters, round)."""


def _steps(
    prev: Supervisor, models: Sequence[RobotModel], initial: Sequence[int], skip: set[int]
) -> tuple[list[Step], list[Event]] | None:
    """The events of ``prev`` of the robots in ``models`` but the indices ``skip``, in plan
    order, replayed in their automata (``None`` if one is not defined there)."""
    index = {m.robot: i for i, m in enumerate(models)}
    state = list(initial)
    out: list[Step] = []
    events: list[Event] = []
    k = 0
    for t, n in enumerate(prev.rounds):
        for e in prev.plan[k : k + n]:
            i = index.get(e // 10)
            if i is not None and i not in skip:
                m = models[i]
                b = next((bb for ee, bb in m.succ[state[i]] if ee == e), None)
                if b is None:
                    return None
                out.append((i, m.cells[state[i]], m.cells[b], t))
                events.append(e)
                state[i] = b
        k += n
    if any(i not in skip and state[i] != m.marked for i, m in enumerate(models)):
        return None  # no plan in prev, or its moves there do not deliver it in this automaton
    return out, events


def _waiting(steps: list[Step], cells: set[Cell], delivery: Cell) -> dict[int, int]:
    """Robot index -> the index of its first step that has to wait: entering one of ``cells``,
    or following (in its own order, or into a cell after its last visitor) a step that waits."""
    last: dict[int, int] = {}  # robot -> its previous step
    leaver: dict[Cell, int] = {}  # cell -> the step that last left it
    late = bytearray(len(steps))
    out: dict[int, int] = {}
    for k, (i, a, b, _) in enumerate(steps):
        p = last.get(i)
        q = leaver.get(b) if 0 < b < delivery else None
        if b in cells or (p is not None and late[p]) or (q is not None and late[q]):
            late[k] = 1
            out.setdefault(i, k)
        last[i] = k
        if 0 < a < delivery:
            leaver[a] = k
    return out


def _woven(
    steps: list[Step], events: list[Event], waits: dict[int, int],
    mine: list[tuple[int, Event, Cell, Cell]], delivery: Cell,
) -> tuple[list[Event], list[int]]:
    """One plan: the steps that need not wait at their rounds, the rescuer's at its rounds, and
    each step that waits as early as its robot, and the cell it enters, allow (after every
    earlier visitor and the rescuer)."""
    free: dict[Cell, int] = {}  # cell -> the last round a step not waiting or the rescuer leaves it
    for k, (i, a, _, t) in enumerate(steps):
        if 0 < a < delivery and not (i in waits and k >= waits[i]):
            free[a] = max(free.get(a, -1), t)
    for t, _, a, _ in mine:
        if 0 < a < delivery:
            free[a] = max(free.get(a, -1), t)
    by_round: dict[int, list[tuple[Event, Cell, Cell]]] = {}
    last: dict[int, int] = {}  # robot -> round of its previous step
    for k, (i, a, b, t) in enumerate(steps):
        if i in waits and k >= waits[i]:
            t = max(last.get(i, -1) + 1, free.get(b, -1) if 0 < b < delivery else 0)
            if 0 < a < delivery:
                free[a] = t  # the next visitor of a follows this step
        last[i] = t
        by_round.setdefault(t, []).append((events[k], a, b))
    for t, e, a, b in mine:
        by_round.setdefault(t, []).append((e, a, b))
    plan: list[Event] = []
    rounds: list[int] = []
    for t in sorted(by_round):
        plan += order_round(by_round[t], delivery)
        rounds.append(len(by_round[t]))
    return plan, rounds
