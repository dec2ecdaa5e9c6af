"""iSupCon with detour escalation: shortest paths first, detours for the robots that need them.

When the shortest-path models admit no supervisor, the search names the robots of its uncertified
core (those that cannot get past each other). They get detour models
(:func:`fleet.models.detour.build_detour_model`: paths up to ``slack`` events longer, never
reversing), ``step`` more events at a time up to ``max_slack``, and iSupCon runs again. The loop
ends with a supervisor, or with the search's verdict once every robot it names already has the
largest slack: that :class:`~fleet.errors.NoSupervisorError` is a proof for the models of the last
attempt (shortest paths for some robots, detours up to ``max_slack`` for the others), not for every
conceivable route. A deviation from the paper, which keeps shortest paths only; the controller
escalates the same way online (:mod:`fleet.operations.control.reconfigure`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from fleet.errors import NoSupervisorError, ScenarioError
from fleet.models.automaton import RobotModel
from fleet.models.batch import build_models
from fleet.models.detour import build_detour_model
from fleet.models.layout import Layout
from fleet.supervision.budget import MAX_STATES
from fleet.supervision.isupcon import isupcon
from fleet.supervision.supervisor import Supervisor
from fleet.types import Cell, RobotId, Task

__all__ = ["DetourResult", "supervise_with_detours"]


@dataclass
class DetourResult:
    """A supervisor found with detour escalation, and what it took."""

    supervisor: Supervisor
    slack: dict[RobotId, int]
    """Detour allowance (extra events) of each robot that got a detour model."""
    attempts: list[str] = field(default_factory=list)
    """The verdict of each failed attempt before the supervisor was found."""


def supervise_with_detours(
    layout: Layout,
    tasks: Sequence[Task],
    *,
    blocked: Iterable[Cell] = (),
    slack: Mapping[RobotId, int] | None = None,
    step: int = 4,
    max_slack: int = 8,
    max_states: int | None = MAX_STATES,
    time_limit: float | None = None,
) -> DetourResult:
    """A verified-by-construction supervisor for ``tasks``, escalating detours where needed.

    Parameters
    ----------
    slack
        Detour allowances to start from (default: shortest paths for every robot).
    step, max_slack
        Events added per failed attempt to each robot of the uncertified core, and the cap.
    max_states, time_limit
        Budget of each iSupCon attempt (the budget error is not escalated: it is no verdict).

    Raises
    ------
    NoSupervisorError
        Every robot named by the last verdict already has ``max_slack``.
    BudgetExceededError
        An attempt ran out of budget.

    Examples
    --------
    >>> from fleet.models.layout import Layout, parse_ascii
    >>> g = parse_ascii(["......", ".#..#.", "......"])
    >>> lay = Layout(g.rows, g.cols, g.kinds, None, None, access="adjacent")
    >>> res = supervise_with_detours(lay, [Task(1, 1, 6, position=1), Task(2, 6, 1, position=6)])
    >>> sorted(res.slack.items()), len(res.attempts)
    ([(1, 4), (2, 4)], 1)
    """
    if step < 1 or max_slack < 0:
        raise ScenarioError(f"detour step {step} must be >= 1 and max_slack {max_slack} >= 0")
    blocked = frozenset(blocked)
    by_robot = {t.robot: t for t in tasks}
    allowance = {r: k for r, k in (slack or {}).items() if k > 0}
    shortest = build_models(layout, tasks, blocked=blocked)
    attempts: list[str] = []

    def models() -> list[RobotModel]:
        return [
            build_detour_model(layout, by_robot[m.robot], blocked=blocked, slack=allowance[m.robot])
            if m.robot in allowance else m
            for m in shortest
        ]

    while True:
        try:
            sup = isupcon(models(), max_states=max_states, time_limit=time_limit)
            return DetourResult(sup, dict(allowance), attempts)
        except NoSupervisorError as exc:
            core = tuple(getattr(exc, "core", ())) or exc.robots
            if all(allowance.get(r, 0) >= max_slack for r in core):
                raise
            attempts.append(str(exc))
            for r in core:
                allowance[r] = min(allowance.get(r, 0) + step, max_slack)
