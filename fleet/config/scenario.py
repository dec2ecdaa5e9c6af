"""Scenarios as plain data: a layout, batches of tasks and timed events.

:func:`scenario_from_dict` validates a dictionary (as read from YAML by :mod:`fleet.config.io`) and
raises a one-line :class:`ScenarioError` naming the source, the field and the value: first
against the schema (the pydantic models of :mod:`fleet.config.schema`, whose JSON Schema
``fleet schema`` prints), then against the layout. The core never reads files itself except
MovingAI maps named by the scenario, resolved relative to it.

A scenario with every key (all besides ``layout`` optional)::

    name: case-study
    description: free text
    layout:
      map: |            # ASCII: '.' aisle, '#' shelf, '@'/'T'/'X' wall
        ..........
      movingai: path/to/file.map       # instead of map
      shelves: true                    # MovingAI: inner obstacles next to an aisle are shelves
      start_cells: [1, 2]              # default: aisle cells of the top row (any aisle: MovingAI)
      goal_cells: [61, 62]             # default: aisle cells of the bottom row; either may be a
                                       # side: left | right | top | bottom (its aisle cells)
      access: above-below | adjacent   # item access rule
    tasks: [...]                       # one batch at time 0, or:
    batches:
      - at: 0.0
        tasks:
          - {robot: 1, start: 7, item: 32, goal: 70}
          - {robot: 2, start: 3, goal: 64, position: 23}   # no item, already on the grid
      - at: 40.0
        movingai_scen: {file: x.scen, count: 100, on_grid: false}
    events:
      - {at: 80.0, box: 54, detect: robot}     # or detect: immediate
      - {at: 90.0, clear: 54}
      - {at: 95.0, failure: 7}
    dynamics: {gain: [1.0, 1.0], stop_distance: 0.1}
    world:                     # the stochastic world (fleet montecarlo), see fleet.operations.world
      fleet: 30                # robots
      horizon: 28800           # time units
      arrival_rate: 240        # orders per hour (Poisson); or rate_table: [per hour, ...]
      schedule: [1.0, 5.0]     # or fixed arrival times
      popularity: abc          # uniform | zipf (zipf_s: 1.0) | abc (abc: [0.8, 0.15, 0.05])
      box_rate: 2              # boxes per hour on free aisle cells; clear_mean: 120 (or null)
      failure_rate: 0.05       # per robot-hour while moving
      return_mean: 10          # mean return time to the waiting area
      batching_window: 0       # gather dispatches for this long
      time_unit_seconds: 1     # seconds per time unit (for the per-hour rates)
      policy: dependency       # execution policy; mode: default | faithful

Limits (each a one-line error): numbers are finite; times (``at``) from 0 to 1e9; ``gain``
entries from 0.01 to 100; integers at most 1e9; at most 10,000 tasks and 100,000 events; robots
of one batch already on the grid (``position``, on-grid ``.scen`` starts) on distinct cells;
``name`` at most 100 characters; a map with at least one aisle cell. The world's limits are in
:mod:`fleet.operations.world`, file sizes and YAML aliases in :mod:`fleet.config.inputs` and :mod:`fleet.config.io`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fleet.config.inputs import MAX_ROBOTS, shorten
from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.config.schema import (
    GAIN_RANGE,
    MAX_NAME,
    LayoutDoc,
    ScenRef,
    TaskDoc,
    validate_document,
)
from fleet.errors import FleetError, ScenarioError
from fleet.models.automaton import validate_task
from fleet.models.layout import AISLE, SHELF, WALL, Layout, parse_ascii
from fleet.types import Cell, Task

__all__ = ["GAIN_RANGE", "Batch", "TimedEvent", "Dynamics", "Scenario", "scenario_from_dict"]


@dataclass(frozen=True)
class Batch:
    """Tasks dispatched together at time ``at``."""

    at: float
    tasks: tuple[Task, ...]


@dataclass(frozen=True)
class TimedEvent:
    """A change at time ``at``: ``kind`` is ``box``, ``clear`` or ``failure``; ``target`` the
    cell (box, clear) or robot (failure); ``detect`` how a box is noticed."""

    at: float
    kind: str
    target: int
    detect: str = "robot"


@dataclass(frozen=True)
class Dynamics:
    """Point-mass dynamics: diagonal gain F and stop distance d (case study: F = I, d = 0.1)."""

    gain: tuple[float, float] = (1.0, 1.0)
    stop_distance: float = 0.1


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    layout: Layout
    batches: tuple[Batch, ...]
    events: tuple[TimedEvent, ...] = ()
    dynamics: Dynamics = field(default_factory=Dynamics)
    description: str = ""
    world: Mapping[str, Any] | None = None
    """The stochastic world's parameters, validated by :func:`fleet.operations.world.world_from_dict`."""

    def tasks(self, batches: int | None = None) -> list[Task]:
        """Tasks of the first ``batches`` batches (all by default), in order."""
        chosen = self.batches if batches is None else self.batches[:batches]
        return [t for b in chosen for t in b.tasks]


class _Ctx:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, msg: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {where}: {msg}")


def _layout(ctx: _Ctx, d: LayoutDoc, base: Path | None) -> Layout:
    access: str | None = d.access
    starts, goals, shelves = d.start_cells, d.goal_cells, d.shelves
    if shelves and d.movingai is None:
        raise ctx.fail("layout.shelves", "applies to MovingAI maps only ('#' marks ASCII shelves)")
    if shelves and access == "above-below":
        raise ctx.fail("layout.access", "shelves of a MovingAI map are picked from an adjacent "
                                        "aisle: access must be adjacent")
    if (d.map is None) == (d.movingai is None):
        raise ctx.fail("layout", "give exactly one of 'map' (ASCII) or 'movingai' (a .map file)")
    try:
        listed_starts = None if isinstance(starts, str) else starts
        listed_goals = None if isinstance(goals, str) else goals
        if d.map is not None:
            lay = parse_ascii(d.map, start_cells=listed_starts, goal_cells=listed_goals,
                              access=access or "above-below", name=ctx.source)
            kinds = lay.kinds
        else:
            lay = read_map(_resolve(ctx, d.movingai or "", "layout.movingai", base))
            if starts is None and goals is None and access is None and not shelves:
                return lay
            kinds = _shelves(lay) if shelves else lay.kinds
            access = access or lay.access
        if d.map is not None and listed_starts is starts and listed_goals is goals:
            return lay
        return Layout(
            lay.rows,
            lay.cols,
            kinds,
            _ends(lay, kinds, starts, lay.start_cells if d.map is not None else None),
            _ends(lay, kinds, goals, lay.goal_cells if d.map is not None else None),
            access=access or "above-below",
            name=lay.name,
        )
    except ScenarioError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith(ctx.source) else f"{ctx.source}: {msg}") from exc


def _shelves(lay: Layout) -> Any:
    """Kinds with every obstacle cell off the map's border that touches an aisle cell made a
    shelf (MovingAI maps mark shelves and walls alike)."""
    k = lay.kinds.reshape(lay.rows, lay.cols).copy()
    aisle = k == AISLE
    near = np.zeros_like(aisle)
    near[1:, :] |= aisle[:-1, :]
    near[:-1, :] |= aisle[1:, :]
    near[:, 1:] |= aisle[:, :-1]
    near[:, :-1] |= aisle[:, 1:]
    inner = np.zeros_like(aisle)
    inner[1:-1, 1:-1] = True
    k[(k == WALL) & near & inner] = SHELF
    return k.reshape(-1)


def _ends(lay: Layout, kinds: Any, given: list[int] | str | None,
          parsed: frozenset[Cell] | None) -> frozenset[Cell] | None:
    """Start or goal cells: a side's aisle cells, the listed cells, or the layout's own."""
    if isinstance(given, str):
        return frozenset(_side(lay, kinds, given))
    if given is not None:
        return frozenset(given)
    return parsed


def _side(lay: Layout, kinds: Any, side: str) -> list[int]:
    """Aisle cells of the outermost column or row on ``side`` that has any."""
    grid = np.asarray(kinds).reshape(lay.rows, lay.cols) == AISLE
    lines = range(lay.cols) if side in ("left", "right") else range(lay.rows)
    order = list(lines) if side in ("left", "top") else list(reversed(lines))
    for j in order:
        line = grid[:, j] if side in ("left", "right") else grid[j, :]
        if line.any():
            idx = np.flatnonzero(line)
            if side in ("left", "right"):
                return [int(r) * lay.cols + j + 1 for r in idx]
            return [j * lay.cols + int(c) + 1 for c in idx]
    raise ScenarioError(f"layout {lay.name!r} has no aisle cell on its {side} side")


def _resolve(ctx: _Ctx, value: str, where: str, base: Path | None) -> Path:
    p = Path(value)
    if not p.is_absolute() and base is not None:
        p = base / p
    try:
        # Outside first: whether a file exists elsewhere is not the scenario's to learn.
        outside = base is not None and not p.resolve().is_relative_to(base.resolve())
        found, folder = p.is_file(), p.is_dir()
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte
        why = exc.strerror if isinstance(exc, OSError) else str(exc)
        raise ctx.fail(where, f"file {shorten(value, 100)} cannot be looked up ({why})") from exc
    if outside:
        # A scenario reads files from its own folder only (an untrusted scenario must not make
        # fleet read, and quote, files elsewhere).
        raise ctx.fail(where, f"file {shorten(value, 100)} is outside the scenario's folder "
                              "(map and scen files are read from it or below it)")
    if not found:
        raise ctx.fail(where, f"file {shorten(value, 100)} "
                              + ("is a folder" if folder else "does not exist"))
    return p


def _task(d: TaskDoc) -> Task:
    return Task(robot=d.robot, start=d.start, goal=d.goal, item=d.item, position=d.position,
                carrying=d.carrying)


def _batch(
    ctx: _Ctx, at: float, docs: list[TaskDoc], scen: ScenRef | None, where: str, layout: Layout,
    base: Path | None, next_robot: int,
) -> Batch:
    tasks = [_task(t) for t in docs]
    # the top-level ``tasks:`` form is one batch: its tasks are named tasks[k]
    named = "tasks" if where == "tasks" else f"{where}.tasks"
    labels = [f"{named}[{k}].position" for k in range(len(tasks))]
    if scen is not None:
        path = _resolve(ctx, scen.file, f"{where}.movingai_scen.file", base)
        try:
            agents = scen_tasks(layout, read_scen(path, (layout.cols, layout.rows)), scen.count,
                                on_grid=scen.on_grid, first_robot=next_robot + len(tasks))
        except ScenarioError as exc:
            raise ctx.fail(f"{where}.movingai_scen", str(exc)) from exc
        tasks += agents
        labels += [f"{where}.movingai_scen agent {k + 1} start" for k in range(len(agents))]
    _distinct_positions(ctx, layout, tasks, labels)
    return Batch(at, tuple(tasks))


def _distinct_positions(ctx: _Ctx, layout: Layout, tasks: list[Task], labels: list[str]) -> None:
    """Robots of one batch already on the grid stand on different cells (two on one cell would
    be a collision from the start, which no supervisor can undo)."""
    first: dict[int, str] = {}
    for t, label in zip(tasks, labels, strict=True):
        if t.position is None:
            continue
        if t.position in first:
            row, col = divmod(t.position - 1, layout.cols)
            raise ctx.fail(label, f"robot {t.robot} would stand on cell {t.position} (row "
                                  f"{row + 1}, column {col + 1}), where {first[t.position]} stands")
        first[t.position] = f"robot {t.robot} ({label})"


def scenario_from_dict(
    data: Any, *, source: str = "<scenario>", base: Path | None = None
) -> Scenario:
    """Validate ``data`` and build a :class:`Scenario`.

    The document is checked against the schema (:func:`fleet.config.schema.validate_document`),
    then against its layout: cells that exist and are aisles, robots on distinct cells, events
    on aisle cells and robots that exist.

    Parameters
    ----------
    data
        The parsed document.
    source
        File name for messages.
    base
        Folder that relative file names (MovingAI maps and scenarios) are resolved against.

    Examples
    --------
    >>> sc = scenario_from_dict({"layout": {"map": "...\\n.#.\\n..."},
    ...                          "tasks": [{"robot": 1, "start": 2, "item": 5, "goal": 8}]})
    >>> [t.item for t in sc.tasks()]
    [5]
    """
    doc = validate_document(data, source)
    ctx = _Ctx(source)
    layout = _layout(ctx, doc.layout, base)
    if not layout.aisle_cells():
        raise ctx.fail("layout", "the map has no free (aisle) cell: no robot can move")
    form = "tasks" if doc.tasks is not None else "batches"
    raw: list[tuple[float, list[TaskDoc], ScenRef | None]] = (
        [(0.0, doc.tasks, None)] if doc.tasks is not None
        else [(b.at, b.tasks, b.movingai_scen) for b in doc.batches or []])
    batches: list[Batch] = []
    next_robot = 1
    for k, (at, docs, scen) in enumerate(raw):
        batch = _batch(ctx, at, docs, scen, "tasks" if form == "tasks" else f"batches[{k}]",
                       layout, base, next_robot)
        batches.append(batch)
        next_robot = max([next_robot - 1] + [t.robot for t in batch.tasks]) + 1
    robots = sum(len(b.tasks) for b in batches)
    if robots > MAX_ROBOTS:
        raise ctx.fail(form, f"{robots:,} tasks; a scenario has at most {MAX_ROBOTS:,} robots")
    seen: dict[int, str] = {}
    for k, batch in enumerate(batches):
        for j, t in enumerate(batch.tasks):
            where = f"batches[{k}].tasks[{j}]" if form == "batches" else f"tasks[{j}]"
            if t.robot in seen:
                raise ctx.fail(f"{where}.robot", f"duplicate robot id {t.robot} (also {seen[t.robot]})")
            seen[t.robot] = where
            try:
                validate_task(layout, t)
            except FleetError as exc:
                raise ctx.fail(where, str(exc)) from exc
    events = tuple(TimedEvent(e.at, e.kind, e.target, e.detect) for e in doc.events)
    for k, ev in enumerate(events):
        if ev.kind in ("box", "clear") and not layout.is_aisle(ev.target):
            raise ctx.fail(f"events[{k}].{ev.kind}", f"cell {ev.target} is not an aisle cell")
        if ev.kind == "failure" and ev.target not in seen:
            raise ctx.fail(f"events[{k}].failure", f"robot {ev.target} does not exist")
    dyn = Dynamics(doc.dynamics.gain, doc.dynamics.stop_distance)
    name = doc.name if doc.name is not None else Path(source).stem[:MAX_NAME]
    return Scenario(name, layout, tuple(batches), events, dyn, doc.description, doc.world)
