"""Operations: the running fleet and its changes over time (paper 3.3).

The controller (execution with online reconfiguration, :mod:`~fleet.operations.control`), the
detection of changes that interrupt execution, a scenario's run and its records, the stochastic
SimPy world with its dispatcher, Monte Carlo batches and their summary statistics.
"""

from fleet.operations.control import (
    DETOUR_CORE,
    EXTENDED_BUDGET,
    MAX_SLACK,
    PORTFOLIO_EVENTS,
    RECOMPUTE_SECONDS,
    RECOMPUTE_STATES,
    SLACK_STEP,
    WEAVE_MAX,
    WIDEN_STEPS,
    Controller,
    RobotStatus,
)
from fleet.operations.detection import box_detector
from fleet.operations.montecarlo import apply_override, parse_assignment, run_job, summarise
from fleet.operations.records import OrderRecord, OrderStatus, Recomputation, RunResult
from fleet.operations.run import run_scenario
from fleet.operations.stats import mean_ci, percentile, t_half_width
from fleet.operations.world import (
    DISPATCH_POLICIES,
    MAX_EVENTS,
    MAX_FLEET,
    MAX_RATE,
    WorldConfig,
    WorldResult,
    simulate,
    world_from_dict,
)

__all__ = [
    "DETOUR_CORE",
    "DISPATCH_POLICIES",
    "EXTENDED_BUDGET",
    "MAX_EVENTS",
    "MAX_FLEET",
    "MAX_RATE",
    "MAX_SLACK",
    "PORTFOLIO_EVENTS",
    "RECOMPUTE_SECONDS",
    "RECOMPUTE_STATES",
    "SLACK_STEP",
    "WEAVE_MAX",
    "WIDEN_STEPS",
    "Controller",
    "OrderRecord",
    "OrderStatus",
    "Recomputation",
    "RobotStatus",
    "RunResult",
    "WorldConfig",
    "WorldResult",
    "apply_override",
    "box_detector",
    "mean_ci",
    "parse_assignment",
    "percentile",
    "run_job",
    "run_scenario",
    "simulate",
    "summarise",
    "t_half_width",
    "world_from_dict",
]
