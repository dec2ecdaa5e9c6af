"""A plan under execution, taken a piece at a time (the controller's view of paper 3.2-3.3).

The schedule of a plan (:func:`fleet.physical.executor.schedule`) is computed once. Bringing the robots up
to a time ``until`` takes the moves commanded before it, in command order, without touching the
rest: a look at the fleet that changes nothing does not cut the plan, so the robots run on exactly
as scheduled. Only a change (an order, a box, a failure) asks for :meth:`PlanRun.rest`, the events
not yet commanded, as a plan from the state the commanded moves reach.

Why the rest is a collision-free plan: the moves commanded before any time are closed under the
schedule's dependencies (a robot's own previous move; under the dependency policy the previous
occupant's exit of the target cell; under the rounds policy every earlier round), so the events
left, in plan order, are a suffix of a collision-free sequence from the state reached. Each round
keeps the events it has left, and those are still moves of distinct robots.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from fleet.models.automaton import RobotModel
from fleet.physical.dependency import Reusable, Schedule
from fleet.physical.moves import Move
from fleet.supervision.supervisor import Supervisor
from fleet.types import Event, RobotId

__all__ = ["PlanRun", "rest_of"]


class PlanRun:
    """Execution progress of ``sup`` along its schedule ``moves`` (plan order).

    Parameters
    ----------
    sup
        The plan being executed.
    moves
        Its schedule: one :class:`~fleet.physical.executor.Move` per plan event, in plan order.
    """

    def __init__(self, sup: Supervisor, moves: Sequence[Move]) -> None:
        if len(moves) != len(sup.plan):
            raise ValueError(f"a schedule of {len(moves)} moves for a plan of {len(sup.plan)}")
        self.sup = sup
        self.schedule = moves if isinstance(moves, Schedule) else None
        self.moves = list(moves)
        if self.schedule is not None:  # (its columns hold the command times)
            self.order: list[int] = np.argsort(self.schedule.columns["command"],
                                               kind="stable").tolist()  # ties: plan order
        else:
            commands = [mv.command for mv in self.moves]
            self.order = sorted(range(len(self.moves)), key=commands.__getitem__)  # stable
        self.taken = 0
        """How many moves (in command order) have been commanded."""
        self.done = bytearray(len(self.moves))
        self.state = list(sup.initial)
        """Local state of each robot (supervisor order) once its commanded moves report."""
        self._index = {m.robot: i for i, m in enumerate(sup.models)}

    @property
    def complete(self) -> bool:
        return self.taken == len(self.moves)

    def take(
        self, until: float, detect: Callable[[Move], float | None] | None = None
    ) -> tuple[list[Move], float, Move | None]:
        """Command every move due before ``until`` or before a change that one of them reveals.

        ``detect(move)`` is the time at which ``move`` reveals a change (or ``None``); the
        earliest such time cuts the execution there. Returns the moves commanded (plan order),
        the cut time and the move that revealed a change (``None``: cut at ``until``).
        """
        moves, order = self.moves, self.order
        cut, trigger = until, None
        k = self.taken
        while k < len(order) and moves[order[k]].command < cut:
            mv = moves[order[k]]
            if detect is not None:
                when = detect(mv)
                if when is not None and when < cut:
                    cut, trigger = when, mv
            k += 1
        # A later detection lowered the cut: moves commanded at or after it stay untaken.
        picked = [p for p in order[self.taken : k] if moves[p].command < cut]
        picked.sort()
        for p in picked:
            self.done[p] = 1
        self.taken += len(picked)
        out = [moves[p] for p in picked]
        index, state = self._index, self.state
        for mv in out:
            state[index[mv.robot]] = mv.after
        return out, cut, trigger

    def commit(self, p: int) -> Move:
        """Command the move at plan position ``p`` now, out of the schedule's time order (the
        scheduling service commands a move when its robots' reports allow it,
        :mod:`fleet.service.engine`); its robot's earlier moves must be commanded already,
        which keeps the moves commanded closed under the plan's dependencies."""
        if self.done[p]:
            raise ValueError(f"the move at plan position {p} is commanded already")
        mv = self.moves[p]
        self.done[p] = 1
        self.taken += 1
        self.state[self._index[mv.robot]] = mv.after
        return mv

    def in_flight(self, now: float) -> list[Move]:
        """Commanded moves that report after ``now``."""
        return [self.moves[p] for p in self.order[: self.taken] if self.moves[p].report > now]

    def last_report(self) -> float:
        return max((self.moves[p].report for p in self.order[: self.taken]), default=-math.inf)

    def rest(
        self,
    ) -> tuple[Supervisor, dict[RobotId, list[tuple[int, Event, int]]],
               Mapping[RobotId, list[Move]]]:
        """The events not yet commanded, as a plan from :attr:`state` (module docstring); each
        robot's moves in it as ``(round, event, local state reached)``; and its scheduled
        moves not yet commanded (for a schedule that keeps them: a
        :class:`~fleet.physical.dependency.Reusable` if the schedule has columns)."""
        moves = self.moves
        if self.schedule is not None:  # (read off its columns)
            events, after = self.schedule.columns["event"], self.schedule.columns["after"]
        else:
            events = np.fromiter((mv.event for mv in moves), dtype=np.int64, count=len(moves))
            after = np.fromiter((mv.after for mv in moves), dtype=np.int64, count=len(moves))
        rest, timed, at = rest_of(self.sup, self.state, self.done, events, after)
        untaken = {r: list(map(moves.__getitem__, pos.tolist())) for r, pos in at.items()}
        if self.schedule is None:
            return rest, timed, untaken
        return rest, timed, Reusable(untaken, at, self.schedule)

    def model_of(self, r: RobotId) -> RobotModel:
        return self.sup.models[self._index[r]]


def rest_of(
    sup: Supervisor, state: Sequence[int], done: bytearray, events: np.ndarray,
    after: np.ndarray,
) -> tuple[Supervisor, dict[RobotId, list[tuple[int, Event, int]]], dict[RobotId, np.ndarray]]:
    """The events of ``sup`` not ``done`` as a plan from ``state`` (each round keeps its events
    left, in order; rounds left empty are dropped), each robot's events in it as ``(round,
    event, local state reached)``, and their positions in ``sup``'s plan. ``events`` and
    ``after`` are the plan's events and the local states they reach, as arrays."""
    left = np.flatnonzero(np.frombuffer(done, dtype=np.uint8) == 0)
    of_round = np.repeat(np.arange(len(sup.rounds), dtype=np.int64), sup.rounds)[left]
    renumbered = np.zeros(len(left), dtype=np.int64)
    if len(left):
        renumbered[1:] = np.cumsum(of_round[1:] != of_round[:-1])
    sizes = np.bincount(renumbered).tolist() if len(left) else []
    ev = events[left]
    by_robot = np.argsort(ev // 10, kind="stable")
    robots = (ev // 10)[by_robot]
    cuts = [0, *(np.flatnonzero(robots[1:] != robots[:-1]) + 1).tolist(), len(left)]
    pos_a = left[by_robot]
    pos = pos_a.tolist()
    round_of = renumbered[by_robot].tolist()
    event_of = ev[by_robot].tolist()
    after_of = after[left][by_robot].tolist()
    timed: dict[RobotId, list[tuple[int, Event, int]]] = {}
    at: dict[RobotId, np.ndarray] = {}
    groups = range(len(cuts) - 1) if len(left) else range(0)
    for g in sorted(groups, key=lambda g: pos[cuts[g]]):  # robots by their first event left
        a, b = cuts[g], cuts[g + 1]
        r = event_of[a] // 10
        timed[r] = list(zip(round_of[a:b], event_of[a:b], after_of[a:b], strict=True))
        at[r] = pos_a[a:b]
    return Supervisor.from_plan(sup.models, state, ev.tolist(), sizes, sup.stats), timed, at
