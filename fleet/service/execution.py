"""A plan executed by reports: which robot may be commanded its next move now.

The plan's events in order, each with its robot, source and target cells and its *lead*: the
last earlier event that leaves its target cell (:func:`~fleet.physical.dependency.cell_leads`).
A robot's next event may be commanded once its previous command has reported and its lead has
reported; an event with no lead waits instead for a move still in flight from an earlier plan
that leaves its target cell (the engine's *vacate* cells). The events commanded are marked in
a :class:`~fleet.physical.plan_run.PlanRun`, whose rest is the plan from the cells they reach.
"""

from __future__ import annotations

from collections.abc import Container, Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from fleet.physical.dependency import cell_leads
from fleet.physical.moves import Move
from fleet.physical.plan_run import PlanRun
from fleet.supervision.supervisor import Supervisor
from fleet.types import Cell, RobotId

__all__ = ["ReportedPlan"]


@dataclass
class ReportedPlan:
    """A plan under execution by reports, with its dependencies (see the module)."""

    run: PlanRun
    src: list[Cell]
    dst: list[Cell]
    lead: list[int]
    of_robot: dict[RobotId, list[int]]
    """Robot -> its events' plan positions, in order."""
    next: dict[RobotId, int] = field(default_factory=dict)
    """Robot -> index into ``of_robot[r]`` of its next event to command."""
    reported: set[int] = field(default_factory=set)
    """Plan positions whose moves have reported."""

    @classmethod
    def of(cls, sup: Supervisor, delivery: Cell) -> ReportedPlan:
        """The plan of ``sup`` (its events walked through the robots' automata)."""
        local = list(sup.initial)
        index = {m.robot: i for i, m in enumerate(sup.models)}
        succ = [m.succ for m in sup.models]
        cells = [m.cells for m in sup.models]
        moves: list[Move] = []
        src: list[Cell] = []
        dst: list[Cell] = []
        of_robot: dict[RobotId, list[int]] = {r: [] for r in index}
        origin = (0.0, 0.0)
        for p, e in enumerate(sup.plan):
            r = e // 10
            i = index[r]
            here = local[i]
            for ev, t in succ[i][here]:
                if ev == e:
                    after = t
                    break
            else:  # pragma: no cover - a defect: every plan run was verified
                raise RuntimeError(f"plan event {e} is not defined in robot {r}'s state {here}")
            a, b = cells[i][here], cells[i][after]
            local[i] = after
            src.append(a)
            dst.append(b)
            of_robot[r].append(p)
            # (untimed: the robots' reports time them)
            moves.append(Move(p, r, e, a, b, 0.0, 0.0, 0.0, origin, origin, 1.0, after=after))
        of_robot = {r: ps for r, ps in of_robot.items() if ps}
        lead = cell_leads(np.asarray(src, dtype=np.int64), np.asarray(dst, dtype=np.int64),
                          delivery).tolist()
        return cls(PlanRun(sup, moves), src, dst, lead, of_robot, dict.fromkeys(of_robot, 0))

    def ready(self, moving: Container[RobotId], vacate: Mapping[Cell, RobotId]
              ) -> Iterator[tuple[RobotId, int]]:
        """Each robot not ``moving`` whose next event the reports allow, with its position
        (``vacate``: cells that moves in flight from earlier plans are leaving)."""
        for r, ps in self.of_robot.items():
            k = self.next[r]
            if k == len(ps) or r in moving:
                continue
            p = ps[k]
            q = self.lead[p]
            if (q >= 0 and q not in self.reported) or (q < 0 and self.dst[p] in vacate):
                continue
            yield r, p
