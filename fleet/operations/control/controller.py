"""The controller of a running fleet: supervisor, execution and online reconfiguration (3.3).

The loop: compute a supervisor for the robots now in play (iSupCon from the current joint state),
execute it on the point-mass robots until the next change is due, cut the plan there (under the
rounds policy the moving robots finish their current move first; under the dependency policy the
moves under way carry on into the next plan), apply the change, rebuild the models of the robots
from the cell each is in and the part of its task it has not done, recompute, and resume.
Changes:

- a *batch* of tasks: new robots in the waiting area;
- a *box* falling on an aisle cell: noticed at once (``detect: immediate``) or, as in the paper, by
  a robot that arrives next to it or is about to enter it (``detect: robot``); the cell becomes an
  obstacle. A box due on a cell that a robot holds falls when that robot has left it (a box on a
  robot is not modelled; which cell is held at a given time depends on the policy and the seed);
- a *clear*: the box is removed;
- a robot *failure*: the robot stops in its cell and is rescued
  (:mod:`fleet.operations.control.changes`).

The pieces, one concept each: the fleet's state as plain data
(:mod:`~fleet.operations.control.state`), the records of the run
(:mod:`~fleet.operations.control.recorder`), the changes
(:mod:`~fleet.operations.control.changes`), the recomputation as a function of state and change
(:mod:`~fleet.operations.control.reconfigure`, incremental where it can be:
:mod:`~fleet.operations.control.incremental`), and the robots' automata
(:mod:`~fleet.operations.control.remodel`). This module executes: one schedule per plan
(:meth:`Controller.planned_moves`), used by execution, box detection, the world's return
predictions and the next recomputation; every plan, fresh or the rest of an interrupted one, is
replayed by the independent verifier before it is executed (:meth:`Controller.plan_is_safe`).

Decisions where the paper is silent: recomputation takes no simulated time (its wall-clock time is
reported); a robot whose task becomes impossible (a box cutting the only way) is reported for that
task, drops it and leaves the grid by the nearest goal cell it can still reach, while the rest go
on; with no goal reachable it parks where it is, its cell becoming an obstacle (a robot still in
the waiting area simply does not set out); rescue and replacement robots get new robot numbers
after the largest in use.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping

import numpy as np

from fleet.config.scenario import Scenario, TimedEvent
from fleet.operations.control.changes import apply_event
from fleet.operations.control.incremental import Rest
from fleet.operations.control.reconfigure import Change, recompute, safe_to_run
from fleet.operations.control.recorder import Recorder
from fleet.operations.control.remodel import PathCache
from fleet.operations.control.state import FleetState, RobotStatus
from fleet.operations.detection import box_detector
from fleet.operations.records import OrderRecord, RunResult
from fleet.physical.dependency import Reusable, Schedule
from fleet.physical.dynamics import PointMass
from fleet.physical.executor import Move, schedule
from fleet.physical.plan_run import PlanRun
from fleet.physical.trajectory import check_trajectories
from fleet.supervision.supervisor import Supervisor
from fleet.types import Cell, RobotId, Task

__all__ = ["Controller"]


class Controller:
    """A fleet under supervision: give it tasks and changes, let it run, read its records.

    Parameters
    ----------
    sc : Scenario
        The layout and the robots' dynamics.
    policy : {"rounds", "dependency"}
        When a move may start (:func:`~fleet.physical.executor.schedule`).
    mode : {"default", "faithful"}
        iSupCon's mode.
    seed : int
        Seeds the searches and the move delays.
    pm : PointMass
        The robots' dynamics.
    rng : random.Random, optional
        Draws new robots' speed factors in ``speed_range``.
    speed_range : (float, float), optional
        Speed factors of new robots, uniform; all 1 if not given.
    delay_mean : float
        Mean of the exponential delay before each move (0: none).
    id_floor : int
        Rescue and replacement robots are numbered above this.
    hand_back : bool
        The order of a robot cut off from its item or goal goes back to the caller's
        dispatcher (:meth:`take_returned`) rather than being impossible.
    say : callable, optional
        Progress messages.
    """

    def __init__(
        self, sc: Scenario, policy: str, mode: str, seed: int, pm: PointMass, *,
        rng: random.Random | None = None, speed_range: tuple[float, float] | None = None,
        delay_mean: float = 0.0, id_floor: int = 0, hand_back: bool = False,
        say: Callable[[str], None] | None = None,
    ) -> None:
        self.sc, self.policy, self.mode, self.seed, self.pm = sc, policy, mode, seed, pm
        self.delay_mean = delay_mean
        draw = rng if rng is not None else random.Random()

        def draw_speed() -> float:
            return draw.uniform(*speed_range) if speed_range else 1.0

        self.state = FleetState(sc.layout, draw_speed, id_floor, hand_back)
        """The fleet and the grid now (read it; the controller changes it)."""
        self.records = Recorder(say or (lambda msg: None))
        """The run's records so far."""
        self._paths = PathCache(sc.layout)
        self._sup: Supervisor | None = None
        self._now = 0.0
        self._stage = 0
        self._vacate: dict[Cell, Move] = {}
        """Dependency policy: cells that moves still under way at :attr:`now` leave (a cut does
        not wait for them), with those moves."""
        self._planned: tuple[tuple[Supervisor, float, int], list[Move]] | None = None
        self._active: PlanRun | None = None
        self._rest: Rest | None = None
        """The last rest (:meth:`_cut`) with each robot's timed moves, read off its schedule."""
        self._previous: tuple[Supervisor, Mapping[RobotId, list[Move]] | Reusable] | None = None
        """A plan kept in part by a recomputation, and the moves of the schedule it replaces
        that it keeps."""

    # -- reading ----------------------------------------------------------------------------
    @property
    def sup(self) -> Supervisor | None:
        """The plan in force (``None``: no plan; the robots hold or have finished)."""
        return self._sup

    @property
    def now(self) -> float:
        """Time at which every commanded move has reported (the robots' state is settled)."""
        return self._now

    @property
    def boxes(self) -> frozenset[Cell]:
        """Cells with a box known to the controller."""
        return frozenset(self.state.boxes)

    def status(self, r: RobotId) -> RobotStatus | None:
        """Robot ``r``'s status (``None`` if it was never put in play)."""
        return self.state.status(r)

    def on_grid(self, r: RobotId) -> bool:
        """Robot ``r`` stands in a grid cell now (not waiting, not delivered)."""
        return self.state.on_grid(r)

    def robots_in(self, cell: Cell) -> list[RobotId]:
        """Robots holding ``cell`` now (active, failed or parked)."""
        return self.state.robots_in(cell)

    def blocked(self) -> set[Cell]:
        """Cells no robot may enter: boxes, failed and parked robots."""
        return self.state.blocked()

    def free_at(self, r: RobotId) -> float:
        """When robot ``r``'s moves commanded so far have all reported."""
        return self.state.robots[r].free

    def busy(self) -> dict[RobotId, float]:
        """Robots whose last commanded move reports after :attr:`now`, with that time: a plan
        cut under the dependency policy does not wait for them."""
        return self.state.busy(self._now)

    def predicted_deliveries(self) -> dict[RobotId, float]:
        """When each robot of the current plan delivers, read off its schedule (computed once
        per plan and shared with execution)."""
        if self._sup is None:
            return {}
        delivery = self.sc.layout.delivery
        moves = self.planned_moves(self._sup)
        if isinstance(moves, Schedule):  # off its columns
            cols = moves.columns
            out = np.flatnonzero(cols["dst"] == delivery)
            return dict(zip((cols["event"][out] // 10).tolist(), cols["report"][out].tolist(),
                            strict=True))
        return {mv.robot: mv.report for mv in moves if mv.dst == delivery}

    def way_may_be_open(self, cut: frozenset[Cell]) -> bool:
        """Whether an order handed back with the cells ``cut`` blocked may be served again
        (:meth:`FleetState.way_may_be_open <fleet.operations.control.state.FleetState.way_may_be_open>`)."""
        return self.state.way_may_be_open(cut)

    def take_returned(self) -> list[tuple[OrderRecord, frozenset[Cell]]]:
        """The records of the orders handed back (``hand_back``) since the last call, each with
        the cells blocked when it was."""
        return self.state.take_returned()

    # -- changes ----------------------------------------------------------------------------
    def dispatch(self, tasks: list[Task], t: float, cause: str | None = None) -> list[int | None]:
        """Put tasks in play at time ``t`` (after :meth:`advance`) and recompute; the new
        orders' ids."""
        self._cut(t)
        self._stage += 1
        oids = [self.state.add_robot(task, self._now) for task in tasks]
        cause = cause or f"batch of {len(tasks)} tasks"
        self.records.say(f"t={self._now:.1f}: {cause}")
        self._sup = self._recompute(Change(self._now, cause))
        return oids

    def apply(self, ev: TimedEvent, t: float) -> None:
        """Apply a box fall, clear or failure at time ``t`` (after :meth:`advance`)."""
        self._cut(t)
        self._stage += 1
        if ev.kind == "box" and self.state.robots_in(ev.target):
            # A box due on a cell a robot holds falls as soon as the robot has left it.
            self.state.pending_falls.append(ev)
            self.records.say(f"t={self._now:.1f}: box due on {ev.target} waits for the cell "
                             "to clear")
            return
        self._change(ev, self._now)
        if ev.kind == "box" and ev.detect == "robot" and ev.target not in self.state.boxes:
            self.state.pending_box = ev

    def _change(self, ev: TimedEvent, t: float) -> None:
        change = apply_event(self.state, ev, t, self.records)
        if change is not None:
            self._sup = self._recompute(change)

    def _recompute(self, change: Change) -> Supervisor | None:
        out = recompute(self.state, change, self._sup, self._rest, paths=self._paths,
                        recorder=self.records, mode=self.mode, seed=self.seed)
        if out.sup is not None and out.reusable is not None:
            self._previous = (out.sup, out.reusable)
        return out.sup

    # -- execution --------------------------------------------------------------------------
    def advance(self, until: float = math.inf) -> None:
        """Execute the current plan; issue no command at or after ``until``.

        Box falls and detections on the way are handled (and recomputed) here. On return either
        the plan is done (``sup is None``) or the moves due before ``until`` have been
        commanded and the plan runs on unchanged (:class:`~fleet.physical.plan_run.PlanRun`):
        looking at the fleet does not cut the plan; a change does (:meth:`_cut`).
        """
        state = self.state
        while self._sup is not None:
            run = self._run()
            if run is None:
                return
            docking = {rc: state.robots[rc].task.item or 0 for rc in state.replacement_after
                       if rc in state.robots}
            detect = box_detector(run.sup, state.pending_box, state.pending_falls, docking)
            chunk, cut, trigger = run.take(until, detect)
            state.absorb(chunk, run.model_of)
            self.records.commanded(chunk)
            if run.complete:
                self._now = max(self._now, run.last_report())
                self._vacate.clear()
                self._sup = self._active = None
                return
            if trigger is None:
                if until == math.inf:  # pragma: no cover
                    raise RuntimeError("execution stopped with no change due")
                return
            self._cut(cut)
            t = self._now
            falling = [ev for ev in state.pending_falls
                       if trigger.src == ev.target and cut == trigger.report]
            if falling:
                ev = falling[0]
                state.pending_falls.remove(ev)
                self._stage += 1
                if state.robots_in(ev.target):  # pragma: no cover - its holder just left
                    state.pending_falls.append(ev)
                    continue
                if ev.detect == "robot":
                    state.pending_box = TimedEvent(t, "box", ev.target, "robot")
                    self.records.box({"cell": ev.target, "due": ev.at, "fell": t,
                                      "note": "deferred until the cell was free"})
                    if state.replan:
                        self._sup = self._recompute(Change(t, "replacement robot after a rescue"))
                else:
                    self._change(TimedEvent(t, "box", ev.target, "immediate"), t)
                continue
            docked = docking.get(trigger.robot) == trigger.dst
            if state.pending_box is not None and not docked:
                box = state.pending_box
                state.pending_box = None
                state.boxes.add(box.target)
                by = trigger
                self.records.box({"cell": box.target, "fell": box.at, "detected": t,
                                  "by": by.robot,
                                  "at_cell": by.src if by.dst == box.target else by.dst},
                                 f"t={t:.1f}: box on {box.target} detected by robot {by.robot}")
                self._stage += 1
                self._sup = self._recompute(Change(
                    t, f"box on {box.target} (detected by robot {by.robot})", box.target))
                continue
            if state.replan:  # a rescuer docked: the replacement robot it waited for joins
                self._stage += 1
                self._sup = self._recompute(Change(t, "replacement robot after a rescue"))
                continue
            # pragma: no cover - a detection always leads to one of the branches above
            raise RuntimeError("execution interrupted with no change to apply")

    def _run(self) -> PlanRun | None:
        """The execution of :attr:`sup`, started (and checked, once) if it is new; ``None``
        if the pre-execution check rejects it (the robots hold)."""
        if self._active is not None and self._active.sup is self._sup:
            return self._active
        sup = self._sup
        if sup is None or not self.plan_is_safe(sup):
            self._sup = self._active = None  # the robots hold where they are until the next change
            return None
        self._active = PlanRun(sup, self.planned_moves(sup))
        return self._active

    def _cut(self, t: float) -> None:
        """Cut the plan under execution at ``t`` for a change: :attr:`sup` becomes its rest.

        Under the rounds policy every commanded move reports first (the paper's round ends):
        :attr:`now` is the last report. Under the dependency policy :attr:`now` is ``t`` and
        the moves under way stay busy (:meth:`busy`) and go into ``_vacate``, so the next
        plan's schedule keeps each robot's and each cell's order as if this plan had run on
        (the robots are planned from the cells these moves reach).
        """
        run = self._active
        if run is None or run.sup is not self._sup or run.taken == 0:
            self._now = max(self._now, t)
            self._expire()
            return
        if self.policy == "dependency":
            self._now = max(self._now, t)
            delivery = self.sc.layout.delivery
            for mv in run.in_flight(self._now):
                if 0 < mv.src < delivery and (
                        mv.src not in self._vacate or self._vacate[mv.src].report < mv.report):
                    self._vacate[mv.src] = mv
            self._expire()
        else:
            self._now = max(self._now, t, run.last_report())
            self._vacate.clear()
        sup, timed, untaken = run.rest()
        self._sup = sup
        self._rest = Rest(sup, timed, untaken)
        self._active = None

    def _expire(self) -> None:
        now = self._now
        self._vacate = {c: mv for c, mv in self._vacate.items() if mv.report > now}

    def delay(self) -> Callable[[RobotId, int], float] | None:
        """Delays of a plan's moves (``None``: none): the ``n``-th move of robot ``r`` in the
        plan is the robot's move number ``commanded[r] + n`` of the run, and each move number
        has its own seeded draw, so a move keeps its delay when a replan keeps it."""
        if self.delay_mean <= 0:
            return None
        mean, seed = self.delay_mean, self.seed
        base = dict(self.state.commanded)

        def draw(r: RobotId, n: int) -> float:
            k = base.get(r, 0) + n
            return random.Random(hash((seed, r, k))).expovariate(1.0 / mean)

        return draw

    def planned_moves(self, sup: Supervisor) -> list[Move]:
        """The schedule of ``sup`` from now (all its moves, timed), computed once per plan and
        stage and shared by execution, detection and a world's return predictions."""
        key = (sup, self._now, self._stage)
        if self._planned is None or self._planned[0] != key:
            prev = self._previous[1] if self._previous and self._previous[0] is sup else None
            moves = schedule(sup, self.sc.layout, self.pm, policy=self.policy, t0=self._now,
                             positions=self.state.xy,
                             speed={r: rb.speed for r, rb in self.state.robots.items()},
                             delay=self.delay(), busy=self.busy(), vacate=self._vacate,
                             previous=prev)
            self._previous = None
            self._planned = (key, moves)
        return self._planned[1]

    def plan_is_safe(self, sup: Supervisor) -> bool:
        """The check before any plan is executed (:func:`~.reconfigure.safe_to_run`)."""
        return safe_to_run(self.state, sup, self.records, self._now)

    # -- results ----------------------------------------------------------------------------
    def result(self, name: str, *, check: bool = True) -> RunResult:
        """The run's records so far (call after the last :meth:`advance`)."""
        layout = self.sc.layout
        state, rec = self.state, self.records
        makespan = max((o.delivered or 0.0 for o in state.orders.values()), default=0.0)
        makespan = max([makespan] + [mv.report for mv in rec.moves])
        stuck = [r for r, rb in state.robots.items() if rb.status is RobotStatus.ACTIVE]
        res = RunResult(
            name, self.policy, self.seed, rec.moves, rec.sorted_log(), rec.recomputations,
            state.orders, sorted(state.robots), state.removed, rec.boxes, rec.failures,
            makespan, None, deadlocks=len(stuck) if self._sup is None else 0,
            rejected_plans=list(rec.rejected_plans),
        )
        if check:
            res.trajectory = check_trajectories(
                rec.moves, self.pm, res.robots, t_end=makespan, delivery=layout.delivery,
                initial=state.initial_xy, initial_cells=state.initial_cells,
                removed=state.removed, cols=layout.cols,
            )
        return res
