"""The command/report loop between the supervisor and the point-mass robots (paper 3.2).

The supervisor commands a robot to move (an enabled event); the robot drives to the waypoint
(the next cell's centre) under ``u = F (x* - x)`` and reports when ``|x - x*| < d``; only then does
the supervisor take the transition. Times come from the exact stop time of the dynamics, so the
schedule is computed event by event, with no time stepping. Two policies:

``rounds`` (the paper)
    The robots of a round are commanded together and start together, as in the paper; the next
    round starts when all have reported. A robot that follows another into the cell it is
    leaving in the same round starts with its leader (no earlier) when that is safe under the
    dynamics (:func:`can_follow`: it closes in no faster than the leader moves away), else on the
    leader's report, which keeps every pair at least ``1 - 2d`` apart whatever the speeds.
``dependency``
    A robot is commanded its next move as soon as its previous move has reported and the robot
    that the plan sends through the target cell before it has reported leaving that cell, or has
    started leaving it if the robot may follow it as in a round (:func:`can_follow`). This
    keeps each cell's order of occupants exactly as in the plan, so slow or delayed robots cannot
    collide or deadlock (every dependency points to an earlier plan event), while robots that are
    not held up run ahead.

An execution can be interrupted for reconfiguration: no command is issued at or after the
interruption time, and moves already commanded finish (their reports arrive), as paper 3.3 asks.
The interruption is a fixed time and/or the first report that meets a condition (for example a
robot arriving next to a fallen box, which detects it).

Waypoints: a grid cell's centre ``(col - 1, row - 1)`` (cell pitch 1, y downwards). Entry and exit
(design decision, DESIGN.md is silent for maps without a start and a goal row): a start cell in the
top row is entered from the waiting area one cell above it, off the grid, and a goal cell in the
bottom row is left to delivery one cell below it, as in the paper. Any other start or goal cell
(MovingAI maps, where robots start and leave anywhere) has a *lift*: the robot rises into the cell,
or sinks out of it, without crossing a neighbouring cell, in the time of a one-cell move. During
that move it stands at the cell's centre and holds the cell, so the supervisor's cell reservation
(the entry and delivery events need the cell free, and a follower waits for the report) is the
whole of its physical path, and the trajectory checker sees it there.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from fleet.errors import ScenarioError
from fleet.models.automaton import RobotModel
from fleet.models.layout import Layout
from fleet.physical.dynamics import SAFE_SEPARATION, PointMass, integrate, stop_time
from fleet.supervision.supervisor import Supervisor
from fleet.types import Cell, Event, RobotId

__all__ = [
    "POLICIES", "Move", "Execution", "can_follow", "has_lift", "waypoint", "schedule", "execute",
    "move_position", "apply_moves",
]

POLICIES = ("rounds", "dependency")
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

    @property
    def duration(self) -> float:
        return self.report - self.start


@dataclass
class Execution:
    """What an execution did: the moves commanded (plan order), the state reached, the log."""

    moves: list[Move]
    state: list[int]
    """Local state of every robot (supervisor order) once all commanded moves have reported."""
    positions: dict[RobotId, Point]
    """Where each robot stopped (waiting robots: their waiting point)."""
    end_time: float
    interrupted_at: float = math.inf
    complete: bool = False
    """True if the whole plan was executed (all robots delivered)."""
    trigger: Move | None = None
    log: list[tuple[float, RobotId, str, Event, Cell, Cell]] = field(default_factory=list)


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


def move_position(pm: PointMass, mv: Move, t: float) -> Point:
    """Position of the robot of ``mv`` at time ``t`` within the move (closed form)."""
    tau = min(max(t - mv.start, 0.0), mv.duration) * mv.speed
    f = np.exp(-pm.F * tau)
    return (
        mv.x1[0] + f[0] * (mv.x0[0] - mv.x1[0]),
        mv.x1[1] + f[1] * (mv.x0[1] - mv.x1[1]),
    )


class _Timing:
    """Durations and stop positions of moves (closed form, or integrated under saturation)."""

    def __init__(self, pm: PointMass) -> None:
        self.pm = pm
        self._cache: dict[tuple[float, float, float], tuple[float, Point]] = {}

    def __call__(self, x0: Point, x1: Point, speed: float) -> tuple[float, Point]:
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
            self._cache[key] = hit
        dur, rel = hit
        return dur, (x1[0] + rel[0], x1[1] + rel[1])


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


def _schedule(
    sup: Supervisor,
    layout: Layout,
    timing: _Timing,
    policy: str,
    t0: float,
    positions: Mapping[RobotId, Point],
    speed: Mapping[RobotId, float],
    delay: Callable[[RobotId, int], float],
    busy: Mapping[RobotId, float],
    vacate: Mapping[Cell, float],
    previous: Mapping[RobotId, Sequence[Move]],
) -> list[Move]:
    models = sup.models
    index = {m.robot: i for i, m in enumerate(models)}
    state = list(sup.initial)
    pos: dict[RobotId, Point] = {}
    for i, m in enumerate(models):
        c = m.cells[state[i]]
        pos[m.robot] = positions.get(m.robot, waypoint(layout, m, c))
    moves: list[Move] = []
    delivery = layout.delivery
    cols = layout.cols
    lifts: dict[tuple[RobotId, Cell], bool] = {}

    def point(m: RobotModel, c: Cell) -> Point:
        if 0 < c < delivery:
            return (float((c - 1) % cols), float((c - 1) // cols))
        return waypoint(layout, m, c)

    def lifted(m: RobotModel, src: Cell, dst: Cell) -> bool:
        """Does the move ``src -> dst`` of ``m``'s robot use a lift (into or out of the grid)?"""
        if src != 0 and dst != delivery:
            return False
        key = (m.robot, 0 if src == 0 else delivery)
        if key not in lifts:
            lifts[key] = has_lift(layout, m, key[1])
        return lifts[key]

    def target(i: int, e: Event) -> int:
        """Robot i's next local state by event e (the models are deterministic)."""
        for ee, t in models[i].succ[state[i]]:
            if ee == e:
                return t
        raise ScenarioError(f"event {e} is not defined for robot {e // 10} at its state")

    nth = dict.fromkeys(index, 0)

    def make(p: int, e: Event, command: float, hold: float, nxt: int,
             follows: bool = False) -> Move:
        r = e // 10
        i = index[r]
        m = models[i]
        src = m.cells[state[i]]
        dst = m.cells[nxt]
        k = float(speed.get(r, 1.0))
        start = max(command + delay(r, nth[r]), hold)
        nth[r] += 1
        x0 = pos[r]
        x1 = point(m, dst)
        if lifted(m, src, dst):
            dur, stop = timing((0.0, 0.0), (0.0, 1.0), k)[0], x1  # in the lift: a one-cell move
        else:
            dur, stop = timing(x0, x1, k)
        mv = Move(p, r, e, src, dst, command, start, start + dur, x0, x1, k, stop, nxt, follows)
        state[i] = nxt
        pos[r] = stop
        return mv

    if policy == "rounds":
        t = t0
        p = 0
        for n in sup.rounds:
            vacated: dict[Cell, Move] = {}  # cell -> the move of this round leaving it
            end = t
            for e in sup.plan[p : p + n]:
                i = index[e // 10]
                nxt = target(i, e)
                m, lead = models[i], vacated.get(models[i].cells[nxt])
                src = m.cells[state[i]]
                follows = lead is not None and not lifted(m, src, m.cells[nxt]) and not lifted(
                    models[index[lead.robot]], lead.src, lead.dst) and can_follow(
                    timing.pm, lead, e, float(speed.get(e // 10, 1.0)))
                hold = -math.inf if lead is None else lead.start if follows else lead.report
                mv = make(p, e, t, hold, nxt, follows)
                if 0 < mv.src < delivery:
                    vacated[mv.src] = mv
                end = max(end, mv.report)
                moves.append(mv)
                p += 1
            t = end
        return moves
    if policy != "dependency":
        raise ScenarioError(f"policy {policy!r} is not one of {', '.join(POLICIES)}")
    ready = {m.robot: max(t0, busy.get(m.robot, t0)) for m in models}
    exit_report: dict[Cell, float] = dict(vacate)
    exit_move: dict[Cell, Move] = {}  # cell -> the move of this schedule that left it last

    def when(m: RobotModel, e: Event, src: Cell, dst: Cell) -> tuple[float, bool]:
        """Earliest command of ``m``'s move ``src -> dst`` by its cell: the report of the move
        that left ``dst`` last, or that move's start if the robot may follow it
        (:func:`can_follow`); and whether it follows."""
        if not 0 < dst < delivery:
            return t0, False
        lead = exit_move.get(dst)
        if (lead is not None and lead.report == exit_report.get(dst)
                and not lifted(m, src, dst)
                and not lifted(models[index[lead.robot]], lead.src, lead.dst)
                and can_follow(timing.pm, lead, e, float(speed.get(m.robot, 1.0)))):
            return lead.start, True
        return exit_report.get(dst, t0), False

    for p, e in enumerate(sup.plan):
        r = e // 10
        i = index[r]
        m = models[i]
        src = m.cells[state[i]]
        olds = previous.get(r)
        k = nth[r]
        if olds is not None and k < len(olds) and olds[k].event == e and olds[k].src == src:
            # The same move in the plan this one replaces: if what it waits for (its robot's
            # last report, the previous occupant's exit of its cell) and where it starts are
            # unchanged, so is its timing (delays are drawn per robot and move number).
            old = olds[k]
            dst = old.dst
            by_cell, follows = when(m, e, src, dst)
            command = max(ready[r], by_cell)
            if (command == old.command and pos[r] == old.x0 and old.follows == follows
                    and old.start == command + delay(r, k)):
                nth[r] = k + 1
                state[i] = old.after
                pos[r] = old.stop if old.stop is not None else old.x1
                ready[r] = old.report
                if 0 < src < delivery:
                    exit_report[src] = old.report
                    exit_move[src] = old
                moves.append(old)
                continue
        nxt = target(i, e)
        dst = m.cells[nxt]
        by_cell, follows = when(m, e, src, dst)
        mv = make(p, e, max(ready[r], by_cell), -math.inf, nxt, follows)
        ready[r] = mv.report
        if 0 < src < delivery:
            exit_report[src] = mv.report
            exit_move[src] = mv
        moves.append(mv)
    return moves


def schedule(
    sup: Supervisor,
    layout: Layout,
    dynamics: PointMass,
    *,
    policy: str = "rounds",
    t0: float = 0.0,
    positions: Mapping[RobotId, Point] | None = None,
    speed: Mapping[RobotId, float] | None = None,
    delay: Callable[[RobotId, int], float] | None = None,
    busy: Mapping[RobotId, float] | None = None,
    vacate: Mapping[Cell, float] | None = None,
    previous: Mapping[RobotId, Sequence[Move]] | None = None,
) -> list[Move]:
    """Every move of ``sup``'s whole plan with its times, from ``t0`` (plan order).

    ``delay(robot, n)`` is the delay before the robot's ``n``-th move of this plan starts.
    ``previous`` (dependency policy) maps a robot to its moves not yet commanded in the plan
    this one replaces: a move found there, with the same dependencies and start, is reused as
    it is (its ``position`` is then the one in that plan), so an incremental replan costs
    little more than a pass over the plan.

    ``busy`` and ``vacate`` (dependency policy) describe moves still under way at ``t0``, from a
    plan cut before they reported: a robot's next command waits for its report (``busy``), and
    a robot entering a cell that such a move leaves waits for that report (``vacate``).

    Computed once per plan and shared: :func:`execute` cuts it, a world reads its delivery
    times off it. Cutting needs no second pass: a move not commanded before the cut delays every
    move that depends on it (the robot's next move, the next occupant of a cell it leaves) past
    the cut too, so the moves commanded before a cut are exactly those of the whole schedule.
    """
    if policy not in POLICIES:
        raise ScenarioError(f"policy {policy!r} is not one of {', '.join(POLICIES)}")

    def no_delay(r: RobotId, p: int) -> float:
        return 0.0

    if policy == "rounds" and (busy or vacate):
        raise ScenarioError("the rounds policy starts from settled robots (no busy or vacate)")
    return _schedule(sup, layout, _Timing(dynamics), policy, t0, dict(positions or {}),
                     dict(speed or {}), delay or no_delay, busy or {}, vacate or {},
                     previous or {})


def execute(
    sup: Supervisor,
    layout: Layout,
    dynamics: PointMass,
    *,
    policy: str = "rounds",
    t0: float = 0.0,
    until: float = math.inf,
    detect: Callable[[Move], float | None] | None = None,
    positions: Mapping[RobotId, Point] | None = None,
    speed: Mapping[RobotId, float] | None = None,
    delay: Callable[[RobotId, int], float] | None = None,
    planned: Sequence[Move] | None = None,
) -> Execution:
    """Execute ``sup``'s plan from time ``t0`` on the physical level.

    Parameters
    ----------
    policy
        ``"rounds"`` or ``"dependency"`` (module docstring).
    until
        Issue no command at or after this time (a change is due then).
    detect
        ``detect(move)`` returns the time at which that move reveals a change (its report, when a
        robot arrives next to a fallen box; its command, when it would enter the box) or
        ``None``; execution is interrupted at the earliest such time. Moves already commanded
        still finish.
    positions
        Where the robots stand now (default: waypoints of their cells).
    speed, delay
        Per-robot speed factors (default 1) and a delay before each commanded move starts,
        ``delay(robot, plan_index)`` (default 0); draw them from a seeded generator.
    planned
        The plan's :func:`schedule` with these arguments, if it is already known.

    Returns
    -------
    Execution
        Moves, final state and positions, end time (last report), and the command/report log.
    """
    full = list(planned) if planned is not None else schedule(
        sup, layout, dynamics, policy=policy, t0=t0, positions=positions, speed=speed, delay=delay
    )
    cut = until
    trigger = None
    if detect is not None:
        for mv in full:
            if mv.command >= until:
                continue
            when = detect(mv)
            if when is not None and when < cut:
                cut, trigger = when, mv
    moves = [mv for mv in full if mv.command < cut]
    state = apply_moves(sup.models, sup.initial, moves)
    final = dict(positions or {})
    for i, m in enumerate(sup.models):
        final.setdefault(m.robot, waypoint(layout, m, m.cells[sup.initial[i]]))
    for mv in moves:
        final[mv.robot] = mv.stop if mv.stop is not None else mv.x1
    log: list[tuple[float, RobotId, str, Event, Cell, Cell]] = []
    for mv in moves:
        log.append((mv.command, mv.robot, "command", mv.event, mv.src, mv.dst))
        log.append((mv.report, mv.robot, "report", mv.event, mv.src, mv.dst))
    log.sort(key=lambda x: (x[0], 0 if x[2] == "report" else 1, x[1]))
    end = max((mv.report for mv in moves), default=t0)
    complete = len(moves) == len(sup.plan)
    return Execution(moves, state, final, max(end, t0), cut, complete, trigger, log)


def apply_moves(models: Sequence[RobotModel], initial: Sequence[int], moves: Sequence[Move]) -> list[int]:
    """Local states after ``moves`` (plan order) from ``initial``."""
    index = {m.robot: i for i, m in enumerate(models)}
    state = list(initial)
    for mv in moves:
        i = index[mv.robot]
        state[i] = dict(models[i].succ[state[i]])[mv.event]
    return state
