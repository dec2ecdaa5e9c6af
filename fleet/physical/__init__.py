"""Physical level: point-mass robots executing a supervisor's plan (paper 3.2).

The dynamics and their exact stop times (:mod:`~fleet.physical.dynamics`), a move and its timing
(:mod:`~fleet.physical.moves`), the command/report loop that schedules a plan's moves
(:mod:`~fleet.physical.executor`; the dependency policy's incremental schedule,
:mod:`~fleet.physical.dependency`), a plan executed a piece at a time
(:mod:`~fleet.physical.plan_run`) and the trajectory checker (:mod:`~fleet.physical.trajectory`).
"""

from fleet.physical.dependency import Reusable, Schedule
from fleet.physical.dynamics import SAFE_SEPARATION, PointMass, closed_form, integrate, stop_time
from fleet.physical.executor import (
    POLICIES,
    Execution,
    Move,
    apply_moves,
    can_follow,
    execute,
    has_lift,
    move_position,
    schedule,
    waypoint,
)
from fleet.physical.plan_run import PlanRun
from fleet.physical.trajectory import TrajectoryReport, check_trajectories, sample_positions

__all__ = [
    "POLICIES",
    "SAFE_SEPARATION",
    "Execution",
    "Move",
    "PlanRun",
    "PointMass",
    "Reusable",
    "Schedule",
    "TrajectoryReport",
    "apply_moves",
    "can_follow",
    "check_trajectories",
    "closed_form",
    "execute",
    "has_lift",
    "integrate",
    "move_position",
    "sample_positions",
    "schedule",
    "stop_time",
    "waypoint",
]
