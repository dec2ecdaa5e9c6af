"""The robots' automata for a recomputation: kept where still valid, rebuilt where not.

A recomputation plans every robot in play from the cell it is in and the part of its task it
has not done. Building 1,000 automata on a large map costs seconds, so a robot keeps the
automaton of the last plan while nothing it depends on changed (:func:`model_for`), and the
distances over the grid are kept per set of obstacles (:class:`PathCache`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable

from fleet.errors import FleetError, UnreachableError
from fleet.models.automaton import (
    REVERSE,
    GridPaths,
    RobotModel,
    build_model,
    without_reversing,
)
from fleet.models.batch import build_models
from fleet.models.detour import build_detour_model
from fleet.models.layout import Layout
from fleet.operations.control.state import FleetState
from fleet.supervision.replan import clears_off_paths, same_task
from fleet.supervision.yielding import Sidings
from fleet.types import Cell, RobotId, Task

__all__ = ["PathCache", "TOGETHER", "build_together", "model_for", "sidings"]

TOGETHER = 8
"""Fewest new automata built together: below, one at a time is faster (the batch's array
operations per layer of the paths cost more than a few robots' own searches; 161 x 63 map:
5.4 against 12.7 ms for two robots, 25.2 against 22.5 ms for eight)."""


class PathCache:
    """Distances over the grid with a set of cells impassable, kept while that set is the same
    (most changes are new orders: their models reuse the distance rows already computed).

    Two are kept: a recomputation may use both the failed robots' cells as obstacles and not
    (robots waiting for their rescue), with the distance rows computed so far.
    """

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self._paths: dict[frozenset[Cell], GridPaths] = {}

    def __call__(self, blocked: frozenset[Cell]) -> GridPaths:
        if blocked not in self._paths:
            self._paths = {**dict(list(self._paths.items())[-1:]),
                           blocked: GridPaths(self.layout, blocked)}
        return self._paths[blocked]


def model_for(state: FleetState, r: RobotId, paths: GridPaths,
              fresh: RobotModel | None = None, kept: bool = False) -> tuple[RobotModel, int]:
    """Robot ``r``'s automaton for the rest of its task, and its local state in it (recorded in
    ``state``). ``fresh``: its shortest-path automaton already built; ``kept``: its automaton
    already found still valid (both by :func:`build_together`).

    The model of the last plan is kept, with the robot's current state in it, as long as the
    robot's task and detour allowance are the same and the cells blocked since it was built
    are none of its cells: a new obstacle off every one of its paths leaves its shortest
    distance and its set of paths as they were, so the part reachable from the current state
    is exactly the model :func:`~fleet.models.automaton.build_model` would build from the robot's
    cell (a suffix of a shortest path is a shortest path). A cleared cell can make paths
    shorter or add paths of the same length: the model is rebuilt unless every path through
    the cleared cell is longer than the model allows
    (:func:`~fleet.supervision.replan.clears_off_paths`). Only changed robots pay for model
    building.
    """
    layout = state.layout
    rb = state.robots[r]
    blocked = paths.blocked
    slack = state.slack.get(r, 0)
    m = rb.model
    if fresh is None and m is not None and (kept or _still_valid(state, r, paths)):
        # (A failed robot's cell it still avoids stays on record, so that the model is
        # checked again once that cell really clears.)
        if rb.model_blocked != blocked:
            rb.model_blocked = blocked | (rb.model_blocked & frozenset(state.failed_cells.values()))
        return m, rb.state
    task = state.current_task(r)
    if slack > 0:
        try:
            m = build_detour_model(layout, task, blocked=blocked, slack=slack, heading=rb.heading)
        except UnreachableError:
            # Its only ways start backwards (it faces a dead end): it turns round first.
            m = build_detour_model(layout, task, blocked=blocked, slack=slack)
    else:
        m = fresh or build_model(layout, task, blocked=blocked,
                                 paths=None if task.rescue else paths)
        if rb.heading and not task.rescue and _starts_backwards(m, rb.heading):
            # A change ahead of a robot on its way: it keeps going forward, along the
            # shortest paths that do not start by reversing; if all of them do, along the
            # shortest of the paths that never reverse (a detour model without slack,
            # dearer to build); if it faces a dead end it turns round.
            try:
                m = without_reversing(m, rb.heading)
            except UnreachableError:
                with contextlib.suppress(UnreachableError):
                    m = build_detour_model(layout, task, blocked=blocked, slack=0,
                                           heading=rb.heading)
    rb.model, rb.state, rb.model_blocked, rb.model_slack = m, m.initial, blocked, slack
    return m, m.initial


def _still_valid(state: FleetState, r: RobotId, paths: GridPaths) -> bool:
    """Whether robot ``r`` keeps the automaton of the last plan (see :func:`model_for`)."""
    rb = state.robots[r]
    m, blocked = rb.model, paths.blocked
    return (
        m is not None and m.task.robot == r and rb.model_slack >= state.slack.get(r, 0)
        and same_task(m.task, rb.task)
        and (rb.model_blocked == blocked or (
            m.cell_set().isdisjoint(blocked - rb.model_blocked)
            and (not (cleared := _cleared(state, rb.model_blocked - blocked))
                 or clears_off_paths(m, rb.state, cleared, rb.model_slack, paths))))
    )


def build_together(state: FleetState, robots: Iterable[RobotId], paths: GridPaths
                   ) -> tuple[dict[RobotId, RobotModel], set[RobotId]]:
    """The shortest-path automata that :func:`model_for` would build anew for ``robots`` (those
    with no detour allowance and no rescue whose automaton is no longer valid), built in one
    :func:`~fleet.models.batch.build_models` (the same automata, state for state; a
    recomputation for a few new orders spent most of its model building on each robot's own
    distance search and expansion), and the robots whose automaton is still valid (checked
    once). The automata are none if fewer than :data:`TOGETHER` need one, or if one of them
    does not fit: :func:`model_for` then builds each itself and raises for the first that
    does not.
    """
    tasks, kept = [], set()
    for r in robots:
        if _still_valid(state, r, paths):
            kept.add(r)
        elif state.slack.get(r, 0) == 0:
            task = state.current_task(r)
            if not task.rescue:
                tasks.append(task)
    if len(tasks) < TOGETHER:
        return {}, kept
    try:
        built = build_models(state.layout, tasks, blocked=paths.blocked, paths=paths)
    except FleetError:
        return {}, kept
    return {m.robot: m for m in built}, kept


def _cleared(state: FleetState, cells: frozenset[Cell]) -> frozenset[Cell]:
    """Of ``cells``, blocked when a model was built and not now, those really cleared: a
    failed robot's cell left out of the obstacles only while the robots wait for its rescue
    is still occupied, and a model avoiding it stays valid (rebuilding every model through
    it, each time a replan waits for the rescue or not, cost seconds at 1,000 robots)."""
    return cells - frozenset(state.failed_cells.values())


def _starts_backwards(m: RobotModel, heading: int) -> bool:
    """Whether a move of ``m`` from its initial state reverses a robot heading ``heading``."""
    return any(e % 10 == REVERSE[heading] for e in m.next_events[m.initial])


def sidings(state: FleetState, paths: GridPaths) -> Sidings:
    """The grid on which robots may back off to let others pass
    (:mod:`fleet.supervision.yielding`): the cells of ``paths`` less every blocked cell (a
    failed robot stands in its cell even while the models wait for its rescue); a robot's
    automaton from a siding is built like its others, over ``paths``."""
    layout = state.layout
    passable = paths.passable.copy()
    passable[list(state.blocked())] = False

    def remodel(task: Task) -> RobotModel | None:
        allowance = state.slack.get(task.robot, 0)  # (read when used: a search may widen it)
        try:
            if allowance > 0:
                return build_detour_model(layout, task, blocked=paths.blocked, slack=allowance)
            return build_model(layout, task, blocked=paths.blocked, paths=paths)
        except FleetError:
            return None

    return Sidings(layout.neighbour_table, passable, remodel, paths=paths)
