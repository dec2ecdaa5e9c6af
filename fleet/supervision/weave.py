"""Weaving a robot's trip into a running plan, every other robot keeping its automaton and its
moves.

A plan is seen as the order of its moves per robot and per cell (each robot enters a cell after
the one before it has left): any plan that keeps these orders is collision-free. When one robot
needs a new trip (a rescuer entering the grid, a robot whose route a box cut), :func:`weave`
keeps the plan of everyone else and fits the new trip in. The moves that have to wait for the
robot woven in are those entering a given cell (the failed robot's, for a rescuer; the one the
robot stands in, for a new route) and all that follow them in either order; the others keep their
rounds. The robot is planned in space-time around the others as they were planned, up to where a
robot waits for it (there that robot holds its cell from its arrival on, for good), and enters
each cell after those others, before the robots that wait. Each waiting move then takes the first
round its robot and its cell allow, after the robot woven in. So nothing waits for anything that
waits for it: the plan is valid by construction (and verified like every plan). It fails only
when the robot finds no way around the robots that wait for it.
"""

from __future__ import annotations

from collections.abc import Sequence

from fleet.models.automaton import RobotModel
from fleet.supervision.reservations import Reservations, plan_robot
from fleet.supervision.spacetime import EXPANSIONS_PER_EVENT
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.timed import order_round
from fleet.types import Cell, Event

__all__ = ["weave"]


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
    states, _, _ = plan_robot(rm, initial[new], res, set(avoid), max_expansions, tail_walls=held)
    if states is None:
        return None
    mine = [(t, rm.event_to(states[t], states[t + 1]),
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
                b = m.after_or_none(state[i], e)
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
    """One plan: the steps that need not wait at their rounds, the woven robot's (``mine``) at
    its rounds, and each step that waits as early as its robot, and the cell it enters, allow
    (after every earlier visitor and the woven robot)."""
    free: dict[Cell, int] = {}  # cell -> the last round a step not waiting, or mine, leaves it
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
                free[a] = max(free.get(a, -1), t)  # the next visitor of a follows this step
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
