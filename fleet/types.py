"""Domain type aliases and records shared by all of fleet."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "Cell",
    "RobotId",
    "Event",
    "Task",
    "NORTH",
    "EAST",
    "SOUTH",
    "WEST",
    "DIRECTION_NAMES",
    "event_of",
    "robot_of",
    "direction_of",
]

Cell = int
"""A grid cell, numbered row-major from 1 (top-left); 0 is the waiting area, rows*cols+1 delivery."""
RobotId = int
"""A robot's number k >= 1; its events are 10k+1 (north), 10k+3 (east), 10k+5 (south), 10k+7 (west)."""
Event = int

NORTH, EAST, SOUTH, WEST = 1, 3, 5, 7
DIRECTION_NAMES = {NORTH: "north", EAST: "east", SOUTH: "south", WEST: "west"}


def event_of(robot: RobotId, direction: int) -> Event:
    """Event number of ``robot`` moving in ``direction`` (paper Table 1).

    >>> event_of(3, SOUTH)
    35
    """
    return 10 * robot + direction


def robot_of(event: Event) -> RobotId:
    """The robot that owns ``event``.

    >>> robot_of(35)
    3
    """
    return event // 10


def direction_of(event: Event) -> int:
    """The direction digit (1, 3, 5 or 7) of ``event``."""
    return event % 10


@dataclass(frozen=True)
class Task:
    """A robot's task: enter at ``start``, pick ``item`` (optional), leave at ``goal``.

    Parameters
    ----------
    robot
        The robot's number (>= 1).
    start, goal
        Start cell (entered from the waiting area) and goal cell (left to the delivery state).
    item
        Shelf cell of the item, or ``None`` for a plain start -> goal trip.
    position
        Where the robot is now: ``None`` (waiting area, the default) or a grid cell. Used when a
        model is rebuilt mid-run and for MAPF-style instances that start on the grid.
    carrying
        ``True`` once the robot has picked its item (only meaningful with ``position``).
    rescue
        A rescue task: ``item`` is the aisle cell of a failed robot, which this robot enters
        (picking the failed robot up) and carries to delivery. The cell is an obstacle for
        everyone else.
    """

    robot: RobotId
    start: Cell
    goal: Cell
    item: Cell | None = None
    position: Cell | None = None
    carrying: bool = False
    rescue: bool = False
