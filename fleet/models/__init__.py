"""Models: the warehouse grid, the robots' automata and their tasks (paper 3.1.1).

Layouts and their ASCII maps (:mod:`~fleet.models.layout`), distances and the DAGs of all shortest
paths over the aisles (:mod:`~fleet.models.paths`), the per-robot automata G_k from all
shortest paths (:mod:`~fleet.models.automaton`; many at once: :mod:`~fleet.models.batch`), the
detour models (:mod:`~fleet.models.detour`), and seeded random tasks
(:mod:`~fleet.models.tasks`). Plain data in memory; every other stage builds on these.
"""

from fleet.models.automaton import (
    AT_ITEM,
    DELIVERED,
    TO_GOAL,
    TO_ITEM,
    WAITING,
    RobotModel,
    build_model,
    validate_task,
)
from fleet.models.batch import build_models
from fleet.models.detour import build_detour_model
from fleet.models.layout import ACCESS_RULES, AISLE, MAX_CELLS, SHELF, WALL, Layout, parse_ascii
from fleet.models.paths import GridPaths, grid_graph
from fleet.models.tasks import pickable_items, random_tasks

__all__ = [
    "ACCESS_RULES",
    "AISLE",
    "AT_ITEM",
    "DELIVERED",
    "MAX_CELLS",
    "SHELF",
    "TO_GOAL",
    "TO_ITEM",
    "WAITING",
    "WALL",
    "GridPaths",
    "Layout",
    "RobotModel",
    "build_detour_model",
    "build_model",
    "build_models",
    "grid_graph",
    "parse_ascii",
    "pickable_items",
    "random_tasks",
    "validate_task",
]
