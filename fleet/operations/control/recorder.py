"""The records of a run, gathered in one place: moves, the command/report log, recomputations,
boxes, failures and rejected plans, and the progress messages."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from fleet.operations.records import Recomputation
from fleet.physical.moves import Move
from fleet.types import Cell, RobotId

__all__ = ["Recorder"]


@dataclass
class Recorder:
    """Everything a run reports, appended as it happens (``say``: the progress callback)."""

    say: Callable[[str], None] = field(default=lambda msg: None)
    moves: list[Move] = field(default_factory=list)
    log: list[tuple[float, RobotId, str, int, Cell, Cell]] = field(default_factory=list)
    """(time, robot, "command" or "report", event, from cell, to cell)."""
    recomputations: list[Recomputation] = field(default_factory=list)
    boxes: list[dict[str, object]] = field(default_factory=list)
    failures: list[dict[str, object]] = field(default_factory=list)
    rejected_plans: list[dict[str, object]] = field(default_factory=list)
    """Plans the pre-execution check refused (time, robots, first problem)."""

    def commanded(self, moves: list[Move]) -> None:
        """Record moves the robots were commanded, with their command and report signals."""
        log = self.log
        for mv in moves:
            log.append((mv.command, mv.robot, "command", mv.event, mv.src, mv.dst))
            log.append((mv.report, mv.robot, "report", mv.event, mv.src, mv.dst))
        self.moves += moves

    def recomputation(self, rec: Recomputation) -> None:
        self.recomputations.append(rec)

    def box(self, entry: dict[str, object], message: str | None = None) -> None:
        self.boxes.append(entry)
        if message:
            self.say(message)

    def failure(self, entry: dict[str, object], message: str | None = None) -> None:
        self.failures.append(entry)
        if message:
            self.say(message)

    def rejected(self, entry: dict[str, object], message: str) -> None:
        self.rejected_plans.append(entry)
        self.say(message)

    def sorted_log(self) -> list[tuple[float, RobotId, str, int, Cell, Cell]]:
        """The log in time order, a report before a command at the same time."""
        return sorted(self.log, key=lambda x: (x[0], x[2] != "report", x[1]))
