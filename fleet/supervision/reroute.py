"""Rerouting a robot that a change cuts off: keep going with the traffic, then turn off.

When a box or a failed robot blocks a robot's planned route, its automaton is rebuilt from the
cell it stands in (all shortest paths around the obstacle). In a busy aisle that can be useless:
the new shortest route may lead back against a stream of robots that follow it along its old
route, and it can neither wait (they come through its cell) nor turn (the stream blocks the way).
Real drivers go on with the traffic and turn off at the next junction. :func:`continuation_model`
builds that automaton: the robot's old route for its first ``k`` moves, then every shortest path
from there to its goal; :func:`turn_points` proposes the moves ``k`` after which the old route
turns (junctions) before it reaches the obstacle.

The automaton is deterministic (the first ``k`` states have one event each) and acyclic, like
every model; plans over it are checked by the independent verifier like every plan. It is a
deviation from the paper's shortest-path models, used only where those leave the robot stuck.
"""

from __future__ import annotations

from collections.abc import Sequence

from fleet.models.automaton import TO_GOAL, GridPaths, RobotModel, build_model
from fleet.models.layout import Layout
from fleet.types import Cell, Event, Task

__all__ = ["continuation_model", "turn_points"]


def turn_points(
    route: Sequence[Cell], blocked: set[Cell] | frozenset[Cell], delivery: Cell
) -> list[int]:
    """Moves ``k`` (1-based) after which ``route`` (the robot's cell, then the cells it enters)
    changes direction, before its first blocked cell; the last free move if no turn comes first.

    >>> turn_points([5, 4, 3, 13, 23, 33], {33}, 99)   # west, west, then south from cell 3
    [2]
    """
    free = 0
    for k in range(1, len(route)):
        if route[k] in blocked or not (0 < route[k] < delivery):
            break
        free = k
    turns = [k for k in range(1, free)
             if route[k] - route[k - 1] != route[k + 1] - route[k]]
    return turns or ([free] if free else [])


def continuation_model(
    layout: Layout, task: Task, route: Sequence[Cell], events: Sequence[Event], k: int, *,
    blocked: set[Cell] | frozenset[Cell], paths: GridPaths | None = None,
) -> RobotModel:
    """The automaton of a robot carrying on along ``route`` for ``k`` moves, then taking any
    shortest path from ``route[k]`` to its goal.

    ``task`` is the robot's task now (it stands in ``route[0]`` and carries its item, or has
    none); ``events`` are the route's moves. Raises
    :class:`~fleet.errors.UnreachableError` if the goal cannot be reached from ``route[k]``.
    """
    if not 1 <= k < len(route) or len(events) < k:
        raise ValueError(f"robot {task.robot}: continuation after {k} moves of a route of "
                         f"{len(route) - 1}")
    rest = build_model(
        layout, Task(task.robot, task.start, task.goal, item=task.item, position=route[k],
                     carrying=True),
        blocked=blocked, paths=paths,
    )
    states = rest.num_states
    # The first k states are the route's; rest's initial state comes next.
    order = [rest.initial] + [s for s in range(states) if s != rest.initial]
    new = {s: k + j for j, s in enumerate(order)}
    cells = list(route[:k]) + [rest.cells[s] for s in order]
    phases = [TO_GOAL] * k + [rest.phases[s] for s in order]
    next_events = [(events[j],) for j in range(k)] + [rest.next_events[s] for s in order]
    next_states: list[tuple[int, ...]] = [(j + 1,) for j in range(k)]
    next_states += [tuple(new[t] for t in rest.next_states[s]) for s in order]
    head = rest.remaining[rest.initial]
    remaining = [k - j + head for j in range(k)] + [rest.remaining[s] for s in order]
    return RobotModel(
        robot=task.robot, task=Task(task.robot, task.start, task.goal, item=task.item,
                                    position=route[0], carrying=True),
        cells=cells, phases=phases, next_events=next_events, next_states=next_states,
        remaining=remaining, initial=0,
        marked=new[rest.marked], delivery=rest.delivery,
    )
