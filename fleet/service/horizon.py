"""Held moves: the next move of a moving robot, committed before a plan is recomputed.

Before a dispatch is recomputed for, each moving robot whose next move in the plan in force
waits for nothing but the robot's own report (the move's *lead*, the last earlier event leaving
its target cell, has reported; :func:`~fleet.physical.dependency.cell_leads`) is given that move
as *held*. It is recorded in the fleet state as commanded, so the new plan starts from its
target cell (its source cell is vacated for the new plan as a move in flight's is), and it is
commanded at the robot's report whatever plan is then in force
(:class:`~fleet.service.engine.LiveFleet`). That is the command the plan in force would give at
that report anyway: the move's lead has reported, so its target cell is empty, and no other
robot enters it before this one under the plan in force, nor under the new plan, which has the
robot there. So the commands stay closed under a verified plan's order, and a report that
arrives while the new plan is computed can be answered at once.

A held move is an ordinary move on the grid: no entry from the waiting area, no delivery, no
pick (those set an order's times at the report), no rescue robot. A robot that fails at the
report its held move waits for gives it up (:func:`give_up`).
"""

from __future__ import annotations

from collections.abc import Container, Mapping
from dataclasses import dataclass
from typing import Any

from fleet.models.automaton import picks
from fleet.operations.control.state import FleetState, RobotStatus
from fleet.physical.moves import Move, waypoint
from fleet.service.execution import ReportedPlan
from fleet.types import Cell, RobotId

__all__ = ["HeldMove", "hold_next_moves", "give_up"]


@dataclass(frozen=True)
class HeldMove:
    """A robot's next move, committed behind the move it has in flight."""

    move: Move
    """The move, recorded in the fleet state already (its times and start point are set when
    it is released)."""
    plan: ReportedPlan | None
    """The plan it is a move of (``None`` once restored from the journal)."""
    before: tuple[Cell, int, int, int]
    """The robot's cell, phase, heading and count of commanded moves before the move was
    recorded (restored if the robot fails before it is released)."""


def hold_next_moves(plan: ReportedPlan, state: FleetState, in_flight: Mapping[RobotId, Any],
                    vacate: Container[Cell], skip: Container[RobotId] = ()
                    ) -> dict[RobotId, HeldMove]:
    """Commit in ``plan`` and record in ``state`` the held move of each robot ``in_flight``
    (not in ``skip``) whose next move qualifies (see the module); ``vacate``: the cells that
    moves in flight from earlier plans are leaving (a move waiting for one does not qualify).
    Returns the held moves, by robot."""
    out: dict[RobotId, HeldMove] = {}
    delivery = state.layout.delivery
    for r in sorted(in_flight):
        rb = state.robots.get(r)
        ps = plan.of_robot.get(r)
        if (ps is None or plan.next[r] == len(ps) or r in skip or rb is None
                or rb.status is not RobotStatus.ACTIVE or rb.task.rescue
                or r in state.rescuer_of):
            continue
        p = ps[plan.next[r]]
        q, src, dst = plan.lead[p], plan.src[p], plan.dst[p]
        if (q >= 0 and q not in plan.reported) or (q < 0 and dst in vacate) or not (
                0 < src < delivery and 0 < dst < delivery):
            continue
        m = plan.model_of(r)
        if picks(m.phases[plan.state[plan.index[r]]], m.phases[int(plan.after[p])]):
            continue  # (a pick sets its order's time at the report: not held)
        before = (rb.cell, rb.phase, rb.heading, state.commanded.get(r, 0))
        mv = plan.commit(p)
        plan.next[r] += 1
        mv = mv._replace(x1=waypoint(state.layout, m, dst), speed=rb.speed)
        # (where the robot is and when it reported stay those of its move in flight)
        state.absorb([mv], plan.model_of, timed=False)
        out[r] = HeldMove(mv, plan, before)
    return out


def give_up(state: FleetState, h: HeldMove) -> None:
    """Undo the record of held move ``h`` (its robot failed before it was released): the
    robot's cell, phase, heading and count of commanded moves as before; its automaton is
    dropped, to be built again from that cell (the plans that had it in the held move's target
    cell no longer hold)."""
    rb = state.robots[h.move.robot]
    rb.cell, rb.phase, rb.heading, commanded = h.before
    state.commanded[h.move.robot] = commanded
    rb.model = None
