"""Shorter plans by replanning neighbourhoods: the robots that finish last and those in their way.

A prioritized space-time plan (:mod:`fleet.supervision.spacetime`) is only as good as its
priority order: at 1,000 robots a few robots planned late wait a hundred rounds and more behind
robots planned before them, and they set the makespan. :func:`improve` takes such a plan and,
as large neighbourhood search does for multi-agent path finding, destroys part of it and
plans that part again around the rest: the robots still moving in the last rounds, and
(breadth first) the robots that held the cells they waited for, are planned again, first and
in that order, with every other robot keeping its timed moves. A new plan replaces the old
only if it takes fewer rounds.

Each candidate is a complete plan of :func:`~fleet.supervision.spacetime.prioritized_plan`:
kept robots keep moves that were collision-free among themselves, the others are planned around
them (a robot in the waiting area can always wait there until the grid clears, so it always
gets a plan), so the result is again a collision-free plan along every robot's own automaton
and its prefix closure a nonblocking supervisor; the caller verifies it like any other. A
candidate that cannot be planned (a robot on the grid cut off by kept moves) is dropped.

The work is bounded by states, so that the same inputs give the same plan on any machine: the
candidates together spend :data:`SHARE` of the states the first plan took (and at most one
robot's search more: the one under way when the share is spent finishes), and start only if
the budget has that much left (a caller's time limit still stops them: where it binds,
the plan kept depends on the machine's speed).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from fleet.errors import BudgetExceededError
from fleet.models.automaton import RobotModel
from fleet.supervision.budget import Budget
from fleet.supervision.compact import compact_plan
from fleet.supervision.spacetime import StuckError, prioritized_plan
from fleet.supervision.timed import Timed, per_round, timed_events
from fleet.types import Event

__all__ = ["NEIGHBOURHOODS", "SHARE", "improve", "neighbourhood"]

NEIGHBOURHOODS = ((0.1, 80), (0.1, 40), (0.2, 80))
"""``(tail, size)`` of the neighbourhoods tried, in turn after each candidate that is no
shorter (back to the first after one that is): the robots still moving in the last ``tail``
of the rounds and those in their way, at most ``size`` robots."""
SHARE = 0.4
"""States all candidates may spend, as a share of the states the first plan took (see the module
docstring)."""


def neighbourhood(
    models: Sequence[RobotModel], start: Sequence[int], timed: dict[int, Timed], rounds: int,
    tail: float, size: int,
) -> list[int]:
    """Robot indices to plan again, in that order: those whose last move comes in the last
    ``tail`` of the ``rounds`` (latest first), then, breadth first, the robots holding a cell
    one of them waited to enter (a cell of a state its automaton could move to), at most
    ``size`` robots in all."""
    index = {m.robot: i for i, m in enumerate(models)}
    delivery = models[0].delivery
    states = {index[r]: per_round(start[index[r]], t) for r, t in timed.items() if t}
    held: dict[tuple[int, int], int] = {}
    for i, st in states.items():
        cells = models[i].cells
        for t, s in enumerate(st):
            if 0 < cells[s] < delivery:
                held[(t, cells[s])] = i
    last = rounds - max(1, int(rounds * tail))
    finish = {i: len(st) - 2 for i, st in states.items()}  # (the round of its last move)
    chosen = sorted((i for i in states if finish[i] >= last), key=lambda i: (-finish[i], i))
    seen = set(chosen)
    frontier = list(chosen)
    while frontier and len(chosen) < size:
        ahead: list[int] = []
        for i in frontier:
            m, st = models[i], states[i]
            for t in range(len(st) - 1):
                if st[t] != st[t + 1]:
                    continue
                for s2 in m.next_states[st[t]]:
                    j = held.get((t + 1, m.cells[s2]))
                    if j is not None and j not in seen:
                        seen.add(j)
                        chosen.append(j)
                        ahead.append(j)
        frontier = ahead
    return chosen[:size]


def improve(
    models: Sequence[RobotModel], start: Sequence[int], plan: list[Event], rounds: list[int],
    budget: Budget, first_states: int,
) -> tuple[list[Event], list[int]]:
    """``(plan, rounds)`` made shorter where a replanned neighbourhood allows (the module
    docstring); ``first_states`` is what the plan took to find, of which :data:`SHARE` may be
    spent. Returns the input if the budget has not that much left."""
    allowance = int(SHARE * first_states)
    if budget.max_states is not None and budget.max_states - budget.used < allowance:
        return plan, rounds
    index = {m.robot: i for i, m in enumerate(models)}
    spent, k = 0, 0
    timed = timed_events(models, start, rounds, plan)  # (again only when the plan changes)
    while k < len(NEIGHBOURHOODS) and spent < allowance:
        tail, size = NEIGHBOURHOODS[k]
        again = neighbourhood(models, start, timed, len(rounds), tail, size)
        chosen = set(again)
        keep = {index[r]: t for r, t in timed.items() if index[r] not in chosen}
        # Each candidate gets the states left of the allowance (and the caller's time left),
        # so that all of them together never spend more.
        left = None if budget.deadline is None else max(0.0, budget.deadline - time.perf_counter())
        own = Budget(allowance - spent, left)
        try:
            p2, r2 = prioritized_plan(models, start, keep=keep, first=again, budget=own)
            p2, r2 = compact_plan(models, start, p2, budget=own, rounds=r2)
        except (BudgetExceededError, StuckError):
            break
        finally:
            spent += own.used
            budget.spend(own.used)
        if len(r2) < len(rounds):
            plan, rounds, k = p2, r2, 0
            timed = timed_events(models, start, rounds, plan)
        else:
            k += 1
    return plan, rounds
