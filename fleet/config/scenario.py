"""Scenarios as plain data: a layout, batches of tasks and timed events.

:func:`scenario_from_dict` validates a dictionary (as read from YAML by :mod:`fleet.config.io`) and
raises a one-line :class:`ScenarioError` naming the source, the field and the value. The core
never reads files itself except MovingAI maps named by the scenario, resolved relative to it.

Schema (all keys besides ``layout`` optional)::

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

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fleet.config.inputs import MAX_ROBOTS, MAX_TIME, shorten
from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.errors import FleetError, ScenarioError
from fleet.models.automaton import validate_task
from fleet.models.layout import ACCESS_RULES, AISLE, SHELF, WALL, Layout, parse_ascii
from fleet.types import Task

__all__ = ["GAIN_RANGE", "Batch", "TimedEvent", "Dynamics", "Scenario", "scenario_from_dict"]

_TOP_KEYS = {"name", "description", "layout", "tasks", "batches", "events", "dynamics", "world"}
_LAYOUT_KEYS = {"map", "movingai", "shelves", "start_cells", "goal_cells", "access"}
SIDES = ("left", "right", "top", "bottom")
"""Names of a layout side for ``start_cells`` / ``goal_cells``: the aisle cells of the outermost
column or row on that side that has any (workstations along the map's edge)."""
_TASK_KEYS = {"robot", "start", "item", "goal", "position", "carrying"}
_EVENT_KINDS = ("box", "clear", "failure")
_EVENT_KEYS = {"at", "box", "clear", "failure", "detect"}
_DETECT = ("robot", "immediate")
_MAX_NAME = 100
_MAX_DESCRIPTION = 10_000
_MAX_INT = 10**9
"""No robot id, cell or count of a scenario is larger."""
_MAX_EVENTS = 100_000
GAIN_RANGE = (0.01, 100.0)
"""Allowed diagonal entries of ``dynamics.gain`` (smaller ones make moves take ages to integrate)."""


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

    def mapping(self, value: Any, where: str, allowed: set[str]) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(where, f"expected a mapping, got {type(value).__name__} {shorten(value)}")
        unknown = sorted(set(map(str, value)) - allowed)
        if unknown:
            raise self.fail(
                where, f"unknown key {shorten(unknown[0])} (allowed: {', '.join(sorted(allowed))})"
            )
        return value

    def integer(self, value: Any, where: str, *, minimum: int | None = None,
                maximum: int = _MAX_INT) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"expected an integer, got {shorten(value)}")
        if minimum is not None and value < minimum:
            raise self.fail(where, f"must be >= {minimum}, got {value}")
        if value > maximum:
            raise self.fail(where, f"must be <= {maximum:,}, got {shorten(value)}")
        return value

    def number(self, value: Any, where: str, low: float, high: float) -> float:
        """A finite number in ``[low, high]`` (NaN and infinities are never in range)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(where, f"expected a number, got {shorten(value)}")
        if not (math.isfinite(value) and low <= value <= high):
            raise self.fail(where, f"must be a finite number from {low:g} to {high:g}, "
                                   f"got {shorten(value)}")
        return float(value)

    def text(self, value: Any, where: str, longest: int) -> str:
        # Numbers are fine as names (``name: 2024``); anything else is never str()-ed, since a
        # list can be huge once its aliases are written out.
        if isinstance(value, bool) or not isinstance(value, str | int | float):
            raise self.fail(where, f"expected text, got {type(value).__name__} {shorten(value)}")
        text = str(value)
        if len(text) > longest:
            raise self.fail(where, f"at most {longest} characters, got {len(text)}: {shorten(text)}")
        return text

    def seq(self, value: Any, where: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(where, f"expected a list, got {type(value).__name__} {shorten(value)}")
        return value


def _layout(ctx: _Ctx, raw: Any, base: Path | None) -> Layout:
    d = ctx.mapping(raw, "layout", _LAYOUT_KEYS)
    access = d.get("access")
    if access is not None and access not in ACCESS_RULES:
        raise ctx.fail("layout.access", f"{shorten(access)} is not one of {', '.join(ACCESS_RULES)}")
    starts = d.get("start_cells")
    goals = d.get("goal_cells")
    shelves = d.get("shelves", False)
    if not isinstance(shelves, bool):
        raise ctx.fail("layout.shelves", f"expected true or false, got {shorten(shelves)}")
    if shelves and "movingai" not in d:
        raise ctx.fail("layout.shelves", "applies to MovingAI maps only ('#' marks ASCII shelves)")
    if shelves and access == "above-below":
        raise ctx.fail("layout.access", "shelves of a MovingAI map are picked from an adjacent "
                                        "aisle: access must be adjacent")
    sides = {}
    for key, cells in (("start_cells", starts), ("goal_cells", goals)):
        if isinstance(cells, str):
            if cells not in SIDES:
                raise ctx.fail(f"layout.{key}", f"{shorten(cells)} is not a list of cells or one of "
                                                f"{', '.join(SIDES)}")
            sides[key] = cells
        elif cells is not None:
            for k, c in enumerate(ctx.seq(cells, f"layout.{key}")):
                ctx.integer(c, f"layout.{key}[{k}]", minimum=1)
    if ("map" in d) == ("movingai" in d):
        raise ctx.fail("layout", "give exactly one of 'map' (ASCII) or 'movingai' (a .map file)")
    try:
        if "map" in d:
            text = d["map"]
            if not isinstance(text, str):
                raise ctx.fail("layout.map", f"expected a multi-line string, got {shorten(text)}")
            return parse_ascii(
                text,
                start_cells=starts,
                goal_cells=goals,
                access=access or "above-below",
                name=ctx.source,
            )
        path = _resolve(ctx, d["movingai"], "layout.movingai", base)
        lay = read_map(path)
        if starts is None and goals is None and access is None and not shelves:
            return lay
        kinds = _shelves(lay) if shelves else lay.kinds
        if "start_cells" in sides:
            starts = _side(lay, kinds, sides["start_cells"])
        if "goal_cells" in sides:
            goals = _side(lay, kinds, sides["goal_cells"])
        return Layout(
            lay.rows,
            lay.cols,
            kinds,
            frozenset(starts) if starts is not None else None,
            frozenset(goals) if goals is not None else None,
            access=access or lay.access,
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


def _resolve(ctx: _Ctx, value: Any, where: str, base: Path | None) -> Path:
    if not isinstance(value, str):
        raise ctx.fail(where, f"expected a file path, got {shorten(value)}")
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


def _task(ctx: _Ctx, raw: Any, where: str) -> Task:
    d = ctx.mapping(raw, where, _TASK_KEYS)
    for key in ("robot", "start", "goal"):
        if key not in d:
            raise ctx.fail(where, f"missing key {shorten(key)}")
    item = d.get("item")
    pos = d.get("position")
    carrying = d.get("carrying", False)
    if not isinstance(carrying, bool):
        raise ctx.fail(f"{where}.carrying", f"expected true or false, got {shorten(carrying)}")
    return Task(
        robot=ctx.integer(d["robot"], f"{where}.robot", minimum=1),
        start=ctx.integer(d["start"], f"{where}.start"),
        goal=ctx.integer(d["goal"], f"{where}.goal"),
        item=None if item is None else ctx.integer(item, f"{where}.item"),
        position=None if pos is None else ctx.integer(pos, f"{where}.position"),
        carrying=carrying,
    )


def _batch(
    ctx: _Ctx, raw: Any, where: str, layout: Layout, base: Path | None, next_robot: int
) -> Batch:
    d = ctx.mapping(raw, where, {"at", "tasks", "movingai_scen"})
    at = ctx.number(d.get("at", 0.0), f"{where}.at", 0.0, MAX_TIME)
    tasks: list[Task] = []
    labels: list[str] = []
    # the top-level ``tasks:`` form is one batch: its tasks are named tasks[k]
    named = "tasks" if where == "tasks" else f"{where}.tasks"
    for k, t in enumerate(ctx.seq(d.get("tasks", []), named)):
        label = f"{named}[{k}]"
        tasks.append(_task(ctx, t, label))
        labels.append(f"{label}.position")
    if "movingai_scen" in d:
        s = ctx.mapping(d["movingai_scen"], f"{where}.movingai_scen", {"file", "count", "on_grid"})
        path = _resolve(ctx, s.get("file"), f"{where}.movingai_scen.file", base)
        count = ctx.integer(s.get("count"), f"{where}.movingai_scen.count", minimum=1)
        on_grid = s.get("on_grid", False)
        if not isinstance(on_grid, bool):
            raise ctx.fail(f"{where}.movingai_scen.on_grid", f"expected true or false, got {shorten(on_grid)}")
        try:
            scen = scen_tasks(layout, read_scen(path, (layout.cols, layout.rows)), count, on_grid=on_grid,
                              first_robot=next_robot + len(tasks))
        except ScenarioError as exc:
            raise ctx.fail(f"{where}.movingai_scen", str(exc)) from exc
        tasks += scen
        labels += [f"{where}.movingai_scen agent {k + 1} start" for k in range(len(scen))]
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


def _event(ctx: _Ctx, raw: Any, where: str) -> TimedEvent:
    d = ctx.mapping(raw, where, _EVENT_KEYS)
    kinds = [k for k in _EVENT_KINDS if k in d]
    if len(kinds) != 1:
        raise ctx.fail(where, f"give exactly one of {', '.join(_EVENT_KINDS)}")
    kind = kinds[0]
    detect = d.get("detect", "robot")
    if detect not in _DETECT:
        raise ctx.fail(f"{where}.detect", f"{shorten(detect)} is not one of {', '.join(_DETECT)}")
    return TimedEvent(
        at=ctx.number(d.get("at"), f"{where}.at", 0.0, MAX_TIME),
        kind=kind,
        target=ctx.integer(d[kind], f"{where}.{kind}", minimum=1),
        detect=detect,
    )


def scenario_from_dict(
    data: Any, *, source: str = "<scenario>", base: Path | None = None
) -> Scenario:
    """Validate ``data`` and build a :class:`Scenario`.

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
    ctx = _Ctx(source)
    d = ctx.mapping(data, "top level", _TOP_KEYS)
    if "layout" not in d:
        raise ctx.fail("top level", "missing key 'layout'")
    layout = _layout(ctx, d["layout"], base)
    if not layout.aisle_cells():
        raise ctx.fail("layout", "the map has no free (aisle) cell: no robot can move")
    batches: list[Batch] = []
    if "tasks" in d and "batches" in d:
        raise ctx.fail("top level", "give 'tasks' or 'batches', not both")
    raw_batches = (
        [{"at": 0.0, "tasks": d["tasks"]}] if "tasks" in d else ctx.seq(d.get("batches", []), "batches")
    )
    next_robot = 1
    for k, b in enumerate(raw_batches):
        where = "tasks" if "tasks" in d else f"batches[{k}]"
        batch = _batch(ctx, b, where, layout, base, next_robot)
        batches.append(batch)
        next_robot = max([next_robot - 1] + [t.robot for t in batch.tasks]) + 1
    robots = sum(len(b.tasks) for b in batches)
    if robots > MAX_ROBOTS:
        raise ctx.fail("tasks" if "tasks" in d else "batches",
                       f"{robots:,} tasks; a scenario has at most {MAX_ROBOTS:,} robots")
    seen: dict[int, str] = {}
    for k, batch in enumerate(batches):
        for j, t in enumerate(batch.tasks):
            where = f"batches[{k}].tasks[{j}]" if "batches" in d else f"tasks[{j}]"
            if t.robot in seen:
                raise ctx.fail(f"{where}.robot", f"duplicate robot id {t.robot} (also {seen[t.robot]})")
            seen[t.robot] = where
            try:
                validate_task(layout, t)
            except FleetError as exc:
                raise ctx.fail(where, str(exc)) from exc
    raw_events = ctx.seq(d.get("events", []), "events")
    if len(raw_events) > _MAX_EVENTS:
        raise ctx.fail("events", f"{len(raw_events):,} events; at most {_MAX_EVENTS:,}")
    events = tuple(_event(ctx, e, f"events[{k}]") for k, e in enumerate(raw_events))
    for k, ev in enumerate(events):
        if ev.kind in ("box", "clear") and not layout.is_aisle(ev.target):
            raise ctx.fail(f"events[{k}].{ev.kind}", f"cell {ev.target} is not an aisle cell")
        if ev.kind == "failure" and ev.target not in seen:
            raise ctx.fail(f"events[{k}].failure", f"robot {ev.target} does not exist")
    dyn = Dynamics()
    if "dynamics" in d:
        dd = ctx.mapping(d["dynamics"], "dynamics", {"gain", "stop_distance"})
        gain = dd.get("gain", [1.0, 1.0])
        g = ctx.seq(gain, "dynamics.gain")
        if len(g) != 2:
            raise ctx.fail("dynamics.gain", f"expected two diagonal entries, got {shorten(gain)}")
        gx = ctx.number(g[0], "dynamics.gain[0]", *GAIN_RANGE)
        gy = ctx.number(g[1], "dynamics.gain[1]", *GAIN_RANGE)
        sd = ctx.number(dd.get("stop_distance", 0.1), "dynamics.stop_distance", 0.0, 0.5)
        if not 0 < sd < 0.5:
            raise ctx.fail("dynamics.stop_distance", f"must be in (0, 0.5), got {sd}")
        dyn = Dynamics((gx, gy), sd)
    name = ctx.text(d.get("name", Path(source).stem), "name", _MAX_NAME)
    desc = ctx.text(d.get("description", ""), "description", _MAX_DESCRIPTION)
    world = d.get("world")
    if world is not None and not isinstance(world, Mapping):
        raise ctx.fail("world", f"expected a mapping, got {shorten(world)}")
    return Scenario(name, layout, tuple(batches), events, dyn, desc, world)
