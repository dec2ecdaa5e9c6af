"""fleet: supervisory control (iSupCon) and simulation of warehouse robot fleets.

The public API, re-exported from one module per concept:

- layouts: :class:`Layout`, :func:`parse_ascii`, MovingAI :func:`read_map` / :func:`read_scen`,
  :func:`grid_graph` (the aisles as a networkx graph), :class:`GridPaths` (distances);
- robot automata: :class:`RobotModel`, :func:`build_model`, :func:`build_models`,
  :func:`build_detour_model`; :func:`supervise_with_detours` (iSupCon with detour escalation);
- supervisors: :func:`isupcon` (default and faithful modes), :func:`prioritized_plan` (the
  default mode's space-time planner, incremental with ``keep``), :class:`Supervisor`,
  :func:`verify_supervisor` (independent checker), :func:`monolithic_supervisor` (libFAUDES);
- physical level: :class:`PointMass`, :func:`closed_form`, :func:`stop_time`, :func:`integrate`;
- scenarios: :class:`Scenario`, :func:`scenario_from_dict`.
"""

from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.errors import (
    BudgetExceededError,
    FleetError,
    LayoutError,
    ModelSizeError,
    NoSupervisorError,
    ScenarioError,
    UnreachableError,
    VerificationError,
)
from fleet.models.automaton import RobotModel, build_model
from fleet.models.batch import build_models
from fleet.models.detour import build_detour_model
from fleet.models.layout import Layout, parse_ascii
from fleet.models.paths import GridPaths, grid_graph
from fleet.models.tasks import random_tasks
from fleet.operations.records import OrderRecord, OrderStatus, Recomputation, RunResult
from fleet.physical.dynamics import PointMass, closed_form, integrate, stop_time
from fleet.supervision.detours import DetourResult, supervise_with_detours
from fleet.supervision.isupcon import MODES, SEARCHES, isupcon, lower_bound, split_rounds
from fleet.supervision.spacetime import StuckError, prioritized_plan
from fleet.supervision.supervisor import SearchStats, Supervisor
from fleet.supervision.verify import VerificationReport, verify_supervisor
from fleet.types import Cell, Event, RobotId, Task

__all__ = [
    "BudgetExceededError",
    "Cell",
    "DetourResult",
    "Event",
    "FleetError",
    "GridPaths",
    "Layout",
    "PointMass",
    "LayoutError",
    "ModelSizeError",
    "MODES",
    "NoSupervisorError",
    "OrderRecord",
    "OrderStatus",
    "Recomputation",
    "RunResult",
    "RobotId",
    "RobotModel",
    "SEARCHES",
    "ScenarioError",
    "SearchStats",
    "StuckError",
    "Supervisor",
    "Task",
    "UnreachableError",
    "VerificationError",
    "VerificationReport",
    "build_detour_model",
    "build_model",
    "build_models",
    "grid_graph",
    "closed_form",
    "integrate",
    "isupcon",
    "lower_bound",
    "parse_ascii",
    "prioritized_plan",
    "random_tasks",
    "read_map",
    "read_scen",
    "scen_tasks",
    "split_rounds",
    "stop_time",
    "supervise_with_detours",
    "verify_supervisor",
]

__version__ = "0.1.0"
