"""Seeded random tasks on a layout (for the case study, benchmarks and property tests)."""

from __future__ import annotations

import random

from fleet.errors import ScenarioError
from fleet.models.layout import Layout
from fleet.types import Task

__all__ = ["random_tasks", "pickable_items"]


def pickable_items(layout: Layout) -> list[int]:
    """Shelf cells that can be picked under the layout's access rule."""
    out = []
    for c in layout.shelf_cells():
        if layout.access == "above-below":
            if layout.is_aisle(layout.above(c)) and layout.is_aisle(layout.below(c)):
                out.append(c)
        elif layout.access_cells(c):
            out.append(c)
    return out


def random_tasks(
    layout: Layout, n: int, seed: int, *, first_robot: int = 1, items: bool = True
) -> list[Task]:
    """``n`` tasks with start, item and goal drawn uniformly (with replacement) by ``seed``.

    >>> from fleet.models.layout import parse_ascii
    >>> lay = parse_ascii(["...", ".#.", "..."])
    >>> random_tasks(lay, 1, seed=0)[0].item
    5
    """
    if n < 0:
        raise ScenarioError(f"number of tasks {n} is negative")
    rng = random.Random(seed)
    starts, goals = layout.allowed_starts(), layout.allowed_goals()
    shelf = pickable_items(layout) if items else []
    if not starts or not goals:
        raise ScenarioError(f"layout {layout.name!r} has no start or no goal cells")
    if items and not shelf:
        raise ScenarioError(f"layout {layout.name!r} has no pickable shelf cell")
    return [
        Task(
            robot=first_robot + k,
            start=rng.choice(starts),
            goal=rng.choice(goals),
            item=rng.choice(shelf) if items else None,
        )
        for k in range(n)
    ]
