"""A run of a scenario: its timed changes fed to the fleet controller.

See :mod:`fleet.controller` for the reconfiguration semantics and the decisions made there.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable

from fleet.controller import (
    Controller,
    _apply_event,
    _combined_detector,
    _parked_forever,
    _rest,
)
from fleet.dynamics import PointMass
from fleet.executor import execute
from fleet.records import OrderRecord, Recomputation, RunResult
from fleet.scenario import Scenario, TimedEvent
from fleet.supervisor import Supervisor
from fleet.trajectory import check_trajectories
from fleet.types import Cell, RobotId

__all__ = ["Recomputation", "OrderRecord", "RunResult", "run_scenario"]


def run_scenario(
    sc: Scenario,
    *,
    policy: str = "rounds",
    mode: str = "default",
    seed: int = 0,
    speed_range: tuple[float, float] | None = None,
    delay_mean: float = 0.0,
    check: bool = True,
    progress: Callable[[str], None] | None = None,
) -> RunResult:
    """Run a scenario end to end: batches, boxes, clears and failures at their times.

    Parameters
    ----------
    policy
        Execution policy, ``"rounds"`` or ``"dependency"``.
    mode
        iSupCon mode for every (re)computation.
    seed
        Seeds speed factors and delays (the plan itself is deterministic).
    speed_range, delay_mean
        Optional per-robot speed factors drawn uniformly from the range, and exponential delays
        with this mean before each commanded move.
    check
        Run the trajectory checker over the whole run (``result.trajectory``).
    """
    layout = sc.layout
    w = Controller(sc, policy, mode, seed, PointMass(sc.dynamics.gain, sc.dynamics.stop_distance))
    w.rng = random.Random(seed)
    w.speed_range = speed_range
    w.delay_mean = delay_mean
    changes: list[tuple[float, int, object]] = []
    for k, b in enumerate(sc.batches):
        changes.append((b.at, k, b))
    for k, e in enumerate(sc.events):
        changes.append((e.at, len(sc.batches) + k, e))
    changes.sort(key=lambda x: (x[0], x[1]))
    initial_xy: dict[RobotId, tuple[float, float]] = {}
    initial_cells: dict[RobotId, Cell] = {}
    t = 0.0
    sup: Supervisor | None = None
    stage = 0
    pending_box: TimedEvent | None = None
    pending_falls: list[TimedEvent] = []  # boxes due on a cell that a robot still holds
    say = progress or (lambda msg: None)
    while True:
        until = changes[0][0] if changes else math.inf
        if sup is not None:
            detect = _combined_detector(sup, pending_box, pending_falls)
            ex = execute(sup, layout, w.pm, policy=policy, t0=t, until=until, detect=detect,
                         positions=w.xy, speed={r: rb.speed for r, rb in w.robots.items()},
                         delay=w.delay(stage))
            w.absorb(sup, ex)
            t = max(t, ex.end_time)
            rest = None if ex.complete else _rest(sup, ex, policy)
            falling = [
                ev for ev in pending_falls
                if ex.trigger is not None and ex.trigger.src == ev.target
                and ex.interrupted_at == ex.trigger.report
            ]
            if falling:
                ev = falling[0]
                pending_falls.remove(ev)
                stage += 1
                sup = rest
                if w.robots_in(ev.target):
                    pending_falls.append(ev)  # pragma: no cover - its holder just left
                    continue
                if ev.detect == "robot":
                    pending_box = TimedEvent(t, "box", ev.target, "robot")
                    w.box_log.append({"cell": ev.target, "due": ev.at, "fell": t,
                                      "note": "deferred until the cell was free"})
                else:
                    sup = _apply_event(w, TimedEvent(t, "box", ev.target, "immediate"), t, sup, say)
                continue
            if ex.trigger is not None and pending_box is not None:
                box = pending_box
                pending_box = None
                w.boxes.add(box.target)
                w.box_log.append({"cell": box.target, "fell": box.at, "detected": t,
                                  "by": ex.trigger.robot,
                                  "at_cell": ex.trigger.src if ex.trigger.dst == box.target
                                  else ex.trigger.dst})
                say(f"t={t:.1f}: box on {box.target} detected by robot {ex.trigger.robot}")
                stage += 1
                sup = w.recompute(t, f"box on {box.target} (detected by robot {ex.trigger.robot})",
                                  box.target)
                continue
            if rest is not None and until == math.inf:  # pragma: no cover
                raise RuntimeError("execution stopped with no change due")
            sup = rest
        if not changes:
            break
        tc, _, change = changes.pop(0)
        t = max(t, tc)
        stage += 1
        if hasattr(change, "tasks"):
            for task in change.tasks:
                w.add_robot(task, t)
                if task.position is not None:
                    initial_cells[task.robot] = task.position
                    initial_xy[task.robot] = layout.centre(task.position)
                    w.xy[task.robot] = layout.centre(task.position)
            cause = f"batch of {len(change.tasks)} tasks"
            say(f"t={t:.1f}: {cause}")
            sup = w.recompute(t, cause)
        elif isinstance(change, TimedEvent):
            if change.kind == "box" and w.robots_in(change.target):
                # A box due on a cell a robot holds falls as soon as the robot has left it.
                pending_falls.append(change)
                say(f"t={t:.1f}: box due on {change.target} waits for the cell to clear")
                continue
            sup = _apply_event(w, change, t, sup, say)
            if change.kind == "box" and change.detect == "robot" and change.target not in w.boxes:
                pending_box = change
    makespan = max((o.delivered or 0.0 for o in w.orders.values()), default=0.0)
    makespan = max([makespan] + [mv.report for mv in w.moves])
    stuck = [r for r, rb in w.robots.items() if rb.status == "active"]
    result = RunResult(
        sc.name, policy, seed, w.moves, sorted(w.log, key=lambda x: (x[0], x[2] != "report", x[1])),
        w.recomputations, w.orders, sorted(w.robots), w.removed, w.box_log, w.failure_log,
        makespan, None, deadlocks=len(stuck),
    )
    if check:
        result.trajectory = check_trajectories(
            w.moves, w.pm, result.robots, t_end=makespan, delivery=layout.delivery,
            initial=initial_xy, initial_cells=initial_cells, removed=_parked_forever(w, makespan),
            cols=layout.cols,
        )
    return result


