"""Hypothesis strategies shared by the property tests: small random warehouses and tasks."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from fleet.models.layout import AISLE, SHELF, WALL, Layout
from fleet.models.tasks import pickable_items
from fleet.types import Task

__all__ = ["instances", "head_on", "models_or_reject"]


@st.composite
def instances(
    draw, *, anywhere=None, on_grid_weight=2, access=("above-below",), rows=(3, 5), cols=(2, 5),
    robots=(2, 3), inner=(AISLE, AISLE, SHELF, WALL),
):
    """A small layout and 2-3 tasks.

    ``anywhere`` forces MAPF-like start/goal cells (any aisle cell) or the paper's (top and bottom
    rows); ``on_grid_weight`` to 1 is the odds that a robot starts on the grid rather than in the
    waiting area; ``access`` lists the item access rules to draw from; ``rows``, ``cols`` and
    ``robots`` are inclusive ranges; cells of the inner rows are drawn from ``inner``.
    """
    rows = draw(st.integers(*rows))
    cols = draw(st.integers(*cols))
    kinds = np.zeros(rows * cols, dtype=np.int8)
    for r in range(1, rows - 1):
        for c in range(cols):
            kinds[r * cols + c] = draw(st.sampled_from(inner))
    if anywhere is None:
        anywhere = draw(st.booleans())  # MAPF-like: robots cross in every direction
    if anywhere:
        starts = goals = frozenset(i + 1 for i in range(rows * cols) if kinds[i] == AISLE)
    else:
        starts = frozenset(range(1, cols + 1))
        goals = frozenset(range((rows - 1) * cols + 1, rows * cols + 1))
    lay = Layout(rows, cols, kinds, starts, goals, access=draw(st.sampled_from(access)))
    aisles = lay.aisle_cells()
    items = pickable_items(lay)
    n = draw(st.integers(*robots))
    tasks, used = [], set()
    for k in range(1, n + 1):
        item = draw(st.sampled_from(items)) if items and draw(st.booleans()) else None
        on_grid = draw(st.sampled_from([True] * on_grid_weight + [False]))
        pos = draw(st.sampled_from(aisles)) if on_grid else None
        if pos is not None:
            if pos in used:
                pos = None
            else:
                used.add(pos)
        carrying = item is not None and pos is not None and draw(st.booleans())
        tasks.append(Task(k, draw(st.sampled_from(sorted(starts))), draw(st.sampled_from(sorted(goals))),
                          item=item, position=pos, carrying=carrying))
    return lay, tasks


@st.composite
def head_on(draw, *, robots=(2, 3)):
    """Robots on the grid facing each other along one row of a small open layout (MAPF rules).

    Their shortest paths run through each other's cells, so the sequential-clearance certificate
    fails at the start and the exhaustive core search decides; detours can get them past.
    """
    rows = draw(st.integers(2, 4))
    cols = draw(st.integers(3, 6))
    kinds = np.zeros(rows * cols, dtype=np.int8)
    lane = draw(st.integers(0, rows - 1))
    for r in range(rows):
        if r != lane:
            for c in range(cols):
                kinds[r * cols + c] = draw(st.sampled_from([AISLE, AISLE, WALL]))
    lay = Layout(rows, cols, kinds, None, None, access="adjacent")
    row = [lane * cols + c + 1 for c in range(cols)]
    n = draw(st.integers(*robots))
    where = draw(st.lists(st.sampled_from(row), min_size=n, max_size=n, unique=True))
    tasks = [
        Task(k + 1, p, draw(st.sampled_from(row)), position=p, carrying=True)
        for k, p in enumerate(where)
    ]
    return lay, tasks


def models_or_reject(lay, tasks):
    """The robots' automata, or the example rejected (a task the layout cannot serve)."""
    from hypothesis import assume

    from fleet.errors import FleetError
    from fleet.models.batch import build_models

    try:
        return build_models(lay, tasks)
    except FleetError:
        assume(False)
        raise  # (assume raises)
