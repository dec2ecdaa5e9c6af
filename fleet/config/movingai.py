"""MovingAI MAPF benchmark files: ``.map`` grids and ``.scen`` task lists.

Format (movingai.com/benchmarks/mapf): a ``.map`` file has the header ``type octile``, ``height H``,
``width W``, ``map`` and then H rows of W characters (``.``/``G``/``S`` free, ``T``/``@``/``O``/``W``
obstacle). A ``.scen`` file starts with ``version 1``; each further line is
``bucket map width height start_x start_y goal_x goal_y optimal_length`` with 0-based x = column
and y = row from the top-left.

MovingAI obstacles are walls: the maps carry no shelves, and the scenarios have no items.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fleet.config.inputs import read_text, shorten
from fleet.errors import ScenarioError
from fleet.models.layout import AISLE, MAX_CELLS, WALL, Layout
from fleet.types import Cell, Task

__all__ = ["read_map", "parse_map", "read_scen", "parse_scen", "scen_tasks"]

_FREE = set(".GS")
_BLOCKED = set("T@OW")


def parse_map(text: str, *, name: str = "movingai") -> Layout:
    """Parse the text of a MovingAI ``.map`` file into a :class:`Layout`.

    Any free cell may be a start or a goal (``start_cells = goal_cells = None``).
    """
    lines = text.splitlines()
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            header[parts[0]] = parts[1]
        i += 1
    if i == len(lines):
        raise ScenarioError(f"{name}: no 'map' line in the MovingAI header")
    given = {key: header.get(key, "") for key in ("height", "width")}
    for key, value in given.items():
        # Checked before anything is allocated: the header alone must not cost memory.
        if not (value.isascii() and value.isdigit()):
            raise ScenarioError(f"{name}: MovingAI header needs a positive integer {key}, "
                                f"got {shorten(value)}")
    height, width = (int(given[k]) if len(given[k]) <= 12 else MAX_CELLS + 1
                     for k in ("height", "width"))
    if not 1 <= height * width <= MAX_CELLS:
        raise ScenarioError(f"{name}: MovingAI header says height {shorten(given['height'])}, "
                            f"width {shorten(given['width'])}: a map has 1 to {MAX_CELLS:,} cells")
    rows = [ln.rstrip() for ln in lines[i + 1 : i + 1 + height]]
    if len(rows) != height:
        raise ScenarioError(f"{name}: header says height {height}, found {len(rows)} rows")
    for r, row in enumerate(rows):
        if len(row) != width:
            raise ScenarioError(f"{name}: row {r + 1} has {len(row)} characters, width is {width}")
    kinds = np.empty(height * width, dtype=np.int8)
    for r, row in enumerate(rows):
        for c, ch in enumerate(row):
            if ch in _FREE:
                kinds[r * width + c] = AISLE
            elif ch in _BLOCKED:
                kinds[r * width + c] = WALL
            else:
                raise ScenarioError(
                    f"{name}: unknown map character {ch!r} at row {r + 1}, column {c + 1}"
                )
    return Layout(height, width, kinds, None, None, access="adjacent", name=name)


def read_map(path: str | Path) -> Layout:
    """Read a MovingAI ``.map`` file."""
    p = Path(path)
    return parse_map(read_text(p, "map file"), name=p.name)


def parse_scen(
    text: str, *, name: str = "scen", size: tuple[int, int] | None = None,
) -> list[tuple[int, int, int, int]]:
    """Parse a ``.scen`` text into ``(start_x, start_y, goal_x, goal_y)`` tuples, file order.

    With ``size`` (the map's width and height) every line must be for a map of that size."""
    out: list[tuple[int, int, int, int]] = []
    for ln_no, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts or parts[0] == "version":
            continue
        if len(parts) < 8:
            raise ScenarioError(f"{name}: line {ln_no} has {len(parts)} fields, expected 9")
        try:
            sx, sy, gx, gy = (int(v) for v in parts[4:8])
        except ValueError as exc:
            raise ScenarioError(f"{name}: line {ln_no}: coordinates are not integers") from exc
        if size is not None and _size_of(parts) != size:
            raise ScenarioError(
                f"{name}: line {ln_no} is for a map of width {shorten(parts[2])} and height "
                f"{shorten(parts[3])}; the map is {size[0]} x {size[1]}")
        out.append((sx, sy, gx, gy))
    return out


def _size_of(parts: list[str]) -> tuple[int, int] | None:
    """The map width and height a ``.scen`` line is for (``None`` if they are not integers)."""
    try:
        return int(parts[2]), int(parts[3])
    except ValueError:
        return None


def read_scen(path: str | Path, size: tuple[int, int] | None = None) -> list[tuple[int, int, int, int]]:
    """Read a MovingAI ``.scen`` file (see :func:`parse_scen` for ``size``)."""
    p = Path(path)
    return parse_scen(read_text(p, "scenario file"), name=p.name, size=size)


def scen_tasks(
    layout: Layout,
    entries: list[tuple[int, int, int, int]],
    count: int,
    *,
    on_grid: bool = False,
    first_robot: int = 1,
) -> list[Task]:
    """Turn the first ``count`` scenario entries into start -> goal tasks.

    Parameters
    ----------
    on_grid
        ``False``: robots wait off the grid and enter at their start cell (as from the paper's
        waiting area). ``True``: robots start on their start cells (MAPF rules). In both cases a
        robot leaves the grid at its goal, as at delivery.
    """
    if count > len(entries):
        raise ScenarioError(f"scenario has {len(entries)} agents, {count} were asked for")

    def to_cell(x: int, y: int) -> Cell:
        if not (0 <= x < layout.cols and 0 <= y < layout.rows):
            raise ScenarioError(f"{layout.name}: coordinate ({x}, {y}) is outside the map")
        c = layout.cell(y + 1, x + 1)
        if not layout.is_aisle(c):
            raise ScenarioError(f"{layout.name}: coordinate ({x}, {y}) is an obstacle")
        return c

    tasks = []
    for i, (sx, sy, gx, gy) in enumerate(entries[:count]):
        s, g = to_cell(sx, sy), to_cell(gx, gy)
        tasks.append(
            Task(robot=first_robot + i, start=s, goal=g, position=s if on_grid else None)
        )
    return tasks
