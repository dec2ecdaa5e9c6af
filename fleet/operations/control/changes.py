"""Changes to a running fleet, applied to its state: boxes, clears and robot failures.

Each function takes the fleet's state and the change and returns the
:class:`~fleet.operations.control.reconfigure.Change` to recompute for, or ``None`` when the
plan in force stands (a box that only a robot will notice, a clear of no box, a failure of a
robot not on the grid).

A failed robot stops in its cell, which is an obstacle until its rescue: a rescue robot leaves
the waiting area at the start cell nearest to it (:func:`~fleet.supervision.rescue.rescue_ends`),
drives into that cell (picking the failed robot up) and carries it to delivery, together with
its item if it had one. A failed robot that had not picked its item yet hands its order to a
new robot from the waiting area once the rescuer has picked it up (before that its cell can
cut the way to the item), so no order is lost: the order keeps its id, arrival and dispatch
time and records the failed robot.
"""

from __future__ import annotations

from fleet.config.scenario import TimedEvent
from fleet.errors import ScenarioError
from fleet.operations.control.reconfigure import Change
from fleet.operations.control.recorder import Recorder
from fleet.operations.control.state import FleetState, RobotStatus
from fleet.operations.records import OrderStatus
from fleet.supervision.rescue import rescue_ends
from fleet.types import Task

__all__ = ["apply_event", "fail_robot"]


def apply_event(state: FleetState, ev: TimedEvent, t: float, recorder: Recorder) -> Change | None:
    """Apply a box fall, clear or failure at time ``t``."""
    if ev.kind == "box":
        if ev.detect == "immediate":
            state.boxes.add(ev.target)
            recorder.box({"cell": ev.target, "fell": ev.at, "detected": t, "by": None},
                         f"t={t:.1f}: box on {ev.target}")
            return Change(t, f"box on {ev.target}", ev.target)
        return None  # noticed later, by a robot (fleet.operations.detection)
    if ev.kind == "clear":
        if ev.target not in state.boxes:
            return None
        state.boxes.discard(ev.target)
        revived = state.unpark(f"resumed at t={t:.1f}, box on {ev.target} cleared")
        recorder.say(f"t={t:.1f}: box on {ev.target} cleared" + (
            f"; parked robots {', '.join(map(str, revived))} resume" if revived else ""))
        return Change(t, f"box on {ev.target} cleared")
    return fail_robot(state, ev, t, recorder)


def fail_robot(state: FleetState, ev: TimedEvent, t: float, recorder: Recorder) -> Change | None:
    """Robot ``ev.target`` fails in its cell at ``t``: a rescue robot is put in play and its
    order is carried out by the rescuer (item on board) or passed to a replacement robot."""
    lay = state.layout
    r = ev.target
    rb = state.robots.get(r)
    if rb is None:
        raise ScenarioError(f"failure at t={ev.at:g}: robot {r} does not exist")
    if rb.status is not RobotStatus.ACTIVE or not (0 < rb.cell < lay.delivery):
        recorder.failure({"robot": r, "time": t, "cell": rb.cell, "note": "not on the grid"})
        return None
    rb.status = RobotStatus.FAILED
    cell = rb.cell
    state.failed_cells[r] = cell
    order = state.order_of(r)
    carrying = state.current_task(r).carrying
    rescuer = state.next_id()
    start, goal = rescue_ends(lay, cell, state.blocked() - {cell},
                              {x.cell for x in state.robots.values() if 0 < x.cell < lay.delivery})
    state.add_robot(Task(rescuer, start, goal, item=cell, rescue=True), t)
    state.rescuer_of[rescuer] = r
    if order is not None and order.status is OrderStatus.OPEN and carrying:
        state.rescue_order[rescuer] = order.order
    note: dict[str, object] = {"robot": r, "time": t, "cell": cell, "rescuer": rescuer}
    if order is not None and order.status is OrderStatus.OPEN:
        if carrying:
            order.status, order.note = OrderStatus.CARRIED, f"carried out by rescue robot {rescuer}"
        else:
            # The order passes to a new robot once the rescuer has cleared the failed robot
            # away: before that its cell is an obstacle that can cut the way to the item.
            replacement = state.next_id()
            state.replacement_after[rescuer] = (
                Task(replacement, order.start, order.goal, item=order.item), order.order)
            order.note = f"robot {r} failed: reassigned to robot {replacement} after its rescue"
            note["replacement"] = replacement
    recorder.failure(note, f"t={t:.1f}: robot {r} failed in cell {cell}; rescue robot {rescuer}")
    return Change(t, f"robot {r} failed in cell {cell}", cell)
