"""The controller of a running fleet: supervisor, execution and online reconfiguration (3.3).

The loop: compute a supervisor for the robots now in play (iSupCon from the current joint state),
execute it on the point-mass robots until the next change is due, cut the plan there (under the
rounds policy the moving robots finish their current move first; under the dependency policy the
moves under way carry on into the next plan), apply the change, rebuild the models of the robots from the cell each is in
and the part of its task it has not done, recompute, and resume. Changes:

- a *batch* of tasks: new robots in the waiting area;
- a *box* falling on an aisle cell: noticed at once (``detect: immediate``) or, as in the paper, by
  a robot that arrives next to it or is about to enter it (``detect: robot``); the cell becomes an
  obstacle. A box due on a cell that a robot holds falls when that robot has left it (a box on a
  robot is not modelled; which cell is held at a given time depends on the policy and the seed);
- a *clear*: the box is removed;
- a robot *failure*: the robot stops in its cell when its current move ends; the cell is an
  obstacle until the rescue (see below); a rescue robot leaves the waiting area, drives into
  that cell (picking the failed robot up) and carries it to delivery, together with its item if
  it had one; a failed robot that had not picked its item yet hands its order to a new robot
  from the waiting area once the rescuer has picked it up (before that its cell can cut the way
  to the item), so no order is lost; the order keeps its id, arrival and dispatch time and
  records the failed robot.

Every robot keeps its automaton from one plan to the next while the change blocks none of its
cells and a cleared cell adds none of its paths (:meth:`Controller.model_for`); robots keep their
planned moves where those stay legal, and only the others are planned around them
(:meth:`Controller._extend`). Every plan, fresh or the rest of an interrupted one, is replayed by
the independent verifier before it is executed (:meth:`Controller.plan_is_safe`).

When the recomputed shortest-path models admit no supervisor (the search names robots that would
have to pass each other head-on, for example after a box reroutes one of them), the robots of the
search's uncertified core are given detour models (paths up to 4, then :data:`MAX_SLACK` events
longer, never reversing) and iSupCon runs again; only when the widest models have no supervisor
are their tasks reported impossible. The paper keeps shortest paths only; without detours such a
box can strand robots for good. Robots on the grid that cannot get past each other at all on
automata that never reverse (head-on in a one-cell aisle) back off: PIBT
(:mod:`fleet.supervision.pibt`) plans the whole fleet once per recomputation, first when most
robots stand on the grid and the incremental replan gave up, and a last, longer space-time
search lets robots back off one way at a time (:mod:`fleet.supervision.yielding`). A search
that runs out of budget (also with :data:`EXTENDED_BUDGET` times the budget) is no verdict: no
task is reported impossible, the robots hold where they are with no plan, and the next change
plans them again.

Decisions where the paper is silent: recomputation takes no simulated time (its wall-clock time is
reported); a robot whose task becomes impossible (a box cutting the only way) is reported for that
task, drops it and leaves the grid by the nearest goal cell it can still reach, while the rest go
on; with no goal reachable it parks where it is, its cell becoming an obstacle (a robot still in
the waiting area simply does not set out); rescue and replacement robots get new robot numbers
after the largest in use; a rescuer starts and leaves at the start and goal cells nearest to the
failed robot on the grid (:func:`~fleet.supervision.rescue.rescue_ends`).

A failed robot's cell is an obstacle only until its rescuer docks: robots whose plans cross it
keep their automata and wait for the rescue (:meth:`Controller._extend`; the verifier checks that
nobody but the rescuer enters the cell before). Only when that cannot be planned does the cell
become an obstacle for good and the robots crossing it get new automata, as for a box.
"""


from __future__ import annotations

import contextlib
import math
import os
import random
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from fleet.config.scenario import Scenario, TimedEvent
from fleet.errors import (
    BudgetExceededError,
    FleetError,
    NoSupervisorError,
    ScenarioError,
    UnreachableError,
    VerificationError,
)
from fleet.models.automaton import (
    AT_ITEM,
    DELIVERED,
    REVERSE,
    TO_GOAL,
    GridPaths,
    RobotModel,
    build_detour_model,
    build_model,
    without_reversing,
)
from fleet.operations.detection import box_detector
from fleet.operations.records import OrderRecord, OrderStatus, Recomputation, RunResult
from fleet.physical.dependency import Reusable, Schedule
from fleet.physical.dynamics import PointMass
from fleet.physical.executor import Move, schedule
from fleet.physical.plan_run import PlanRun
from fleet.physical.trajectory import check_trajectories
from fleet.supervision.clearance import Budget
from fleet.supervision.isupcon import (
    isupcon,
    mostly_on_grid,
    pibt_supervisor,
    yielding_supervisor,
)
from fleet.supervision.replan import (
    WAY_WINDOW,
    clears_off_paths,
    in_the_way,
    reachable_cells,
    replay,
    same_task,
)
from fleet.supervision.reroute import continuation_model, turn_points
from fleet.supervision.rescue import rescue_ends, rescue_plan
from fleet.supervision.spacetime import StuckError, Timed, timed_events, yielding_plan
from fleet.supervision.supervisor import SearchStats, Supervisor
from fleet.supervision.verify import VerificationReport, verify_supervisor
from fleet.supervision.weave import weave
from fleet.supervision.yielding import Sidings
from fleet.types import Cell, RobotId, Task

__all__ = [
    "RobotStatus",
    "MAX_SLACK", "SLACK_STEP", "RECOMPUTE_STATES", "RECOMPUTE_SECONDS", "EXTENDED_BUDGET",
    "PORTFOLIO_EVENTS", "CUT_OFF_DETOURS", "DETOUR_CORE", "WEAVE_MAX", "WIDEN_STEPS",
    "PIBT_SECONDS", "YIELD_SECONDS",
    "Controller",
]

MAX_SLACK = 8
"""Largest detour (extra events) given to robots that shortest paths cannot get past."""
SLACK_STEP = 4
"""Detour allowance added per failed attempt: more freedom makes certification easier."""
RECOMPUTE_STATES = 200_000
RECOMPUTE_SECONDS = 1.0
"""Search budget of one online recomputation attempt (states and seconds)."""
EXTENDED_BUDGET = 20
"""An attempt that runs out of budget is no verdict: it is retried once with this many times the
budget (a first plan for 1,000 robots takes several seconds) before detours or giving up."""
CUT_OFF_DETOURS = 8
"""An incremental replan whose robots on the grid are cut off by the kept plans gives them
detour automata and tries again only if there are at most this many (a detour automaton of a
long trip on a large map takes up to half a second to build: 50 robots cut off by a failure
among 1,000 cost 20 s); beyond, the whole fleet is planned afresh."""
DETOUR_CORE = 32
"""A search out of budget escalates detours only for an uncertified core of at most this many
robots (building and searching detour models for hundreds of robots costs minutes and rarely
helps); beyond, the recomputation gives up without a verdict and the robots hold."""
PIBT_SECONDS = 10.0
"""Seconds of a PIBT search for the whole fleet (:mod:`fleet.supervision.pibt`), tried once per
recomputation: first when most robots stand on the grid, else after the first search fails
(1,000 robots on the large map take 2-4 s)."""
YIELD_SECONDS = 60.0
"""Seconds of the last space-time search, with robots backing off, once the searches before it
(with :data:`EXTENDED_BUDGET` and detours) ran out or found no supervisor for their automata:
before the robots hold with no plan or a task is declared impossible."""
WEAVE_MAX = 32
"""At most this many robots needing a new plan are woven into the running one, one by one
(each costs a pass over the plan), before the whole fleet is planned afresh."""
WIDEN_STEPS = 8
"""How many times an incremental replan whose robot on the grid is cut off by kept reservations
plans the kept robots in its way again, before the whole fleet is planned afresh."""
PORTFOLIO_EVENTS = 5_000
"""Online, iSupCon tries every entry rule (its ``entry="auto"``) only while the robots' remaining
trips add up to at most this many events; beyond, the longest-trip-first rule alone. In a 300 s
run of the large warehouse (200 robots, seed 0) the portfolio made the run 1.6 x slower and gave
the same deliveries and latencies."""


class RobotStatus(Enum):
    """Where a robot of the controller stands."""

    ACTIVE = "active"
    """In play: waiting to enter, or on its way."""
    DELIVERED = "delivered"
    FAILED = "failed"
    """Broken down in its cell (an obstacle until its rescuer docks)."""
    PARKED = "parked"
    """Gave up on the grid with no goal reachable: its cell is an obstacle."""
    WAITING_IMPOSSIBLE = "waiting-impossible"
    """Gave up before leaving the waiting area."""


_OFF = (RobotStatus.DELIVERED, RobotStatus.WAITING_IMPOSSIBLE)
_UNDER_WAY = (OrderStatus.OPEN, OrderStatus.CARRIED)


@dataclass
class _Robot:
    task: Task
    cell: Cell = 0
    phase: int = 0
    status: RobotStatus = RobotStatus.ACTIVE
    speed: float = 1.0
    order: int | None = None
    model: RobotModel | None = None
    """The automaton of the last plan, kept while it still describes the robot's task (see
    :meth:`Controller.model_for`); ``state`` is the robot's local state in it."""
    state: int = 0
    model_blocked: frozenset[Cell] = frozenset()
    model_slack: int = 0
    heading: int = 0
    """Direction (1, 3, 5, 7: N, E, S, W) of the robot's last move on the grid, 0 if none: a
    detour model from its cell does not reverse it."""
    free: float = 0.0
    """Report time of the robot's last commanded move."""


@dataclass
class Controller:
    sc: Scenario
    policy: str
    mode: str
    seed: int
    pm: PointMass
    robots: dict[RobotId, _Robot] = field(default_factory=dict)
    xy: dict[RobotId, tuple[float, float]] = field(default_factory=dict)
    boxes: set[Cell] = field(default_factory=set)
    failed_cells: dict[RobotId, Cell] = field(default_factory=dict)
    parked: set[RobotId] = field(default_factory=set)
    orders: dict[int, OrderRecord] = field(default_factory=dict)
    moves: list[Move] = field(default_factory=list)
    log: list[tuple[float, RobotId, str, int, Cell, Cell]] = field(default_factory=list)
    recomputations: list[Recomputation] = field(default_factory=list)
    removed: dict[RobotId, float] = field(default_factory=dict)
    box_log: list[dict[str, object]] = field(default_factory=list)
    failure_log: list[dict[str, object]] = field(default_factory=list)
    rescuer_of: dict[RobotId, RobotId] = field(default_factory=dict)  # rescuer -> failed robot
    rescue_order: dict[RobotId, int] = field(default_factory=dict)  # rescuer -> order it carries
    replacement_after: dict[RobotId, tuple[Task, int]] = field(default_factory=dict)
    """Rescuer -> the replacement task and the order it takes over once the rescuer has docked."""
    replan: bool = False
    slack: dict[RobotId, int] = field(default_factory=dict)  # detour allowance per robot
    rng: random.Random = field(default_factory=random.Random)
    speed_range: tuple[float, float] | None = None
    delay_mean: float = 0.0
    id_floor: int = 0
    """New robots get numbers above this (a world's fleet keeps 1..N for itself)."""
    sup: Supervisor | None = None
    now: float = 0.0
    """Time at which every commanded move has reported (the robots' state is settled)."""
    stage: int = 0
    pending_box: TimedEvent | None = None
    pending_falls: list[TimedEvent] = field(default_factory=list)
    initial_xy: dict[RobotId, tuple[float, float]] = field(default_factory=dict)
    initial_cells: dict[RobotId, Cell] = field(default_factory=dict)
    say: Callable[[str], None] = field(default=lambda msg: None)
    rejected_plans: list[dict[str, object]] = field(default_factory=list)
    vacate: dict[Cell, Move] = field(default_factory=dict)
    """Dependency policy: cells that moves still under way at :attr:`now` leave (a cut does not
    wait for them), with those moves; see :meth:`busy`."""
    _planned: tuple[tuple[Supervisor, float, int], list[Move]] | None = field(
        default=None, repr=False)
    _active: PlanRun | None = field(default=None, repr=False)
    _rest_timed: tuple[Supervisor, dict[RobotId, Timed], Mapping[RobotId, list[Move]]] | None = field(
        default=None, repr=False)
    """The last rest (:meth:`_cut`) with each robot's timed moves, read off its schedule."""
    _previous: tuple[Supervisor, Mapping[RobotId, list[Move]]] | None = field(
        default=None, repr=False)
    """A plan made by :meth:`_extend` and the kept robots' moves of the schedule it replaces."""
    _paths: dict[frozenset[Cell], GridPaths] = field(default_factory=dict, repr=False)
    _gave_up_on: tuple[frozenset[tuple[RobotId, int, Cell]], frozenset[Cell]] | None = field(
        default=None, repr=False)
    """The grid state (:meth:`_grid_state`) on which a search last gave up, if any."""
    commanded: dict[RobotId, int] = field(default_factory=dict)
    """Moves commanded so far per robot number (numbers the delays)."""

    # -- stepping ---------------------------------------------------------------------------
    def advance(self, until: float = math.inf) -> None:
        """Execute the current plan; issue no command at or after ``until``.

        Box falls and detections on the way are handled (and recomputed) here. On return either
        the plan is done (``self.sup is None``) or the moves due before ``until`` have been
        commanded and the plan runs on unchanged (:class:`~fleet.physical.plan_run.PlanRun`): looking at
        the fleet does not cut the plan; a change does (:meth:`_cut`).
        """
        while self.sup is not None:
            run = self._run()
            if run is None:
                return
            docking = {rc: self.robots[rc].task.item or 0 for rc in self.replacement_after
                       if rc in self.robots}
            detect = box_detector(run.sup, self.pending_box, self.pending_falls, docking)
            chunk, cut, trigger = run.take(until, detect)
            self.absorb(run, chunk)
            if run.complete:
                self.now = max(self.now, run.last_report())
                self.vacate.clear()
                self.sup = self._active = None
                return
            if trigger is None:
                if until == math.inf:  # pragma: no cover
                    raise RuntimeError("execution stopped with no change due")
                return
            self._cut(cut)
            t = self.now
            falling = [ev for ev in self.pending_falls
                       if trigger.src == ev.target and cut == trigger.report]
            if falling:
                ev = falling[0]
                self.pending_falls.remove(ev)
                self.stage += 1
                if self.robots_in(ev.target):  # pragma: no cover - its holder just left
                    self.pending_falls.append(ev)
                    continue
                if ev.detect == "robot":
                    self.pending_box = TimedEvent(t, "box", ev.target, "robot")
                    self.box_log.append({"cell": ev.target, "due": ev.at, "fell": t,
                                         "note": "deferred until the cell was free"})
                    if self.replan:
                        self.sup = self.recompute(t, "replacement robot after a rescue")
                else:
                    self.sup = _apply_event(
                        self, TimedEvent(t, "box", ev.target, "immediate"), t, self.sup, self.say
                    )
                continue
            docked = docking.get(trigger.robot) == trigger.dst
            if self.pending_box is not None and not docked:
                box = self.pending_box
                self.pending_box = None
                self.boxes.add(box.target)
                by = trigger
                self.box_log.append({"cell": box.target, "fell": box.at, "detected": t,
                                     "by": by.robot,
                                     "at_cell": by.src if by.dst == box.target else by.dst})
                self.say(f"t={t:.1f}: box on {box.target} detected by robot {by.robot}")
                self.stage += 1
                self.sup = self.recompute(
                    t, f"box on {box.target} (detected by robot {by.robot})", box.target
                )
                continue
            if self.replan:  # a rescuer docked: the replacement robot it waited for joins
                self.stage += 1
                self.sup = self.recompute(t, "replacement robot after a rescue")
                continue
            # pragma: no cover - a detection always leads to one of the branches above
            raise RuntimeError("execution interrupted with no change to apply")

    def _run(self) -> PlanRun | None:
        """The execution of :attr:`sup`, started (and checked, once) if it is new; ``None``
        if the pre-execution check rejects it (the robots hold)."""
        if self._active is not None and self._active.sup is self.sup:
            return self._active
        sup = self.sup
        if sup is None or not self.plan_is_safe(sup):
            self.sup = self._active = None  # the robots hold where they are until the next change
            return None
        self._active = PlanRun(sup, self.planned_moves(sup))
        return self._active

    def _cut(self, t: float) -> None:
        """Cut the plan under execution at ``t`` for a change: :attr:`sup` becomes its rest.

        Under the rounds policy every commanded move reports first (the paper's round ends):
        :attr:`now` is the last report. Under the dependency policy :attr:`now` is ``t`` and
        the moves under way stay busy (:meth:`busy`) and go into :attr:`vacate`, so the next plan's
        schedule keeps each robot's and each cell's order as if this plan had run on (the
        robots are planned from the cells these moves reach).
        """
        run = self._active
        if run is None or run.sup is not self.sup or run.taken == 0:
            self.now = max(self.now, t)
            self._expire()
            return
        if self.policy == "dependency":
            self.now = max(self.now, t)
            delivery = self.sc.layout.delivery
            for mv in run.in_flight(self.now):
                if 0 < mv.src < delivery and (
                        mv.src not in self.vacate or self.vacate[mv.src].report < mv.report):
                    self.vacate[mv.src] = mv
            self._expire()
        else:
            self.now = max(self.now, t, run.last_report())
            self.vacate.clear()
        self.sup, timed, untaken = run.rest()
        self._rest_timed = (self.sup, timed, untaken)
        self._active = None

    def _expire(self) -> None:
        now = self.now
        self.vacate = {c: mv for c, mv in self.vacate.items() if mv.report > now}

    def status(self, r: RobotId) -> RobotStatus | None:
        """Robot ``r``'s status (``None`` if it was never put in play)."""
        rb = self.robots.get(r)
        return rb.status if rb is not None else None

    def on_grid(self, r: RobotId) -> bool:
        """Robot ``r`` stands in a grid cell now (not waiting, not delivered)."""
        rb = self.robots.get(r)
        return rb is not None and 0 < rb.cell < self.sc.layout.delivery

    def predicted_deliveries(self) -> dict[RobotId, float]:
        """When each robot of the current plan delivers, read off its schedule (computed once
        per plan and shared with execution)."""
        if self.sup is None:
            return {}
        delivery = self.sc.layout.delivery
        moves = self.planned_moves(self.sup)
        if isinstance(moves, Schedule):  # off its columns
            cols = moves.columns
            out = np.flatnonzero(cols["dst"] == delivery)
            return dict(zip((cols["event"][out] // 10).tolist(), cols["report"][out].tolist(),
                            strict=True))
        return {mv.robot: mv.report for mv in moves if mv.dst == delivery}

    def free_at(self, r: RobotId) -> float:
        """When robot ``r``'s moves commanded so far have all reported."""
        return self.robots[r].free

    def busy(self) -> dict[RobotId, float]:
        """Robots whose last commanded move reports after :attr:`now`, with that time: a plan
        cut under the dependency policy does not wait for them."""
        now = self.now
        return {r: rb.free for r, rb in self.robots.items() if rb.free > now}

    def dispatch(self, tasks: list[Task], t: float, cause: str | None = None) -> list[int | None]:
        """Put tasks in play at time ``t`` (after :meth:`advance`) and recompute."""
        self._cut(t)
        self.stage += 1
        oids = []
        for task in tasks:
            oids.append(self.add_robot(task, self.now))
            if task.position is not None:
                self.initial_cells[task.robot] = task.position
                self.initial_xy[task.robot] = self.sc.layout.centre(task.position)
                self.xy[task.robot] = self.sc.layout.centre(task.position)
        cause = cause or f"batch of {len(tasks)} tasks"
        self.say(f"t={self.now:.1f}: {cause}")
        self.sup = self.recompute(self.now, cause)
        return oids

    def apply(self, ev: TimedEvent, t: float) -> None:
        """Apply a box fall, clear or failure at time ``t`` (after :meth:`advance`)."""
        self._cut(t)
        self.stage += 1
        if ev.kind == "box" and self.robots_in(ev.target):
            # A box due on a cell a robot holds falls as soon as the robot has left it.
            self.pending_falls.append(ev)
            self.say(f"t={self.now:.1f}: box due on {ev.target} waits for the cell to clear")
            return
        self.sup = _apply_event(self, ev, self.now, self.sup, self.say)
        if ev.kind == "box" and ev.detect == "robot" and ev.target not in self.boxes:
            self.pending_box = ev

    def result(self, name: str, *, check: bool = True) -> RunResult:
        """The run's records so far (call after the last :meth:`advance`)."""
        layout = self.sc.layout
        makespan = max((o.delivered or 0.0 for o in self.orders.values()), default=0.0)
        makespan = max([makespan] + [mv.report for mv in self.moves])
        stuck = [r for r, rb in self.robots.items() if rb.status is RobotStatus.ACTIVE]
        res = RunResult(
            name, self.policy, self.seed, self.moves,
            sorted(self.log, key=lambda x: (x[0], x[2] != "report", x[1])),
            self.recomputations, self.orders, sorted(self.robots), self.removed, self.box_log,
            self.failure_log, makespan, None,
            deadlocks=len(stuck) if self.sup is None else 0,
            rejected_plans=list(self.rejected_plans),
        )
        if check:
            res.trajectory = check_trajectories(
                self.moves, self.pm, res.robots, t_end=makespan, delivery=layout.delivery,
                initial=self.initial_xy, initial_cells=self.initial_cells,
                removed=self.removed, cols=layout.cols,
            )
        return res

    def planned_moves(self, sup: Supervisor) -> list[Move]:
        """The schedule of ``sup`` from now (all its moves, timed), computed once per plan and
        stage and shared by execution, detection and a world's return predictions."""
        key = (sup, self.now, self.stage)
        if self._planned is None or self._planned[0] != key:
            prev = self._previous[1] if self._previous and self._previous[0] is sup else None
            moves = schedule(sup, self.sc.layout, self.pm, policy=self.policy, t0=self.now,
                             positions=self.xy,
                             speed={r: rb.speed for r, rb in self.robots.items()},
                             delay=self.delay(), busy=self.busy(), vacate=self.vacate,
                             previous=prev)
            self._previous = None
            self._planned = (key, moves)
        return self._planned[1]

    def plan_is_safe(self, sup: Supervisor) -> bool:
        """The check before any plan is executed: a linear replay by the independent verifier.

        Every event must be a legal move of its robot onto a cell it may enter (no box, no failed
        robot but the one it rescues), no two robots may share a cell, and the plan must end with
        every robot delivered. A plan that fails is not executed: it is recorded in
        :attr:`rejected_plans` and the robots hold (robots waiting for ever are then counted
        as deadlocks). With the environment variable ``FLEET_STRICT`` set (the test suite sets
        it) a :class:`~fleet.errors.VerificationError` is raised instead.
        """
        rep = self._verify(sup)
        if rep.ok:
            return True
        self.rejected_plans.append(
            {"time": self.now, "robots": len(sup.models), "problem": rep.problems[0]}
        )
        self.say(f"t={self.now:.1f}: plan rejected by the pre-execution check "
                 f"({rep.problems[0]}); the robots hold")
        if os.environ.get("FLEET_STRICT"):
            raise VerificationError(
                f"t={self.now:g}: a plan for {len(sup.models)} robots failed the pre-execution "
                f"check: {'; '.join(rep.problems[:3])}"
            )
        return False

    def _verify(self, sup: Supervisor) -> VerificationReport:
        """The independent verifier on ``sup`` against the grid now: boxes and parked robots as
        obstacles, failed robots' cells as obstacles until their rescuers dock."""
        waiting = self.awaiting_rescue()
        return verify_supervisor(sup, layout=self.sc.layout, blocked=self.blocked() - waiting.keys(),
                                 until_docked=waiting)

    # -- robots -----------------------------------------------------------------------------
    def add_robot(
        self, task: Task, t: float, note: str = "", order: OrderRecord | None = None
    ) -> int | None:
        """Put ``task`` in play: a new robot, or a delivered one dispatched again (its speed
        factor is kept). Returns the new order's id (``None`` for a rescue task); with ``order``
        the robot takes over that order instead, which keeps its id, arrival and dispatch."""
        old = self.robots.get(task.robot)
        if old is not None and old.status not in _OFF:
            raise ScenarioError(f"robot id {task.robot} is already in use")
        if old is not None and task.position is not None:
            raise ScenarioError(f"robot {task.robot} is back in the waiting area, not on the grid")
        spd = old.speed if old is not None else (
            self.rng.uniform(*self.speed_range) if self.speed_range else 1.0
        )
        # A robot dispatched again keeps its speed and the report time of its last move.
        rb = _Robot(task, cell=task.position or 0, speed=spd, free=old.free if old else 0.0)
        self.robots[task.robot] = rb
        self.slack.pop(task.robot, None)
        self.xy.pop(task.robot, None)  # back in the waiting area, above its new start cell
        if task.rescue:
            return None
        if order is not None:
            order.reassigned_from += (order.robot,)
            order.robot, order.status, order.note = task.robot, OrderStatus.OPEN, note
            rb.order = order.order
            return order.order
        oid = len(self.orders) + 1
        self.orders[oid] = OrderRecord(
            oid, task.robot, task.start, task.item, task.goal, dispatched=t, note=note
        )
        rb.order = oid
        return oid

    def order_of(self, r: RobotId) -> OrderRecord | None:
        """The open order robot ``r`` is serving (or carrying, as a rescuer)."""
        rb = self.robots[r]
        oid = rb.order if rb.order is not None else self.rescue_order.get(r)
        return self.orders.get(oid) if oid is not None else None

    def next_id(self) -> RobotId:
        """A robot number for a rescue or replacement robot, above every one in use."""
        reserved = (task.robot for task, _ in self.replacement_after.values())
        return max(max(self.robots, default=0), self.id_floor, max(reserved, default=0)) + 1

    def robots_in(self, cell: Cell) -> list[RobotId]:
        """Robots holding ``cell`` now (active, failed or parked)."""
        return [r for r, rb in self.robots.items()
                if rb.cell == cell and rb.status not in _OFF]

    def blocked(self) -> set[Cell]:
        """Cells no robot may enter: boxes, failed and parked robots."""
        out = set(self.boxes) | set(self.failed_cells.values())
        out |= {self.robots[r].cell for r in self.parked}
        return out

    def awaiting_rescue(self) -> dict[Cell, RobotId]:
        """Cell of each failed robot whose rescuer is on its way -> that rescuer: an obstacle
        only until the rescuer docks (see :meth:`recompute`)."""
        return {self.failed_cells[f]: r for r, f in self.rescuer_of.items()
                if f in self.failed_cells and self.robots[r].status is RobotStatus.ACTIVE}

    def current_task(self, r: RobotId) -> Task:
        rb = self.robots[r]
        t = rb.task
        on = 0 < rb.cell < self.sc.layout.delivery
        carrying = rb.phase >= TO_GOAL
        return Task(
            t.robot, t.start, t.goal, item=t.item, position=rb.cell if on else None,
            carrying=carrying and on, rescue=t.rescue,
        )

    def delay(self) -> Callable[[RobotId, int], float] | None:
        """Delays of a plan's moves (``None``: none): the ``n``-th move of robot ``r`` in the
        plan is the robot's move number ``commanded[r] + n`` of the run, and each move number
        has its own seeded draw, so a move keeps its delay when a replan keeps it."""
        if self.delay_mean <= 0:
            return None
        mean = self.delay_mean
        base = dict(self.commanded)

        def draw(r: RobotId, n: int) -> float:
            k = base.get(r, 0) + n
            return random.Random(hash((self.seed, r, k))).expovariate(1.0 / mean)

        return draw

    # -- supervisor -------------------------------------------------------------------------
    def model_for(self, r: RobotId, paths: GridPaths) -> tuple[RobotModel, int]:
        """Robot ``r``'s automaton for the rest of its task, and its local state in it.

        The model of the last plan is kept, with the robot's current state in it, as long as the
        robot's task and detour allowance are the same and the cells blocked since it was built
        are none of its cells: a new obstacle off every one of its paths leaves its shortest
        distance and its set of paths as they were, so the part reachable from the current state
        is exactly the model :func:`~fleet.models.automaton.build_model` would build from the robot's
        cell (a suffix of a shortest path is a shortest path). A cleared cell can make paths
        shorter or add paths of the same length: the model is rebuilt unless every path through
        the cleared cell is longer than the model allows (:func:`~fleet.supervision.replan.clears_off_paths`). Only
        changed robots pay for model building.
        """
        layout = self.sc.layout
        rb = self.robots[r]
        blocked = paths.blocked
        slack = self.slack.get(r, 0)
        m = rb.model
        if (
            m is not None and m.task.robot == r and rb.model_slack >= slack
            and same_task(m.task, rb.task)
            and (rb.model_blocked == blocked or (
                m.cell_set().isdisjoint(blocked - rb.model_blocked)
                and (not (cleared := self._cleared(rb.model_blocked - blocked))
                     or clears_off_paths(m, rb.state, cleared, rb.model_slack, paths))))
        ):
            # (A failed robot's cell it still avoids stays on record, so that the model is
            # checked again once that cell really clears.)
            if rb.model_blocked != blocked:
                rb.model_blocked = blocked | (rb.model_blocked & frozenset(self.failed_cells.values()))
            return m, rb.state
        task = self.current_task(r)
        if slack > 0:
            try:
                m = build_detour_model(layout, task, blocked=blocked, slack=slack,
                                       heading=rb.heading)
            except UnreachableError:
                # Its only ways start backwards (it faces a dead end): it turns round first.
                m = build_detour_model(layout, task, blocked=blocked, slack=slack)
        else:
            m = build_model(layout, task, blocked=blocked,
                            paths=None if task.rescue else paths)
            if rb.heading and not task.rescue and _starts_backwards(m, rb.heading):
                # A change ahead of a robot on its way: it keeps going forward, along the
                # shortest paths that do not start by reversing; if all of them do, along the
                # shortest of the paths that never reverse (a detour model without slack,
                # dearer to build); if it faces a dead end it turns round.
                try:
                    m = without_reversing(m, rb.heading)
                except UnreachableError:
                    with contextlib.suppress(UnreachableError):
                        m = build_detour_model(layout, task, blocked=blocked, slack=0,
                                               heading=rb.heading)
        rb.model, rb.state, rb.model_blocked, rb.model_slack = m, m.initial, blocked, slack
        return m, m.initial

    def _cleared(self, cells: frozenset[Cell]) -> frozenset[Cell]:
        """Of ``cells``, blocked when a model was built and not now, those really cleared: a
        failed robot's cell left out of the obstacles only while the robots wait for its rescue
        is still occupied, and a model avoiding it stays valid (rebuilding every model through
        it, each time a replan waits for the rescue or not, cost seconds at 1,000 robots)."""
        return cells - frozenset(self.failed_cells.values())

    def recompute(self, t: float, cause: str, affected_cell: Cell | None = None) -> Supervisor | None:
        """A new plan for every active robot from the state now (:attr:`sup`: the rest of the
        previous plan, if any).

        First incrementally (:meth:`_extend`): robots whose model and state are those of the
        previous plan keep their events and timing, and only the others are planned around
        them; if that gives up, PIBT and iSupCon plan every robot afresh, with detour
        escalation.

        Detour allowances are given for the recomputation that needs them: once it has a plan
        they are dropped, so a robot whose automaton is rebuilt later gets its shortest paths
        again (a detour automaton it still has is kept while nothing touches it, as a wider one
        than needed is still valid).
        """
        sup = self._recompute(t, cause, affected_cell)
        if sup is not None:
            self.slack.clear()
        return sup

    def _recompute(self, t: float, cause: str, affected_cell: Cell | None) -> Supervisor | None:
        """:meth:`recompute`, with the detour allowances of its attempts in :attr:`slack`."""
        prev = self.sup
        self.replan = False  # every robot in play, a replacement just released too, is planned
        spent = 0.0
        attempts: list[str] = []
        detoured: list[RobotId] = []  # cut-off robots given detours for the incremental replan
        scale = 1  # budget multiplier: EXTENDED_BUDGET after an attempt ran out of budget
        yield_tried = False  # the last, longer space-time search (YIELD_SECONDS) was tried
        pibt_tried = False  # PIBT (PIBT_SECONDS) was tried
        # The robots whose current models use the changed cell (recorded before any rebuild).
        touched = {
            r for r, rb in self.robots.items()
            if affected_cell is not None and rb.status is RobotStatus.ACTIVE and rb.model is not None
            and affected_cell in reachable_cells(rb.model, rb.state)
        }
        # First the failed robots' cells as obstacles only until their rescuers dock: the robots
        # keep their automata and wait for the rescue where their plans cross such a cell.
        waiting = self.awaiting_rescue() if prev is not None and self.mode == "default" else {}
        while True:
            blocked = self.blocked() - waiting.keys()
            paths = self._grid_paths(frozenset(blocked))
            models: list[RobotModel] = []
            changed = False
            initial: list[int] = []
            for r in sorted(self.robots):
                rb = self.robots[r]
                if rb.status is not RobotStatus.ACTIVE:
                    continue
                try:
                    m, q = self.model_for(r, paths)
                except UnreachableError as exc:
                    if not self._abandon(r, t, paths, f"impossible after {cause}: {exc}"):
                        self._give_up(r, t, f"impossible after {cause}: {exc}")
                    changed = True
                    break
                models.append(m)
                initial.append(q)
            if changed:
                continue
            if not models:
                return None
            t0 = time.perf_counter()
            held = self._grid_state(models, initial, blocked)
            if prev is None and held == self._gave_up_on:
                # Nothing on the grid changed since a search gave up on this very state (new
                # robots only wait in the waiting area): it would give up again.
                self.recomputations.append(Recomputation(
                    t, cause, len(models), (), 0, 0, time.perf_counter() - t0,
                    "gave up (no verdict), the robots hold: the grid is as when the last "
                    "search gave up",
                ))
                return None
            if prev is not None and not attempts and self.mode == "default":
                sup, cut = self._extend(prev, models, initial, waiting, self._sidings(paths))
                if sup is not None and waiting and not self._verify(sup).ok:
                    # A plan waiting for a rescue is checked before use (its hold is the newest part
                    # of the planner): if it let a robot into a failed robot's cell before the
                    # rescuer docks, the cells become obstacles for good, as below.
                    sup = None
                if sup is not None:
                    backed = self._adopt(sup)
                    self.recomputations.append(Recomputation(
                        t, cause, len(models), tuple(sorted(touched)), sup.num_states,
                        sup.makespan_rounds, spent + time.perf_counter() - t0,
                        (f"ok with detours for {len(detoured)} cut-off robots" if detoured
                         else "ok, the rescuer woven into the plan, every other robot's moves "
                         "kept" if sup.stats.method == "rescue-woven" else
                         "ok, the robots needing new plans woven into the plan, the others' "
                         "moves kept" if sup.stats.method == "woven" else "ok") + _backed(backed),
                        backed,
                    ))
                    return sup
                spent += time.perf_counter() - t0
                t0 = time.perf_counter()
                if waiting:
                    # Waiting for the rescues did not fit: the failed robots' cells become
                    # obstacles for good (the robots crossing them get new automata).
                    waiting = {}
                    continue
                cut_off = [r for r in cut if self.slack.get(r, 0) < MAX_SLACK]
                if cut_off and not detoured and len(cut_off) <= CUT_OFF_DETOURS:
                    # The robots whose routes the change cut, stuck among the kept plans, get
                    # detour models (the widest at once: in dense traffic narrower ones rarely
                    # help) and the incremental replan is tried once more before a replan of
                    # the whole fleet.
                    for r in cut_off:
                        self.slack[r] = MAX_SLACK
                    detoured = cut_off
                    continue
            if self.mode == "default" and not pibt_tried and (
                    attempts or mostly_on_grid(models, initial)):
                # The whole fleet, mostly on the grid, or after a search that failed: PIBT, in
                # which robots pushed out of their cells back off (fast at any size; nothing is
                # concluded if it gives up).
                pibt_tried = True
                t0 = time.perf_counter()
                sup = pibt_supervisor(models, initial, self._sidings(paths),
                                      Budget(None, PIBT_SECONDS), self.seed)
                spent += time.perf_counter() - t0
                if sup is not None:
                    return self._adopted(sup, t, cause, len(models), touched, spent, "ok by PIBT"
                                         + (f" after: {attempts[0]}" if attempts else ""))
            work = sum(m.remaining[q] for m, q in zip(models, initial, strict=True))
            try:
                sup = isupcon(models, mode=self.mode, seed=self.seed,
                              max_states=RECOMPUTE_STATES * scale,
                              time_limit=RECOMPUTE_SECONDS * scale, initial=initial,
                              entry="auto" if work <= PORTFOLIO_EVENTS else "longest",
                              # (robots back off in the first attempt; after that in the
                              # last, longer one below)
                              sidings=self._sidings(paths)
                              if self.mode == "default" and scale == 1 else None,
                              pibt=False)  # (PIBT is this loop's own step, above)
            except (NoSupervisorError, BudgetExceededError) as exc:
                if isinstance(exc, NoSupervisorError):
                    # Faithful Algorithm 1 "giving up" proves nothing (exc.proven is False).
                    kind = "no supervisor" if getattr(exc, "proven", True) else "gave up"
                else:
                    kind = "budget"
                spent += time.perf_counter() - t0
                attempts.append(f"{kind}: {exc}")
                if kind == "budget" and scale == 1:
                    scale = EXTENDED_BUDGET  # no verdict yet: search longer before detours
                    continue
                named = exc.robots or tuple(m.robot for m in models)
                core = tuple(getattr(exc, "core", ())) or named
                if any(self.slack.get(r, 0) < MAX_SLACK for r in core) and (
                        kind != "budget" or len(core) <= DETOUR_CORE):
                    # Shortest paths cannot get these robots past each other: allow the whole
                    # uncertified core detours (escalating), then retry.
                    for r in core:
                        self.slack[r] = min(self.slack.get(r, 0) + SLACK_STEP, MAX_SLACK)
                    continue
                if self.mode == "default" and not yield_tried:
                    # Last, before the robots hold with no plan or a task is declared impossible:
                    # a longer space-time search in which robots back off to let others pass (a
                    # jam the searches above could not untangle; their "no supervisor" is a
                    # proof for automata that never back off).
                    yield_tried = True
                    t0 = time.perf_counter()
                    sup = yielding_supervisor(models, initial, self._sidings(paths),
                                              Budget(None, YIELD_SECONDS))
                    spent += time.perf_counter() - t0
                    if sup is not None:
                        return self._adopted(
                            sup, t, cause, len(models), touched, spent,
                            f"ok by the longer space-time search after: {attempts[0]}")
                if kind != "no supervisor":
                    # No verdict: nobody's task is impossible. The robots hold where they are
                    # (no plan) and the next change plans them again.
                    self.recomputations.append(Recomputation(
                        t, cause, len(models), tuple(named), 0, 0, spent,
                        f"gave up (no verdict), the robots hold until the next change: "
                        f"{attempts[-1]}",
                    ))
                    self._gave_up_on = held
                    return None
                self.recomputations.append(Recomputation(
                    t, cause, len(models), tuple(named), 0, 0, spent, attempts[-1],
                ))
                spent, attempts = 0.0, []
                for r in named:
                    self._give_up(r, t, f"{kind} after {cause}")
                continue
            dt = spent + time.perf_counter() - t0
            backed = self._adopt(sup)
            affected = tuple(sorted(touched)) if affected_cell is not None else ()
            if not attempts:
                outcome = "ok"
            elif self.slack:
                outcome = (f"ok with detours (slack up to {max(self.slack.values())}) after: "
                           f"{attempts[0]}")
            else:
                outcome = f"ok with {EXTENDED_BUDGET} x the budget after: {attempts[0]}"
            self.recomputations.append(Recomputation(
                t, cause, len(models), affected, sup.num_states, sup.makespan_rounds, dt,
                outcome + _backed(backed), backed,
            ))
            return sup

    def _extend(
        self, prev: Supervisor, models: list[RobotModel], initial: list[int],
        waiting: dict[Cell, RobotId], sidings: Sidings,
    ) -> tuple[Supervisor | None, list[RobotId]]:
        """The previous plan kept for the robots it still describes, the others planned around
        it by space-time search (:func:`~fleet.supervision.spacetime.prioritized_plan`), ``None`` if there
        is nothing to keep or that search gives up; and the robots on the grid whose planned
        moves the change made illegal (cut off).

        A robot keeps its timed events when its automaton and local state are those of the
        previous plan (:meth:`model_for` keeps the automaton while the change blocks none of its
        cells), or when its automaton was rebuilt but still has those events from its state to
        delivery (a box beside the robot's route, not on it): they are then legal moves on cells
        that stay free. The robots dropped from the plan (delivered, failed, parked) only free
        reservations. New robots wait in the waiting area until the kept ones let them through,
        so a plan for them always exists; robots on the grid that need a new plan may be cut off
        by kept reservations: then such a robot is first rerouted (:meth:`_reroute`), then
        planned first with the kept robots in its way (:func:`~fleet.supervision.replan.in_the_way`)
        planned again after it (up to :data:`WIDEN_STEPS` times). If that fails, robots whose
        automaton was rebuilt although the old one is still valid (a box cleared:
        the old routes stay free, only shorter ones appeared) take back the old automaton and
        plan, and the search is repeated; if that fails too, the whole fleet is planned afresh.
        With ``waiting`` (failed robots' cells -> their rescuers, left out of the models'
        obstacles) a failed robot holds its cell only until its rescuer docks: a rescuer not in
        the plan yet is planned first, and the kept robots that would enter the cell before
        it docks follow their plan up to there and are planned again after it.
        The result is one complete plan, so it is nonblocking by construction, and it is
        verified before execution like every plan.
        """
        index = {m.robot: i for i, m in enumerate(models)}
        new = [index[r] for r in waiting.values() if r in index and r not in prev.robots]
        if len(new) == 1:
            # A robot just failed: the rescuer woven into the plan, everyone's moves kept.
            mine = next(c for c, r in waiting.items() if r == models[new[0]].robot)
            first = rescue_plan(prev, models, initial, new[0], set(waiting) - {mine})
            if first is not None:
                return Supervisor.from_plan(models, initial, *first, SearchStats(
                    mode="default", method="rescue-woven")), []
        old = {m.robot: (m, q) for m, q in zip(prev.models, prev.initial, strict=True)}
        if self._rest_timed is not None and self._rest_timed[0] is prev:
            timed, untaken = self._rest_timed[1], self._rest_timed[2]
        else:
            timed = timed_events(prev.models, prev.initial, prev.rounds, prev.plan)
            untaken = {}
        keep: dict[int, Timed] = {}
        cut: list[RobotId] = []  # robots on the grid whose planned moves the change made illegal
        same: set[RobotId] = set()  # kept with the very same automaton: scheduled moves reusable
        revert: dict[int, tuple[RobotModel, int]] = {}
        prefix: dict[int, Timed] = {}
        routes: dict[int, tuple[list[Cell], Timed]] = {}
        blocked = self.blocked()
        for i, (m, q) in enumerate(zip(models, initial, strict=True)):
            o, t_old = old.get(m.robot), timed.get(m.robot)
            if o is None or not t_old:
                continue
            if o[0] is m and o[1] == q:
                keep[i] = t_old
                same.add(m.robot)
            elif (replayed := replay(m, q, t_old)) is not None:
                keep[i] = replayed
            else:
                # Its new route starts like the old one: follow that part as planned.
                prefix[i] = replay(m, q, t_old, whole=False) or []
                if 0 < m.cells[q] < m.delivery:
                    routes[i] = ([m.cells[q]] + [o[0].cells[b] for _, _, b in t_old], t_old)
                    if not self.robots[m.robot].task.rescue:
                        cut.append(m.robot)
                if same_task(o[0].task, self.robots[m.robot].task) and (
                        o[0].cell_set().isdisjoint(blocked)):
                    revert[i] = o
        rescues = self._wait_for_rescues(waiting, models, initial, keep, prefix)
        # Each attempt works on copies (planning around may give robots new automata); a
        # failed one is undone, so the robots' records match the automata of the plan in force.
        saved = self._records(models)
        ms, qs, pf = list(models), list(initial), dict(prefix)
        budget = Budget(RECOMPUTE_STATES, RECOMPUTE_SECONDS)
        got = self._plan_around(ms, qs, dict(keep), prev, budget, pf, sidings, routes, rescues)
        expanded = budget.used
        if got is None and revert:
            self._restore(saved)
            ms, qs, pf, kp = list(models), list(initial), dict(prefix), dict(keep)
            for i, (m, q) in revert.items():
                ms[i], qs[i] = m, q
                rb = self.robots[m.robot]
                rb.model, rb.state, rb.model_blocked = m, q, frozenset(blocked)
                kp[i] = timed[m.robot]
                same.add(m.robot)
            self._wait_for_rescues(waiting, ms, qs, kp, pf)
            budget = Budget(RECOMPUTE_STATES, RECOMPUTE_SECONDS)
            got = self._plan_around(ms, qs, kp, prev, budget, pf, sidings, rescues=rescues)
            expanded += budget.used
        if got is None:
            self._restore(saved)
            # Last, before the whole fleet is planned afresh: every other robot keeps its moves
            # and the robots that need a new plan are woven in one by one, the moves in their
            # way waiting for them (fleet.supervision.weave.weave).
            return self._weave_all(prev, models, initial, waiting, timed), cut
        plan, rounds, keep = got
        sup = Supervisor.from_plan(ms, qs, plan, rounds, SearchStats(
            mode="default", method="spacetime-incremental", expanded=expanded))
        kept = {ms[i].robot for i in keep} & same
        self._previous = (sup, untaken.only(kept) if isinstance(untaken, Reusable) else
                          {r: mv for r, mv in untaken.items() if r in kept})
        return sup, cut

    def _records(self, models: list[RobotModel]) -> tuple[dict[RobotId, tuple], dict[RobotId, int]]:
        """The automaton records of the robots of ``models`` and the detour allowances."""
        robots = {m.robot: self.robots[m.robot] for m in models}
        return ({r: (rb.model, rb.state, rb.model_blocked, rb.model_slack)
                 for r, rb in robots.items()}, dict(self.slack))

    def _restore(self, saved: tuple[dict[RobotId, tuple], dict[RobotId, int]]) -> None:
        """Undo an attempt's new automata (:meth:`_records`)."""
        for r, (m, q, blocked, slack) in saved[0].items():
            rb = self.robots[r]
            rb.model, rb.state, rb.model_blocked, rb.model_slack = m, q, blocked, slack
        self.slack = dict(saved[1])

    @staticmethod
    def _weave_all(
        prev: Supervisor, models: list[RobotModel], initial: list[int],
        waiting: dict[Cell, RobotId], timed: dict[RobotId, Timed],
    ) -> Supervisor | None:
        """The robots whose moves in ``prev`` are not those of their automata now (or that have
        none) woven into it one after another, those on the grid first
        (:func:`~fleet.supervision.weave.weave`); ``None`` if one finds no way or there are more than
        :data:`WEAVE_MAX`. ``timed``: each robot's moves in ``prev``."""
        todo = [i for i, (m, q) in enumerate(zip(models, initial, strict=True))
                if replay(m, q, timed.get(m.robot, [])) is None]
        if not todo or len(todo) > WEAVE_MAX:
            return None
        delivery = models[0].delivery
        todo.sort(key=lambda i: (not 0 < models[i].cells[initial[i]] < delivery, i))
        cur = prev
        for k, i in enumerate(todo):
            m = models[i]
            here = m.cells[initial[i]]
            if m.task.rescue and m.task.item is not None:
                roots, avoid = {m.task.item}, set(waiting) - {m.task.item}
            else:
                roots, avoid = ({here} if 0 < here < delivery else set()), set(waiting)
            got = weave(cur, models, initial, i, roots, frozen=todo[k + 1:], avoid=avoid)
            if got is None:
                return None
            cur = Supervisor.from_plan(models, initial, *got)  # complete once all are woven
        return Supervisor.from_plan(models, initial, cur.plan, cur.rounds, SearchStats(
            mode="default", method="woven"))

    @staticmethod
    def _wait_for_rescues(
        waiting: dict[Cell, RobotId], models: list[RobotModel], initial: list[int],
        keep: dict[int, Timed], prefix: dict[int, Timed],
    ) -> dict[int, Cell]:
        """Rescuer index -> failed robot's cell, for the rescuers among ``models``; kept robots
        holding such a cell before its rescuer docks (per the kept plans) are taken out of
        ``keep`` and follow their plans up to it (``prefix``)."""
        index = {m.robot: i for i, m in enumerate(models)}
        rescues = {index[r]: c for c, r in waiting.items() if r in index}
        for ir, c in rescues.items():
            docked = math.inf
            if ir in keep:
                rm = models[ir]
                docked = next((t + 1 for t, _, b in keep[ir] if rm.cells[b] == c), math.inf)
            for i in [i for i in keep if i != ir]:
                m = models[i]
                k = next((k for k, (t, _, b) in enumerate(keep[i])
                          if m.cells[b] == c and t + 1 < docked), None)
                if k is not None:
                    prefix[i] = keep.pop(i)[:k]
        return rescues

    def _plan_around(
        self, models: list[RobotModel], initial: list[int], keep: dict[int, Timed],
        prev: Supervisor, budget: Budget, prefix: dict[int, Timed], sidings: Sidings,
        routes: dict[int, tuple[list[Cell], Timed]] | None = None,
        rescues: dict[int, Cell] | None = None,
    ) -> tuple[list[int], list[int], dict[int, Timed]] | None:
        """The robots not in ``keep`` planned around the kept ones: ``(plan, rounds, kept)``,
        where ``kept`` is ``keep`` less the robots re-planned by widening; ``None`` if the
        search gives up.

        A stuck robot with an old route in ``routes`` (its cells and timed moves) is first
        rerouted (:mod:`fleet.supervision.reroute`): it carries on along that route, as planned, to the
        route's first turn before the obstacle and takes the shortest paths from there; only a
        robot stuck again widens the search. Robots may back off on ``sidings`` (the grid of
        the recomputation's automata)."""
        routes = dict(routes or {})
        first: list[int] = []
        ahead: list[int] = []  # robots in a rescuer's way, planned before it
        tries: dict[RobotId, int] = {}
        kept_before = dict(keep)
        index = {m.robot: i for i, m in enumerate(models)}
        for step in range(WIDEN_STEPS + 1):
            if not keep and not rescues:
                return None  # nothing to keep: the fleet-wide search plans them all
            try:
                # Robots dropped from keep start by following their plan as far as it fits.
                starts = {**prefix, **{i: t for i, t in kept_before.items() if i not in keep}}
                plan, rounds, ms, qs = yielding_plan(
                    models, initial, sidings=sidings, keep=keep, first=first,
                    base=(prev.plan, prev.rounds), budget=budget, prefix=starts,
                    rescues=rescues, ahead=ahead)
                models[:], initial[:] = ms, qs  # with the automata of robots that back off
                return plan, rounds, keep
            except BudgetExceededError:
                return None
            except StuckError as exc:
                if exc.rescuer is not None and step < WIDEN_STEPS:
                    # Robots on every way of a rescue robot to its failed robot. First the
                    # rescuer may take detours (round them, into the failed robot's cell from
                    # another side); then they drive off first, along new automata around the
                    # failed robot's cell.
                    k = index[exc.rescuer]
                    if self.slack.get(exc.rescuer, 0) < MAX_SLACK:
                        self.slack[exc.rescuer] = MAX_SLACK
                        soft = frozenset(self.blocked() - set((rescues or {}).values()))
                        try:
                            models[k], initial[k] = self.model_for(exc.rescuer,
                                                                   self._grid_paths(soft))
                        except UnreachableError:  # pragma: no cover - its shortest way exists
                            return None
                        prefix.pop(k, None)
                        kept_before.pop(k, None)
                        continue
                    moved = [index[r] for r in exc.robots if index[r] not in ahead]
                    if not moved or not all(self._around_failed(i, models, initial, prefix)
                                            for i in moved):
                        return None
                    for i in moved:
                        kept_before.pop(i, None)
                    ahead += moved
                    continue
                if not exc.by_kept or step == WIDEN_STEPS:
                    return None
                rerouted = [index[r] for r in exc.robots if index[r] in routes
                            and self._reroute(index[r], models, initial, prefix, routes)]
                if rerouted:
                    first += [i for i in rerouted if i not in first]
                    continue
                # A robot stuck again looks further ahead and behind in time for robots in
                # its way.
                for r in exc.robots:
                    tries[r] = tries.get(r, 0) + 1
                window = WAY_WINDOW * 2 ** (max(tries[r] for r in exc.robots) - 1)
                # (A kept rescuer stays: the robots after it rely on its docking time.)
                drop = in_the_way(keep, exc.robots, models, initial, window) - set(rescues or ())
                stuck = [index[r] for r in exc.robots]
                if not drop:
                    # Robots planned before it in this search are in its way: it goes first.
                    if first[: len(stuck)] == stuck:
                        return None
                    first = stuck + [i for i in first if i not in stuck]
                    continue
                for i in drop:  # they made way for the stuck robot before: plan them again
                    del keep[i]
                # The stuck robots go first, the robots dropped for them after.
                first += [i for i in stuck if i not in first]
        return None  # pragma: no cover - the loop returns

    def _around_failed(
        self, i: int, models: list[RobotModel], initial: list[int], prefix: dict[int, Timed],
    ) -> bool:
        """Give robot ``models[i]`` an automaton that avoids every failed robot's cell (from its
        cell now, with the start of its plan as far as the new automaton has it); ``False`` if
        none reaches its goal."""
        r = models[i].robot
        try:
            m, q = self.model_for(r, self._grid_paths(frozenset(self.blocked())))
        except UnreachableError:
            return False
        old = prefix.pop(i, None)
        if old:
            prefix[i] = replay(m, q, old, whole=False) or []
        models[i], initial[i] = m, q
        return True

    def _reroute(
        self, i: int, models: list[RobotModel], initial: list[int], prefix: dict[int, Timed],
        routes: dict[int, tuple[list[Cell], Timed]],
    ) -> bool:
        """Give robot ``models[i]`` a continuation automaton along its old route (once);
        ``False`` if it has none to give (not carrying, no turn, goal unreachable)."""
        route, timed = routes.pop(i)
        m = models[i]
        rb = self.robots[m.robot]
        if m.phases[initial[i]] != TO_GOAL or rb.task.rescue:
            return False
        blocked = frozenset(self.blocked())
        ks = turn_points(route, blocked, m.delivery)
        if not ks:
            return False
        try:
            new = continuation_model(self.sc.layout, self.current_task(m.robot), route,
                                     [e for _, e, _ in timed], ks[0], blocked=blocked,
                                     paths=self._grid_paths(blocked))
        except UnreachableError:
            return False
        models[i], initial[i] = new, new.initial
        rb.model, rb.state, rb.model_blocked = new, new.initial, blocked
        # Along the old route it keeps the old timing (which fits the kept robots).
        prefix[i] = [(t, e, j + 1) for j, (t, e, _) in enumerate(timed[: ks[0]])]
        return True

    @staticmethod
    def _grid_state(
        models: list[RobotModel], initial: list[int], blocked: set[Cell]
    ) -> tuple[frozenset[tuple[RobotId, int, Cell]], frozenset[Cell]]:
        """What a search from scratch sees on the grid: each robot there with its model size and
        cell, and the blocked cells (robots in the waiting area can always wait)."""
        robots = frozenset((m.robot, m.num_states, m.cells[q])
                           for m, q in zip(models, initial, strict=True)
                           if 0 < m.cells[q] < m.delivery)
        return robots, frozenset(blocked)

    def _grid_paths(self, blocked: frozenset[Cell]) -> GridPaths:
        """Distances over the grid with ``blocked`` impassable, kept while that set is the same
        (most changes are new orders: their models reuse the distance rows already computed)."""
        if blocked not in self._paths:
            # Two kept: a recomputation may use both the failed robots' cells as obstacles and
            # not (robots waiting for their rescue), with the distance rows computed so far.
            self._paths = {**dict(list(self._paths.items())[-1:]),
                           blocked: GridPaths(self.sc.layout, blocked)}
        return self._paths[blocked]

    def _sidings(self, paths: GridPaths) -> Sidings:
        """The grid on which robots may back off to let others pass
        (:mod:`fleet.supervision.yielding`): the cells of ``paths`` less every blocked cell (a
        failed robot stands in its cell even while the models wait for its rescue); a robot's
        automaton from a siding is built like its others, over ``paths``."""
        layout = self.sc.layout
        passable = paths.passable.copy()
        passable[list(self.blocked())] = False

        def remodel(task: Task) -> RobotModel | None:
            slack = self.slack.get(task.robot, 0)
            try:
                if slack > 0:
                    return build_detour_model(layout, task, blocked=paths.blocked, slack=slack)
                return build_model(layout, task, blocked=paths.blocked, paths=paths)
            except FleetError:
                return None

        return Sidings(layout.neighbour_table, passable, remodel, paths=paths)

    def _adopted(self, sup: Supervisor, t: float, cause: str, robots: int, touched: set[RobotId],
                 seconds: float, outcome: str) -> Supervisor:
        """``sup``, adopted (:meth:`_adopt`) and recorded as the recomputation's outcome."""
        backed = self._adopt(sup)
        self.recomputations.append(Recomputation(
            t, cause, robots, tuple(sorted(touched)), sup.num_states, sup.makespan_rounds,
            seconds, outcome + _backed(backed), backed,
        ))
        return sup

    def _adopt(self, sup: Supervisor) -> tuple[RobotId, ...]:
        """Record the automata of ``sup`` for robots whose automaton the planner replaced (they
        back off to let others pass); those robots."""
        out = []
        for m, q in zip(sup.models, sup.initial, strict=True):
            rb = self.robots[m.robot]
            if rb.model is not m:
                rb.model, rb.state = m, q
                out.append(m.robot)
        return tuple(out)

    def _abandon(self, r: RobotId, t: float, paths: GridPaths, note: str) -> bool:
        """Report r's task impossible and send r off the grid by the nearest goal it can reach.

        Returns False if r is not on the grid or no goal cell is reachable (then it parks).
        """
        rb = self.robots[r]
        layout = self.sc.layout
        if not (0 < rb.cell < layout.delivery) or rb.task.rescue:
            return False
        in_shelf = rb.phase == AT_ITEM and layout.access == "above-below"
        exit_cell = layout.below(rb.cell) if in_shelf else rb.cell
        if not exit_cell or not paths.passable[exit_cell]:
            return False
        dist = paths.dist(exit_cell)
        goals = [(int(dist[g]), g) for g in layout.allowed_goals() if paths.passable[g]]
        goals = [x for x in goals if x[0] < np.iinfo(np.int32).max]
        if not goals or (rb.task.goal == min(goals)[1] and not in_shelf):
            return False
        g = min(goals)[1]
        old = rb.task
        # In its shelf cell the robot still has to leave south; elsewhere it drops the item.
        rb.task = Task(r, old.start, g, item=old.item if in_shelf else None)
        if not in_shelf:
            rb.phase = TO_GOAL
        order = self.order_of(r)
        if order is not None and order.status is OrderStatus.OPEN:
            order.status, order.note = OrderStatus.IMPOSSIBLE, f"{note}; the robot leaves by goal {g}"
        return True

    def release_replacement(self, rescuer: RobotId, t: float) -> bool:
        """Dispatch the replacement robot waiting for ``rescuer`` (docked, or given up)."""
        pending = self.replacement_after.pop(rescuer, None)
        if pending is None:
            return False
        task, oid = pending
        order = self.orders[oid]
        self.add_robot(task, t, note=f"reassigned from failed robot {order.robot}", order=order)
        return True

    def _give_up(self, r: RobotId, t: float, note: str) -> None:
        self.release_replacement(r, t)  # a rescue that cannot happen: reassign at once
        rb = self.robots[r]
        on = 0 < rb.cell < self.sc.layout.delivery
        rb.status = RobotStatus.PARKED if on else RobotStatus.WAITING_IMPOSSIBLE
        if on:
            self.parked.add(r)
        order = self.order_of(r)
        if order is not None and order.status in _UNDER_WAY:
            order.status, order.note = OrderStatus.IMPOSSIBLE, note

    # -- execution results ------------------------------------------------------------------
    def absorb(self, run: PlanRun, moves: list[Move]) -> None:
        """Record commanded moves of ``run`` (plan order): robots' cells, phases, orders, the
        log."""
        layout = self.sc.layout
        for mv in moves:
            rb = self.robots[mv.robot]
            m = run.model_of(mv.robot)
            before = rb.phase
            after = m.phases[mv.after]
            rb.cell, rb.free, rb.phase = mv.dst, mv.report, after
            on_grid = 0 < mv.src < layout.delivery and 0 < mv.dst < layout.delivery
            rb.heading = mv.event % 10 if on_grid else 0
            self.commanded[mv.robot] = self.commanded.get(mv.robot, 0) + 1
            if rb.model is m:
                rb.state = mv.after
            order = self.orders.get(rb.order) if rb.order is not None else None
            picked = before < AT_ITEM <= after or (before < TO_GOAL <= after < DELIVERED)
            if order and order.item is not None and order.picked is None and picked:
                order.picked = mv.report
            if mv.robot in self.rescuer_of and mv.dst == rb.task.item:
                # The rescuer docks with the failed robot: from the start of this move the
                # failed robot is the rescuer's load, no longer a separate body on the grid.
                failed = self.rescuer_of[mv.robot]
                self.removed.setdefault(failed, mv.start)
                self.failed_cells.pop(failed, None)
                self.replan |= self.release_replacement(mv.robot, mv.report)
            if mv.dst == layout.delivery:
                rb.status = RobotStatus.DELIVERED
                order = self.order_of(mv.robot)
                if order is not None and order.status in _UNDER_WAY:
                    order.delivered, order.status = mv.report, OrderStatus.DELIVERED
            self.xy[mv.robot] = mv.stop if mv.stop is not None else mv.x1
            self.log.append((mv.command, mv.robot, "command", mv.event, mv.src, mv.dst))
            self.log.append((mv.report, mv.robot, "report", mv.event, mv.src, mv.dst))
        self.moves += moves



def _starts_backwards(m: RobotModel, heading: int) -> bool:
    """Whether a move of ``m`` from its initial state reverses a robot heading ``heading``."""
    return any(e % 10 == REVERSE[heading] for e, _ in m.succ[m.initial])


def _backed(robots: tuple[RobotId, ...]) -> str:
    """The outcome's note on robots backing off."""
    return f"; {len(robots)} robots back off to let others pass" if robots else ""


def _apply_event(
    w: Controller, ev: TimedEvent, t: float, sup: Supervisor | None, say: Callable[[str], None]
) -> Supervisor | None:
    lay = w.sc.layout
    if ev.kind == "box":
        if ev.detect == "immediate":
            w.boxes.add(ev.target)
            w.box_log.append({"cell": ev.target, "fell": ev.at, "detected": t, "by": None})
            say(f"t={t:.1f}: box on {ev.target}")
            return w.recompute(t, f"box on {ev.target}", ev.target)
        return sup  # noticed later, by a robot (see _detector)
    if ev.kind == "clear":
        if ev.target not in w.boxes:
            return sup
        w.boxes.discard(ev.target)
        say(f"t={t:.1f}: box on {ev.target} cleared")
        return w.recompute(t, f"box on {ev.target} cleared")
    # failure
    r = ev.target
    rb = w.robots.get(r)
    if rb is None:
        raise ScenarioError(f"failure at t={ev.at:g}: robot {r} does not exist")
    if rb.status is not RobotStatus.ACTIVE or not (0 < rb.cell < lay.delivery):
        w.failure_log.append({"robot": r, "time": t, "cell": rb.cell, "note": "not on the grid"})
        return sup
    rb.status = RobotStatus.FAILED
    cell = rb.cell
    w.failed_cells[r] = cell
    order = w.order_of(r)
    carrying = w.current_task(r).carrying
    rescuer = w.next_id()
    start, goal = rescue_ends(lay, cell, w.blocked() - {cell},
                               {rb.cell for rb in w.robots.values() if 0 < rb.cell < lay.delivery})
    w.add_robot(Task(rescuer, start, goal, item=cell, rescue=True), t)
    w.rescuer_of[rescuer] = r
    if order is not None and order.status is OrderStatus.OPEN and carrying:
        w.rescue_order[rescuer] = order.order
    note: dict[str, object] = {"robot": r, "time": t, "cell": cell, "rescuer": rescuer}
    if order is not None and order.status is OrderStatus.OPEN:
        if carrying:
            order.status, order.note = OrderStatus.CARRIED, f"carried out by rescue robot {rescuer}"
        else:
            # The order passes to a new robot once the rescuer has cleared the failed robot
            # away: before that its cell is an obstacle that can cut the way to the item.
            replacement = w.next_id()
            w.replacement_after[rescuer] = (
                Task(replacement, order.start, order.goal, item=order.item), order.order)
            order.note = f"robot {r} failed: reassigned to robot {replacement} after its rescue"
            note["replacement"] = replacement
    w.failure_log.append(note)
    say(f"t={t:.1f}: robot {r} failed in cell {cell}; rescue robot {rescuer}")
    return w.recompute(t, f"robot {r} failed in cell {cell}", cell)
