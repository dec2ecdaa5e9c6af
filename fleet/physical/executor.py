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

from fleet.errors import ScenarioError
from fleet.models.automaton import RobotModel
from fleet.models.layout import Layout
from fleet.physical.dependency import dependency_schedule
from fleet.physical.dynamics import PointMass
from fleet.physical.moves import (
    Move,
    Point,
    Timing,
    Waypoints,
    can_follow,
    has_lift,
    move_position,
    waypoint,
)
from fleet.supervision.supervisor import Supervisor
from fleet.types import Cell, Event, RobotId

__all__ = [
    "POLICIES", "Move", "Execution", "can_follow", "has_lift", "waypoint", "schedule", "execute",
    "move_position", "apply_moves",
]

POLICIES = ("rounds", "dependency")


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


def _rounds_schedule(
    sup: Supervisor,
    layout: Layout,
    timing: Timing,
    t0: float,
    positions: Mapping[RobotId, Point],
    speed: Mapping[RobotId, float],
    delay: Callable[[RobotId, int], float] | None,
) -> list[Move]:
    """The rounds policy's schedule (module docstring)."""
    models = sup.models
    index = {m.robot: i for i, m in enumerate(models)}
    state = list(sup.initial)
    pos: dict[RobotId, Point] = {}
    for i, m in enumerate(models):
        c = m.cells[state[i]]
        pos[m.robot] = positions.get(m.robot, waypoint(layout, m, c))
    moves: list[Move] = []
    delivery = layout.delivery
    ways = Waypoints(layout)
    point, lifted = ways.point, ways.lifted

    def target(i: int, e: Event) -> int:
        """Robot i's next local state by event e (the models are deterministic)."""
        t = models[i].after_or_none(state[i], e)
        if t is not None:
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
        start = max(command + (0.0 if delay is None else delay(r, nth[r])), hold)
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
    vacate: Mapping[Cell, Move] | None = None,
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
    a robot entering a cell that such a move leaves (``vacate``: cell -> that move) waits for
    it as for a move of the plan: for its report, or for its start if it may follow it (so a
    cut changes no timing).

    Computed once per plan and shared: :func:`execute` cuts it, a world reads its delivery
    times off it. Cutting needs no second pass: a move not commanded before the cut delays every
    move that depends on it (the robot's next move, the next occupant of a cell it leaves) past
    the cut too, so the moves commanded before a cut are exactly those of the whole schedule.
    """
    if policy not in POLICIES:
        raise ScenarioError(f"policy {policy!r} is not one of {', '.join(POLICIES)}")

    if policy == "rounds" and (busy or vacate):
        raise ScenarioError("the rounds policy starts from settled robots (no busy or vacate)")
    if policy == "rounds":
        return _rounds_schedule(sup, layout, Timing.of(dynamics), t0, dict(positions or {}),
                                dict(speed or {}), delay)
    return dependency_schedule(sup, layout, Timing.of(dynamics), t0, dict(positions or {}),
                               dict(speed or {}), delay, busy or {}, vacate or {},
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
        state[i] = models[i].after(state[i], mv.event)
    return state
