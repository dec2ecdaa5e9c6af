"""Exception hierarchy of fleet.

Every error the package raises on purpose derives from :class:`FleetError`; the CLI turns it into a
one-line message and exit code 2. The message always names the offending value.
"""

from __future__ import annotations

__all__ = [
    "FleetError",
    "ScenarioError",
    "OutputError",
    "LayoutError",
    "ModelSizeError",
    "UnreachableError",
    "NoSupervisorError",
    "BudgetExceededError",
    "VerificationError",
    "RequestError",
]


class FleetError(Exception):
    """Base class of all domain errors of fleet."""


class ScenarioError(FleetError):
    """A scenario (file or dictionary) is malformed: names the file, the field and the value."""


class OutputError(FleetError):
    """An output path cannot be written (it exists, its folder is missing or read-only, the disk
    is full): names the option and the path."""


class LayoutError(ScenarioError):
    """A warehouse layout is malformed or a cell reference does not fit it."""


class ModelSizeError(ScenarioError):
    """The robots' automata would hold more states than a build allows (``limit``): ``states``,
    the count when the build stopped, and ``robot``, the robot whose automaton was being
    built as the count passed the limit (of robots built together, the one with the most
    states then; ``None`` if not known), with ``largest`` of them. An automaton holds every
    cell of every shortest path of its trip: a long trip across open floor has hundreds of
    thousands.

    Every field is also in ``args``, so that the error can be made again from them (as simpy
    re-raises a process's error, and as worker processes pickle it)."""

    def __init__(self, message: str, states: int = 0, limit: int = 0, robot: int | None = None,
                 largest: int = 0) -> None:
        super().__init__(message, states, limit, robot, largest)
        self.states = states
        self.limit = limit
        self.robot = robot
        self.largest = largest

    def __str__(self) -> str:
        return str(self.args[0])

    @classmethod
    def of(cls, states: int, limit: int, robot: int | None, largest: int) -> ModelSizeError:
        """The error with its one-line message."""
        who = f"; robot {robot}'s {largest:,} of them" if robot is not None else ""
        return cls(f"the automata would hold more than {limit:,} states ({states:,} when the "
                   f"build stopped{who}): every cell of every shortest path of a trip is a "
                   "state, and trips across open floor have very many; build fewer robots or "
                   "shorter trips at once", states, limit, robot, largest)


class UnreachableError(FleetError):
    """A robot's item or goal cannot be reached on the grid (names robot and cells)."""


class NoSupervisorError(FleetError):
    """The search was exhausted: no collision-free, nonblocking completion exists in the model."""

    def __init__(self, message: str, robots: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.robots = robots


class BudgetExceededError(FleetError):
    """The search budget (states or seconds) ran out before a verdict was reached."""

    def __init__(self, message: str, robots: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.robots = robots


class VerificationError(FleetError):
    """An independent check found a supervisor or trajectory that breaks a guarantee."""


class RequestError(FleetError):
    """A request to the scheduling service cannot be taken: ``status`` is the HTTP status it
    answers with (404 unknown, 409 not now, 422 does not fit the layout)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
