"""Timed plans: each robot's moves by round, and the one string of events they make.

A space-time planner (:mod:`fleet.supervision.spacetime`, :mod:`~fleet.supervision.weave`)
plans each robot as ``(round, event, local state reached)`` triples (:data:`Timed`). A
supervisor's plan is one string of events cut into rounds: within a round, a robot that
enters a cell another robot leaves in the same round comes after it (:func:`order_round`), so
that the string, replayed event by event, never puts two robots in one cell.
:func:`merge_moves` makes that string from every robot's timed moves; :func:`insert_moves`
adds new robots' moves to a kept plan's rounds, keeping the kept robots' order. The other way,
:func:`timed_events` cuts a plan into each robot's timed moves, and :func:`split_rounds` cuts
a plan into rounds (maximal runs of events of distinct robots).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from fleet.models.automaton import RobotModel
from fleet.supervision.reservations import Reservations
from fleet.types import Event

__all__ = ["Timed", "insert_moves", "merge_moves", "order_round", "per_round", "split_rounds",
           "timed_events", "timed_moves", "track"]

Timed = list[tuple[int, Event, int]]
"""One robot's plan: ``(round, event, local state reached)`` in round order."""


def per_round(start: int, timed: Sequence[tuple[int, Event, int]]) -> list[int]:
    """Local states at rounds ``0, 1, ...`` of a robot whose moves happen at the given rounds."""
    out = [start]
    for t, _, b in timed:
        out.extend([out[-1]] * (t + 1 - len(out)))
        out.append(b)
    return out


def track(model: RobotModel, start: int, timed: Sequence[tuple[int, Event, int]]) -> list[int]:
    """Cells at rounds ``0, 1, ...`` of a robot whose moves happen at the given rounds."""
    cells = model.cells
    return [cells[s] for s in per_round(start, timed)]


def timed_moves(model: RobotModel, states: Sequence[int]) -> Timed:
    """The moves of a robot whose local state at round ``t`` is ``states[t]``."""
    out: Timed = []
    for t in range(len(states) - 1):
        a, b = states[t], states[t + 1]
        if a != b:
            out.append((t, model.event_to(a, b), b))
    return out


def timed_events(
    models: Sequence[RobotModel], initial: Sequence[int], rounds: Sequence[int],
    plan: Sequence[Event],
) -> dict[int, Timed]:
    """Robot number -> its ``(round, event, state reached)`` in a plan cut into rounds."""
    index = {m.robot: i for i, m in enumerate(models)}
    state = list(initial)
    out: dict[int, Timed] = {}
    k = 0
    for t, n in enumerate(rounds):
        for e in plan[k : k + n]:
            i = index[e // 10]
            b = models[i].after(state[i], e)
            state[i] = b
            out.setdefault(e // 10, []).append((t, e, b))
        k += n
    return out


def order_round(mv: list[tuple[Event, int, int]], delivery: int) -> list[Event]:
    """Events ``(event, src, dst)`` of one round, each after the robot leaving its target."""
    if len(mv) == 1:
        return [mv[0][0]]
    leaving = {src: k for k, (_, src, _) in enumerate(mv) if 0 < src < delivery}
    done = [False] * len(mv)
    out: list[Event] = []
    for k0 in range(len(mv)):
        chain = []
        k: int | None = k0
        while k is not None and not done[k]:
            done[k] = True
            chain.append(k)
            k = leaving.get(mv[k][2])  # the robot leaving the cell this one enters
        out.extend(mv[j][0] for j in reversed(chain))
    return out


def insert_moves(
    models: Sequence[RobotModel], pos: Sequence[int], plans: Sequence[Timed | None],
    keep: Mapping[int, Timed], base: tuple[Sequence[Event], Sequence[int]], res: Reservations,
) -> tuple[list[Event], list[int]]:
    """The kept robots' events in ``base``'s order, the others' inserted by round."""
    delivery = res.delivery
    kept = {models[i].robot for i in keep}
    index = {m.robot: i for i, m in enumerate(models)}
    events, sizes = base
    rounds: list[list[Event]] = []
    k = 0
    for n in sizes:
        rounds.append([e for e in events[k : k + n] if e // 10 in kept])
        k += n
    added: dict[int, list[tuple[Event, int, int]]] = {}
    for i, timed in enumerate(plans):
        if not timed or i in keep:
            continue
        cells = models[i].cells
        src = cells[pos[i]]
        for t, e, b in timed:
            added.setdefault(t, []).append((e, src, cells[b]))
            src = cells[b]
    for t in sorted(added):
        while len(rounds) <= t:
            rounds.append([])
        if not _place_all(rounds[t], added[t], t, res, index):
            mv = [(e, res.cell_of(index[e // 10], t), res.cell_of(index[e // 10], t + 1))
                  for e in rounds[t]]
            rounds[t] = order_round(mv + added[t], delivery)
    plan = [e for r in rounds for e in r]
    return plan, [len(r) for r in rounds if r]


def _place_all(
    lst: list[Event], new: list[tuple[Event, int, int]], t: int, res: Reservations,
    index: Mapping[int, int],
) -> bool:
    """Insert ``new`` moves into round ``t``'s ordered events ``lst`` in place: each right after
    the robot leaving the cell it enters, and before the robot entering the cell it leaves.
    ``False`` (``lst`` untouched) if some move has no such position: reorder the round."""
    d = res.delivery
    placed = list(lst)
    todo = list(new)
    while todo:
        left = []
        for e, src, dst in todo:
            i = index[e // 10]
            lead = res.holder(dst, t) if 0 < dst < d else None
            at = 0
            if lead is not None and lead != i and lead >= 0:  # (not a failed robot's hold)
                rl = _robot_number(placed, lead, index)
                if rl is None:
                    left.append((e, src, dst))  # its leader is a new move not placed yet
                    continue
                at = rl + 1
            fol = res.holder(src, t + 1) if 0 < src < d else None
            if fol is not None and fol != i and fol >= 0:
                rf = _robot_number(placed, fol, index)
                if rf is not None and rf < at:
                    return False
            placed.insert(at, e)
        if len(left) == len(todo):
            return False
        todo = left
    lst[:] = placed
    return True


def _robot_number(lst: list[Event], i: int, index: Mapping[int, int]) -> int | None:
    """Position in ``lst`` of the event of the robot with index ``i``."""
    for k, e in enumerate(lst):
        if index[e // 10] == i:
            return k
    return None


def merge_moves(
    models: Sequence[RobotModel], pos: Sequence[int], plans: Sequence[Timed | None], delivery: int
) -> tuple[list[Event], list[int]]:
    """One plan from per-robot timed moves: leaders before followers in each round."""
    moves: dict[int, list[tuple[Event, int, int]]] = {}
    for i, timed in enumerate(plans):
        if not timed:
            continue
        cells = models[i].cells
        src = cells[pos[i]]
        for t, e, b in timed:
            dst = cells[b]
            moves.setdefault(t, []).append((e, src, dst))
            src = dst
    plan: list[Event] = []
    rounds: list[int] = []
    for t in sorted(moves):
        plan.extend(order_round(moves[t], delivery))
        rounds.append(len(moves[t]))
    return plan, rounds


def split_rounds(models: Sequence[RobotModel], plan: Sequence[Event]) -> list[int]:
    """Cut a plan into maximal runs of events of distinct robots (the rounds)."""
    rounds: list[int] = []
    seen: set[int] = set()
    for e in plan:
        r = e // 10
        if r in seen:
            rounds.append(len(seen))
            seen = set()
        seen.add(r)
    if seen:
        rounds.append(len(seen))
    return rounds
