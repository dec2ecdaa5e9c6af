"""Noticing a fallen box (the paper's "a robot detects the box"), a cell a box is due on
falling free, and a rescuer docking: the interrupts of plan execution."""

from __future__ import annotations

import weakref
from collections.abc import Callable

from fleet.config.scenario import TimedEvent
from fleet.models.automaton import RobotModel
from fleet.physical.executor import Move
from fleet.supervision.supervisor import Supervisor
from fleet.types import Cell, RobotId

__all__ = ["box_detector"]


def box_detector(
    sup: Supervisor, box: TimedEvent | None, falls: list[TimedEvent],
    docking: dict[RobotId, Cell] | None = None,
) -> Callable[[Move], float | None] | None:
    """Interrupt when a robot notices the fallen box, leaves a cell a box is due on, or (a
    rescuer in ``docking``) reaches the failed robot it picks up."""
    if box is None and not falls and not docking:
        return None
    seen = _robot_detector(sup, box) if box is not None else None
    due = {ev.target for ev in falls}
    dock = docking or {}

    def detect(mv: Move) -> float | None:
        times = []
        if seen is not None and (x := seen(mv)) is not None:
            times.append(x)
        if mv.src in due or dock.get(mv.robot) == mv.dst:
            times.append(mv.report)
        return min(times, default=None)

    return detect


def _robot_detector(sup: Supervisor, box: TimedEvent) -> Callable[[Move], float | None]:
    """A robot notices the box on reaching the cell before it on its own route (the paper's
    robot travelling to 44, above 54), or when it is about to enter the box cell."""
    before = {m.robot: _cells_before(m, box.target) for m in sup.models}

    def detect(mv: Move) -> float | None:
        if mv.dst == box.target and mv.report > box.at:
            return max(mv.command, box.at)
        if mv.dst in before[mv.robot] and mv.report >= box.at:
            return mv.report
        return None

    return detect


_BEFORE: weakref.WeakKeyDictionary[RobotModel, dict[Cell, frozenset[Cell]]] = (
    weakref.WeakKeyDictionary())
"""Per automaton (immutable), the cells before each box cell asked about: the world looks at
the fleet many times while a box waits to be noticed, each time with the same automata."""


def _cells_before(m: RobotModel, target: Cell) -> frozenset[Cell]:
    """Cells from which ``m``'s automaton moves into ``target``."""
    memo = _BEFORE.setdefault(m, {})
    if target not in memo:
        memo[target] = frozenset(m.cells[s] for s, _, t in m.transitions()
                                 if m.cells[t] == target)
    return memo[target]
