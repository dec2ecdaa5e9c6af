"""A commanded move and its timing under the point-mass dynamics (paper 3.2).

Shared by the two schedules (:mod:`fleet.physical.executor`: the rounds policy and execution;
:mod:`fleet.physical.dependency`: the dependency policy): the :class:`Move` record, the waypoints
of cells (entry and exit by lift, see :mod:`fleet.physical.executor`), the exact duration of a
move, and when a robot may start with the robot it follows (:func:`can_follow`).
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import numpy as np

from fleet.models.automaton import RobotModel
from fleet.models.layout import Layout
from fleet.physical.dynamics import SAFE_SEPARATION, PointMass, integrate, stop_time
from fleet.types import Cell, Event, RobotId

__all__ = [
    "Move", "Point", "Timing", "Waypoints", "can_follow", "has_lift", "move_position", "waypoint",
]

Point = tuple[float, float]


class Move(NamedTuple):
    """One commanded move and its timing (a named tuple: a 1,000-robot plan has 10^5)."""

    position: int
    """Position of the event in the plan it was scheduled for (see :func:`schedule`)."""
    robot: RobotId
    event: Event
    src: Cell
    dst: Cell
    command: float
    start: float
    report: float
    x0: Point
    x1: Point
    speed: float
    stop: Point | None = None
    """Where the robot stopped (within the stop distance of ``x1``); ``None``: at ``x1``."""
    after: int = -1
    """The robot's local state (in its plan's model) once the move has reported."""
    follows: bool = False
    """Started with the move of the robot leaving its target cell (in the same round, under the
    rounds policy), not on that move's report (see :func:`can_follow`)."""
    lead_robot: RobotId = -1
    """Dependency policy: the robot whose move out of the target cell this move waited for
    (-1: none in its schedule); with :attr:`lead_report`, that move's identity (a robot's
    moves have distinct report times), so that a later schedule can tell that it still waits
    for the same move."""
    lead_report: float = 0.0

    @property
    def duration(self) -> float:
        return self.report - self.start


def has_lift(layout: Layout, model: RobotModel, cell: Cell) -> bool:
    """True if this robot enters (``cell`` 0) or leaves (``cell`` delivery) the grid by a lift:
    its start cell is not in the top row, or its goal cell not in the bottom row."""
    if cell == 0:
        return layout.above(model.task.start) != 0
    return cell == layout.delivery and layout.below(model.task.goal) != 0


def waypoint(layout: Layout, model: RobotModel, cell: Cell) -> Point:
    """Waypoint of ``cell`` for this robot (its waiting and delivery points are its own)."""
    if cell == 0:
        x, y = layout.centre(model.task.start)
        return (x, y) if has_lift(layout, model, 0) else (x, y - 1.0)
    if cell == layout.delivery:
        x, y = layout.centre(model.task.goal)
        return (x, y) if has_lift(layout, model, cell) else (x, y + 1.0)
    return layout.centre(cell)


class Waypoints:
    """Waypoints of cells and lifts of moves on one layout, for a schedule's inner loop."""

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self.delivery, self.cols = layout.delivery, layout.cols
        self._lifts: dict[tuple[RobotId, Cell], bool] = {}

    def point(self, m: RobotModel, c: Cell) -> Point:
        """:func:`waypoint` of cell ``c`` for ``m``'s robot."""
        if 0 < c < self.delivery:
            return (float((c - 1) % self.cols), float((c - 1) // self.cols))
        return waypoint(self.layout, m, c)

    def lifted(self, m: RobotModel, a: Cell, b: Cell) -> bool:
        """Does the move ``a -> b`` of ``m``'s robot use a lift (into or out of the grid)?"""
        if a != 0 and b != self.delivery:
            return False
        key = (m.robot, 0 if a == 0 else self.delivery)
        hit = self._lifts.get(key)
        if hit is None:
            hit = self._lifts[key] = has_lift(self.layout, m, key[1])
        return hit


def move_position(pm: PointMass, mv: Move, t: float) -> Point:
    """Position of the robot of ``mv`` at time ``t`` within the move (closed form)."""
    tau = min(max(t - mv.start, 0.0), mv.duration) * mv.speed
    f = np.exp(-pm.F * tau)
    return (
        mv.x1[0] + f[0] * (mv.x0[0] - mv.x1[0]),
        mv.x1[1] + f[1] * (mv.x0[1] - mv.x1[1]),
    )


class Timing:
    """Durations and stop positions of moves (closed form, or integrated under saturation).

    One instance per dynamics serves every schedule of a run (:meth:`of`): its caches keep at
    most :attr:`CACHE_LIMIT` entries each (emptied when full: a long run meets ever new
    starting points of robots caught mid-move at a cut; otherwise the keys are each robot's
    speed factor times a few offsets)."""

    CACHE_LIMIT = 50_000

    def __init__(self, pm: PointMass) -> None:
        self.pm = pm
        self._cache: dict[tuple[float, float, float], tuple[float, Point]] = {}
        self._exact: dict[tuple[Point, Point, float], tuple[float, Point]] = {}

    @staticmethod
    @functools.lru_cache(maxsize=16)
    def of(pm: PointMass) -> Timing:
        """The shared instance for ``pm`` (dynamics are frozen, so equal ones share it)."""
        return Timing(pm)

    def __call__(self, x0: Point, x1: Point, speed: float) -> tuple[float, Point]:
        exact = self._exact.get((x0, x1, speed))
        if exact is not None:
            return exact
        e = (x0[0] - x1[0], x0[1] - x1[1])
        # Moves repeat a handful of offsets (a cell pitch, plus where the last move stopped):
        # the duration and the stop offset depend only on the offset and the speed.
        # Computed from the rounded offset, so that a timing never depends on which offset
        # first filled the cache (a reused schedule equals a fresh one to the last bit).
        key = (round(e[0], 12), round(e[1], 12), speed)
        hit = self._cache.get(key)
        if hit is None:
            ek = (key[0], key[1])
            if self.pm.u_max is None:
                t = stop_time(self.pm, np.array(ek))
                f = np.exp(-self.pm.F * t)
                hit = (t / speed, (float(f[0] * ek[0]), float(f[1] * ek[1])))
            else:
                _, traj, stops = integrate(
                    self.pm, np.array([ek]), np.zeros((1, 2)), dt=0.002, speed=np.array([speed])
                )
                end = traj[-1, 0]
                hit = (float(stops[0]), (float(end[0]), float(end[1])))
            self._keep(self._cache, key, hit)
        dur, rel = hit
        out = (dur, (x1[0] + rel[0], x1[1] + rel[1]))
        self._keep(self._exact, (x0, x1, speed), out)
        return out

    def _keep(self, cache: dict[Any, Any], key: Any, value: Any) -> None:
        """Remember ``value`` under ``key``, emptying ``cache`` first when it is full."""
        if len(cache) >= self.CACHE_LIMIT:
            cache.clear()
        cache[key] = value


_AXIS = {1: 1, 5: 1, 3: 0, 7: 0}
"""Event direction (N, S: y; E, W: x) -> the axis of the gain it moves along."""


def can_follow(pm: PointMass, lead: Move, event: Event, speed: float) -> bool:
    """May a robot moving by ``event`` (speed factor ``speed``) into the cell that ``lead`` leaves
    start with ``lead``, not on its report? (Neither may use a lift: a robot in a lift stands at
    its cell's centre for the whole move.)

    Both move one cell on the grid under ``x' = k F (x* - x)`` from within ``d`` (the stop
    distance) of their cells' centres. Started together, each is at ``x* + f(t) (x0 - x*)`` with
    ``f = exp(-k F_a t)`` along its axis ``a``. If the follower's rate ``k F_a`` is at most the
    leader's, its ``f`` stays at least the leader's, and their distance is at least 1 when they
    move along one line (``1 + f_follower - f_leader``) and at least ``1/sqrt(2)`` at a turn
    (``sqrt(f_follower^2 + (1 - f_leader)^2)``), less ``2d`` for where they started; a later start
    of the follower only adds to it. So it may follow when that bound is at least
    :data:`~fleet.physical.dynamics.SAFE_SEPARATION` and without an input bound (saturated motion is not
    this closed form). Entry from above the top row and exit below the bottom row are such
    one-cell moves too (southward).

    >>> pm = PointMass((1.0, 1.0), 0.1)
    >>> lead = Move(0, 1, 13, 2, 3, 0.0, 0.0, 2.3, (1.0, 0.0), (2.0, 0.0), 1.0)  # 2 -> 3, east
    >>> can_follow(pm, lead, 23, 1.0), can_follow(pm, lead, 23, 1.5)  # robot 2: 1 -> 2, east
    (True, False)
    """
    if pm.u_max is not None:
        return False
    a_f, a_l = _AXIS.get(event % 10), _AXIS.get(lead.event % 10)
    if a_f is None or a_l is None:
        return False
    if speed * pm.gain[a_f] > lead.speed * pm.gain[a_l]:
        return False
    bound = 1.0 if a_f == a_l else math.sqrt(0.5)
    return bound - 2 * pm.stop_distance >= SAFE_SEPARATION
