"""The controller of a running fleet and its parts (paper 3.3).

:class:`Controller` executes a supervisor on the point-mass robots and reconfigures it online.
Its parts, one concept per module: the fleet's state as plain data (:mod:`.state`), the run's
records (:mod:`.recorder`), changes applied to the state (:mod:`.changes`), the recomputation as
a function of state and change (:mod:`.reconfigure`, incremental where it can be:
:mod:`.incremental`), and the robots' automata, kept or rebuilt (:mod:`.remodel`).
"""

from fleet.operations.control.controller import Controller
from fleet.operations.control.incremental import MAX_SLACK, WEAVE_MAX, WIDEN_STEPS
from fleet.operations.control.reconfigure import (
    CUT_OFF_DETOURS,
    DETOUR_CORE,
    EXTENDED_BUDGET,
    PIBT_SECONDS,
    PORTFOLIO_EVENTS,
    RECOMPUTE_SECONDS,
    RECOMPUTE_STATES,
    SLACK_STEP,
    YIELD_SECONDS,
    Change,
    Reconfiguration,
    recompute,
)
from fleet.operations.control.recorder import Recorder
from fleet.operations.control.state import FleetState, RobotState, RobotStatus

__all__ = [
    "CUT_OFF_DETOURS", "DETOUR_CORE", "EXTENDED_BUDGET", "MAX_SLACK", "PIBT_SECONDS",
    "PORTFOLIO_EVENTS", "RECOMPUTE_SECONDS", "RECOMPUTE_STATES", "SLACK_STEP", "WEAVE_MAX",
    "WIDEN_STEPS", "YIELD_SECONDS",
    "Change", "Controller", "FleetState", "Reconfiguration", "Recorder", "RobotState",
    "RobotStatus", "recompute",
]
