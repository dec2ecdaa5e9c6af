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
