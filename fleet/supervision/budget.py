"""Search budgets: how many joint states a search may expand, and for how many seconds.

Every search of iSupCon (space-time planning and its improvement, PIBT and robots backing off,
the clearance certificate and its core search) and the controller's escalation spend one
:class:`Budget`. Running out raises :class:`~fleet.errors.BudgetExceededError`: a search that
gave up, a different answer from "no supervisor exists" (DESIGN.md).
"""

from __future__ import annotations

import math
import time

from fleet.errors import BudgetExceededError, ScenarioError

__all__ = ["MAX_STATES", "Budget"]


MAX_STATES = 4_000_000
"""The default state budget of a search (``isupcon``, ``fleet supervise --max-states``): at
1,000 robots on the MovingAI warehouse a space-time plan takes about 1.7 million states and its
improvement (:mod:`fleet.supervision.neighbourhood`) up to 0.4 times as many more."""


class Budget:
    """A search budget: joint states expanded and wall-clock seconds (``None``: unlimited)."""

    def __init__(
        self, max_states: int | None = MAX_STATES, seconds: float | None = None,
        of: float | None = None,
    ) -> None:
        """``of``: the time limit these ``seconds`` are what is left of (named in messages)."""
        if max_states is not None and (isinstance(max_states, bool) or max_states < 0):
            raise ScenarioError(f"state budget {max_states!r} must be a non-negative integer")
        if seconds is not None and not (seconds >= 0 and math.isfinite(seconds)):
            raise ScenarioError(f"time budget {seconds!r} must be a finite number of seconds >= 0")
        self.max_states = max_states
        self.seconds = seconds
        self.of = of
        self.start = time.perf_counter()
        self.deadline = None if seconds is None else self.start + seconds
        """The ``time.perf_counter()`` reading at which the time is up (``None``: never)."""
        self.used = 0
        self.optional = 0
        """Of :attr:`used`, the states spent on optional work (work a search may skip, such as
        trying to improve a plan it already has; see :meth:`spares`)."""

    def spend(self, n: int = 1, check_clock: bool = False, optional: bool = False) -> bool:
        """Count ``n`` expansions (also as optional work, with ``optional``); ``False`` once
        the budget is exhausted.

        The clock is read every 256 units, or at once with ``check_clock`` (callers that spend
        many units at a time).
        """
        before = self.used
        self.used += n
        if optional:
            self.optional += n
        if self.max_states is not None and self.used > self.max_states:
            return False
        return not ((check_clock or before // 256 != self.used // 256) and self.expired())

    def spares(self, n: int, share: float) -> bool:
        """Whether optional work of at most ``n`` states may start: with the optional work
        before it, it fits in ``share`` of the states, and that share of the time has not
        passed (reads the clock); the rest stays for the work a search cannot skip."""
        if self.max_states is not None and self.optional + n > share * self.max_states:
            return False
        return self.seconds is None or time.perf_counter() < self.start + share * self.seconds

    def expired(self) -> bool:
        """Whether the time is up (reads the clock)."""
        return self.deadline is not None and time.perf_counter() > self.deadline

    def check(self, doing: str) -> None:
        """Raise :class:`BudgetExceededError` if the time is up (reads the clock): for work
        that spends no states, so that a time limit holds there too."""
        if self.expired():
            raise BudgetExceededError(f"search budget ({self.describe()}) exhausted {doing}")

    def describe(self) -> str:
        parts = []
        if self.max_states is not None:
            parts.append(f"{self.max_states} states")
        if self.of is not None:
            parts.append(f"{self.of:g} s in all")
        elif self.seconds is not None:
            parts.append(f"{self.seconds:g} s")
        return " / ".join(parts) or "unlimited"
