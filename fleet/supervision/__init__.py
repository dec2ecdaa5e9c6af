"""Supervision: supervisors over the robots' automata (paper 3.1, Algorithm 1) and their checks.

iSupCon in both modes (:mod:`~fleet.supervision.isupcon`) with its searches (space-time planning
and its improvement by replanned neighbourhoods, PIBT and robots backing off, clearance
certificates), plans re-timed as early as possible (:mod:`~fleet.supervision.compact`), the
supervisor itself, detour escalation, the independent verifier, the
monolithic libFAUDES supervisor and the CP-SAT makespan baselines; and the plan-level steps of an
online change: what a replan keeps, rerouting, the rescue of a failed robot and weaving a trip
into a running plan.

``prioritized_plan`` here is the default mode's planner (:mod:`~fleet.supervision.spacetime`), as
in :mod:`fleet`; the baseline of that name is :func:`fleet.supervision.baselines.prioritized_plan`.
"""

from fleet.supervision.baselines import BaselineResult, optimal_makespan, schedule_paths
from fleet.supervision.budget import Budget
from fleet.supervision.clearance import ENTRY_RULES, certified_plan
from fleet.supervision.core import peel
from fleet.supervision.detours import DetourResult, supervise_with_detours
from fleet.supervision.isupcon import (
    MODES,
    SEARCHES,
    compact_plan,
    isupcon,
    lower_bound,
    pibt_supervisor,
    split_rounds,
    yielding_supervisor,
)
from fleet.supervision.monolithic import (
    MonolithicResult,
    included_in,
    monolithic_supervisor,
    robot_generator,
)
from fleet.supervision.pibt import chain_model, descent_model, pibt_plan
from fleet.supervision.replan import (
    WAY_WINDOW,
    clears_off_paths,
    in_the_way,
    reachable_cells,
    replay,
    same_task,
)
from fleet.supervision.reroute import continuation_model, turn_points
from fleet.supervision.rescue import rescue_ends, rescue_plan
from fleet.supervision.reservations import Reservations, plan_robot
from fleet.supervision.retime import order_steps, plan_paths, retime_plan
from fleet.supervision.spacetime import StuckError, prioritized_plan
from fleet.supervision.supervisor import SearchStats, Supervisor
from fleet.supervision.timed import order_round, timed_events
from fleet.supervision.verify import VerificationReport, verify_supervisor
from fleet.supervision.walks import find_path, postorder
from fleet.supervision.weave import weave
from fleet.supervision.yielding import Sidings, grid_sidings, yield_model

__all__ = [
    "ENTRY_RULES",
    "MODES",
    "SEARCHES",
    "WAY_WINDOW",
    "BaselineResult",
    "Budget",
    "DetourResult",
    "MonolithicResult",
    "Reservations",
    "SearchStats",
    "Sidings",
    "StuckError",
    "Supervisor",
    "VerificationReport",
    "certified_plan",
    "chain_model",
    "clears_off_paths",
    "compact_plan",
    "continuation_model",
    "descent_model",
    "find_path",
    "grid_sidings",
    "in_the_way",
    "included_in",
    "isupcon",
    "lower_bound",
    "monolithic_supervisor",
    "optimal_makespan",
    "order_round",
    "order_steps",
    "peel",
    "pibt_plan",
    "pibt_supervisor",
    "plan_paths",
    "plan_robot",
    "postorder",
    "prioritized_plan",
    "reachable_cells",
    "retime_plan",
    "replay",
    "rescue_ends",
    "rescue_plan",
    "robot_generator",
    "same_task",
    "schedule_paths",
    "split_rounds",
    "supervise_with_detours",
    "timed_events",
    "turn_points",
    "verify_supervisor",
    "weave",
    "yield_model",
    "yielding_supervisor",
]
