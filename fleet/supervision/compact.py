"""Plans re-timed as early as possible under the round rule (DESIGN.md).

A planner's rounds are often looser than its moves need: :func:`compact_plan` moves every event
to the earliest round its robot's previous move and the previous occupant of its target cell
allow, keeping each robot's path and each cell's order of occupants, so the plan stays
collision-free and takes at most as many rounds.
"""

from __future__ import annotations

from collections.abc import Sequence

from fleet.errors import BudgetExceededError
from fleet.models.automaton import RobotModel
from fleet.supervision.budget import Budget
from fleet.types import Event

__all__ = ["compact_plan"]


def compact_plan(
    models: Sequence[RobotModel], initial: Sequence[int], plan: Sequence[Event],
    *, budget: Budget | None = None, rounds: Sequence[int] | None = None,
) -> tuple[list[Event], list[int]]:
    """Re-time a plan as early as possible under the round rule; returns ``(plan, rounds)``.

    With a ``budget`` whose time runs out meanwhile, the plan as it was and its ``rounds`` are
    returned (a valid plan, not compacted), or without ``rounds``
    :class:`~fleet.errors.BudgetExceededError` is raised.

    Each event goes into the earliest round after its robot's previous event, and not before
    the round in which the previous occupant of its target cell (in plan order) leaves it; the
    same round is allowed, with the leader first. Every such dependency points to an earlier
    event of the plan, so the events sorted by (round, plan position) are again a collision-free
    plan; each robot keeps its path and each cell its order of occupants, and no round is longer
    than the input's.
    """
    index = {m.robot: i for i, m in enumerate(models)}
    delivery = models[0].delivery if models else 0
    pos = list(initial)
    last_round = [-1] * len(models)
    exit_round: dict[int, int] = {}
    slot: list[int] = []
    for p, e in enumerate(plan):
        if budget is not None and not p & 4095 and budget.expired():
            if rounds is None:
                raise BudgetExceededError(
                    f"search budget ({budget.describe()}) exhausted compacting the plan")
            return list(plan), list(rounds)
        i = index[e // 10]
        m = models[i]
        src = m.cells[pos[i]]
        nxt = m.next_states[pos[i]][m.next_events[pos[i]].index(e)]  # (m.after, inline)
        dst = m.cells[nxt]
        k = last_round[i] + 1
        if 0 < dst < delivery:
            k = max(k, exit_round.get(dst, 0))
        slot.append(k)
        last_round[i] = k
        if 0 < src < delivery:
            exit_round[src] = k
        pos[i] = nxt
    order = sorted(range(len(plan)), key=lambda p: (slot[p], p))
    new_plan = [plan[p] for p in order]
    counts: dict[int, int] = {}
    for k in slot:
        counts[k] = counts.get(k, 0) + 1
    return new_plan, [counts[k] for k in sorted(counts)]
