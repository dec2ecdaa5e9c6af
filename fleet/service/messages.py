"""The messages of the scheduling service: orders, events and reports in, commands out.

Plain frozen records, shared by the engine (:mod:`fleet.service.engine`), the journal and the
HTTP layer (whose request schemas validate them at the edge).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING

from fleet.errors import RequestError
from fleet.types import Cell, Event, RobotId

if TYPE_CHECKING:
    from fleet.service.engine import Recomputing

__all__ = ["Command", "Report", "OrderRequest", "EventRequest", "QueueState", "Cycle",
           "report_is_new"]


@dataclass(frozen=True)
class Command:
    """The next waypoint the supervisor enables for one robot (paper: the command signal)."""

    robot: RobotId
    seq: int
    """The robot's command number, 1, 2, ... over the whole service life."""
    event: Event
    src: Cell
    dst: Cell
    """Target cell (0 waiting area, ``delivery``: leave the grid)."""
    x: float
    y: float
    """The target's waypoint (cell centre, or the robot's own lift or exit point)."""
    issued: float
    """Service time at which the command was issued."""
    x0: float = 0.0
    y0: float = 0.0
    """Where the service takes the robot to start from (its last reported stop, or the
    waypoint of the cell it enters the grid from)."""


@dataclass(frozen=True)
class Report:
    """A robot's report signal: it reached the waypoint of command ``seq``."""

    robot: RobotId
    seq: int
    x: float
    y: float
    started: float = 0.0
    """Seconds (service time) between receiving the command and setting off (its delay)."""
    failed: bool = False
    """The robot broke down on reaching the waypoint: it stays there, an obstacle to rescue."""


@dataclass(frozen=True)
class OrderRequest:
    """An order accepted by the service: an item (shelf cell), optionally its start and goal."""

    order: int
    item: Cell | None
    start: Cell | None = None
    goal: Cell | None = None
    arrival: float = 0.0


@dataclass(frozen=True)
class EventRequest:
    """A box on a cell, a clear of one, or a robot failure (``target``: cell or robot)."""

    kind: str
    target: int


class QueueState(Enum):
    """Where an accepted order stands before it has a robot."""

    QUEUED = "queued"
    HELD = "held"
    """Known boxes cut its way: it waits for a clear."""


@dataclass
class Cycle:
    """What one :meth:`LiveFleet.step` produced."""

    commands: list[Command] = field(default_factory=list)
    recomputations: int = 0
    seconds: list[float] = field(default_factory=list)
    """Wall-clock seconds of each recomputation."""
    robots: set[RobotId] | None = field(default_factory=set)
    """Robots whose state the cycle changed (``None``: it recomputed, any may have)."""
    job: Recomputing | None = None
    """A recomputation left to run (:class:`~fleet.service.engine.Recomputing`; ``step``
    with ``defer``), ``None``: none."""


def report_is_new(robot: RobotId, seq: int, in_flight: int | None, last: int) -> bool:
    """Whether robot ``robot``'s report of command ``seq`` is new (``False``: a repeat of a
    report already taken), given the number of its command in flight (``None``: none) and of
    the last it reported; raises :class:`RequestError` 409 for a command it was not given."""
    if in_flight == seq:
        return True
    if seq <= last:
        return False
    raise RequestError(409, f"robot {robot} has no command {seq} in flight")
