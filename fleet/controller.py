"""The controller of a running fleet: supervisor, execution and online reconfiguration (3.3).

The loop: compute a supervisor for the robots now in play (iSupCon from the current joint state),
execute it on the point-mass robots until the next change is due, let the moving robots finish
their current move, apply the change, rebuild the models of the robots from the cell each is in
and the part of its task it has not done, recompute, and resume. Changes:

- a *batch* of tasks: new robots in the waiting area;
- a *box* falling on an aisle cell: noticed at once (``detect: immediate``) or, as in the paper, by
  a robot that arrives next to it or is about to enter it (``detect: robot``); the cell becomes an
  obstacle. A box due on a cell that a robot holds falls when that robot has left it (a box on a
  robot is not modelled; which cell is held at a given time depends on the policy and the seed);
- a *clear*: the box is removed;
- a robot *failure*: the robot stops in its cell when its current move ends; the cell becomes an
  obstacle; a rescue robot leaves the waiting area, drives into that cell (picking the failed
  robot up) and carries it to delivery, together with its item if it had one; a failed robot
  that had not picked its item yet hands its task to a new robot from the waiting area, so no
  order is lost.

When the recomputed shortest-path models admit no supervisor (the search names robots that would
have to pass each other head-on, for example after a box reroutes one of them), the robots of the
search's uncertified core are given detour models (paths up to 4, then :data:`MAX_SLACK` events longer, never reversing) and
iSupCon runs again; only then are their tasks reported impossible. The paper keeps shortest
paths only; without detours such a box can strand robots for good.

Decisions where the paper is silent: recomputation takes no simulated time (its wall-clock time is
reported); a robot whose task becomes impossible (a box cutting the only way) is reported for that
task, drops it and leaves the grid by the nearest goal cell it can still reach, while the rest go
on; with no goal reachable it parks where it is, its cell becoming an obstacle (a robot still in
the waiting area simply does not set out); rescue and replacement robots get new robot numbers
after the largest in use, and start/leave at the start/goal cell nearest to the failed robot.
"""


from __future__ import annotations

import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fleet.automaton import (
    AT_ITEM,
    DELIVERED,
    TO_GOAL,
    GridPaths,
    RobotModel,
    build_detour_model,
    build_model,
)
from fleet.dynamics import PointMass
from fleet.errors import BudgetExceededError, NoSupervisorError, ScenarioError, UnreachableError
from fleet.executor import Execution, Move
from fleet.isupcon import isupcon, split_rounds
from fleet.records import OrderRecord, Recomputation
from fleet.scenario import Scenario, TimedEvent
from fleet.supervisor import Supervisor
from fleet.types import Cell, RobotId, Task

__all__ = ["MAX_SLACK", "SLACK_STEP", "RECOMPUTE_STATES", "RECOMPUTE_SECONDS", "Controller"]

MAX_SLACK = 8
SLACK_STEP = 4
"""Detour allowance added per failed attempt: more freedom makes certification easier."""
RECOMPUTE_STATES = 200_000
RECOMPUTE_SECONDS = 1.0
"""Search budget of one online recomputation attempt (states and seconds)."""
"""Largest detour (extra events) given to robots that shortest paths cannot get past."""


@dataclass
class _Robot:
    task: Task
    cell: Cell = 0
    phase: int = 0
    status: str = "active"  # active, delivered, failed, parked, waiting-impossible
    speed: float = 1.0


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
    orders: dict[RobotId, OrderRecord] = field(default_factory=dict)
    moves: list[Move] = field(default_factory=list)
    log: list[tuple[float, RobotId, str, int, Cell, Cell]] = field(default_factory=list)
    recomputations: list[Recomputation] = field(default_factory=list)
    removed: dict[RobotId, float] = field(default_factory=dict)
    box_log: list[dict[str, object]] = field(default_factory=list)
    failure_log: list[dict[str, object]] = field(default_factory=list)
    rescuer_of: dict[RobotId, RobotId] = field(default_factory=dict)  # rescuer -> failed robot
    slack: dict[RobotId, int] = field(default_factory=dict)  # detour allowance per robot
    rng: random.Random = field(default_factory=random.Random)
    speed_range: tuple[float, float] | None = None
    delay_mean: float = 0.0

    # -- robots -----------------------------------------------------------------------------
    def add_robot(self, task: Task, t: float, note: str = "") -> None:
        if task.robot in self.robots:
            raise ScenarioError(f"robot id {task.robot} is already in use")
        spd = self.rng.uniform(*self.speed_range) if self.speed_range else 1.0
        self.robots[task.robot] = _Robot(task, cell=task.position or 0, speed=spd)
        if not task.rescue:
            self.orders[task.robot] = OrderRecord(
                task.robot, task.start, task.item, task.goal, dispatched=t, note=note
            )

    def next_id(self) -> RobotId:
        return max(self.robots, default=0) + 1

    def robots_in(self, cell: Cell) -> list[RobotId]:
        """Robots holding ``cell`` now (active, failed or parked)."""
        return [r for r, rb in self.robots.items()
                if rb.cell == cell and rb.status not in ("delivered", "waiting-impossible")]

    def blocked(self) -> set[Cell]:
        out = set(self.boxes) | set(self.failed_cells.values())
        out |= {self.robots[r].cell for r in self.parked}
        return out

    def current_task(self, r: RobotId) -> Task:
        rb = self.robots[r]
        t = rb.task
        on = 0 < rb.cell < self.sc.layout.delivery
        carrying = rb.phase >= TO_GOAL or (t.rescue and rb.phase >= AT_ITEM)
        return Task(
            t.robot, t.start, t.goal, item=t.item, position=rb.cell if on else None,
            carrying=carrying and on, rescue=t.rescue,
        )

    def delay(self, stage: int) -> Callable[[RobotId, int], float]:
        if self.delay_mean <= 0:
            return lambda r, p: 0.0
        mean = self.delay_mean

        def draw(r: RobotId, p: int) -> float:
            return random.Random(hash((self.seed, stage, r, p))).expovariate(1.0 / mean)

        return draw

    # -- supervisor -------------------------------------------------------------------------
    def recompute(self, t: float, cause: str, affected_cell: Cell | None = None) -> Supervisor | None:
        layout = self.sc.layout
        old_cells: dict[RobotId, set[Cell]] = {}
        spent = 0.0
        attempts: list[str] = []
        while True:
            blocked = self.blocked()
            paths = GridPaths(layout, blocked)
            models: list[RobotModel] = []
            changed = False
            for r in sorted(self.robots):
                rb = self.robots[r]
                if rb.status != "active":
                    continue
                task = self.current_task(r)
                try:
                    if self.slack.get(r, 0) > 0:
                        m = build_detour_model(layout, task, blocked=blocked, slack=self.slack[r])
                    else:
                        m = build_model(
                            layout, task, blocked=paths.blocked if not task.rescue else blocked,
                            paths=None if task.rescue else paths,
                        )
                except UnreachableError as exc:
                    if not self._abandon(r, t, paths, f"impossible after {cause}: {exc}"):
                        self._give_up(r, t, f"impossible after {cause}: {exc}")
                    changed = True
                    break
                models.append(m)
                old_cells[r] = m.cell_set()
            if changed:
                continue
            if not models:
                return None
            t0 = time.perf_counter()
            try:
                sup = isupcon(models, mode=self.mode, seed=self.seed, max_states=RECOMPUTE_STATES,
                              time_limit=RECOMPUTE_SECONDS)
            except (NoSupervisorError, BudgetExceededError) as exc:
                kind = "no supervisor" if isinstance(exc, NoSupervisorError) else "budget"
                spent += time.perf_counter() - t0
                attempts.append(f"{kind}: {exc}")
                named = exc.robots or tuple(m.robot for m in models)
                core = tuple(getattr(exc, "core", ())) or named
                if any(self.slack.get(r, 0) < MAX_SLACK for r in core):
                    # Shortest paths cannot get these robots past each other: allow the whole
                    # uncertified core detours (escalating), then retry.
                    for r in core:
                        self.slack[r] = min(self.slack.get(r, 0) + SLACK_STEP, MAX_SLACK)
                    continue
                self.recomputations.append(Recomputation(
                    t, cause, len(models), tuple(named), 0, 0, spent, attempts[-1],
                ))
                spent, attempts = 0.0, []
                for r in named:
                    self._give_up(r, t, f"{kind} after {cause}")
                continue
            dt = spent + time.perf_counter() - t0
            affected = tuple(
                m.robot for m in models if affected_cell is not None and affected_cell in m.cell_set()
            )
            outcome = "ok" if not attempts else (
                f"ok with detours (slack up to {max(self.slack.values())}) after: {attempts[0]}"
            )
            self.recomputations.append(Recomputation(
                t, cause, len(models), affected, sup.num_states, sup.makespan_rounds, dt, outcome,
            ))
            return sup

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
        order = self.orders.get(r)
        if order is not None and order.status == "open":
            order.status, order.note = "impossible", f"{note}; the robot leaves by goal {g}"
        return True

    def _give_up(self, r: RobotId, t: float, note: str) -> None:
        rb = self.robots[r]
        on = 0 < rb.cell < self.sc.layout.delivery
        rb.status = "parked" if on else "waiting-impossible"
        if on:
            self.parked.add(r)
        order = self.orders.get(r) or self.orders.get(self.rescuer_of.get(r, -1))
        if order is not None and order.status == "open":
            order.status, order.note = "impossible", note

    # -- execution results ------------------------------------------------------------------
    def absorb(self, sup: Supervisor, ex: Execution) -> None:
        layout = self.sc.layout
        index = {m.robot: i for i, m in enumerate(sup.models)}
        state = list(sup.initial)
        for mv in ex.moves:
            i = index[mv.robot]
            m = sup.models[i]
            before = m.phases[state[i]]
            state[i] = dict(m.succ[state[i]])[mv.event]
            after = m.phases[state[i]]
            rb = self.robots[mv.robot]
            rb.cell, rb.phase = mv.dst, after
            order = self.orders.get(mv.robot)
            picked = before < AT_ITEM <= after or (before < TO_GOAL <= after < DELIVERED)
            if order and order.item is not None and order.picked is None and picked:
                order.picked = mv.report
            if mv.robot in self.rescuer_of and mv.dst == rb.task.item:
                # The rescuer docks with the failed robot: from the start of this move the
                # failed robot is the rescuer's load, no longer a separate body on the grid.
                failed = self.rescuer_of[mv.robot]
                self.removed[failed] = mv.start
                self.failed_cells.pop(failed, None)
            if mv.dst == layout.delivery:
                rb.status = "delivered"
                self.removed.setdefault(mv.robot, mv.report)
                for o in self._orders_carried_by(mv.robot):
                    o.delivered, o.status = mv.report, "delivered"
        self.xy.update(ex.positions)
        self.moves += ex.moves
        self.log += ex.log

    def _orders_carried_by(self, r: RobotId) -> list[OrderRecord]:
        out = []
        if r in self.orders:
            out.append(self.orders[r])
        failed = self.rescuer_of.get(r)
        if failed is not None and failed in self.orders and self.orders[failed].status == "carried":
            out.append(self.orders[failed])
        return [o for o in out if o.status in ("open", "carried")]


def _nearest(cells: list[Cell], layout_cols: int, target: Cell) -> Cell:
    tc = (target - 1) % layout_cols
    return min(cells, key=lambda c: (abs((c - 1) % layout_cols - tc), c))


def _rest(sup: Supervisor, ex: Execution, policy: str) -> Supervisor:
    """The part of the plan not yet executed, from the state the robots are in now.

    The executed moves are closed under the execution's dependencies (a robot's own order, and
    each cell's order of occupants), so the remaining events in plan order are a collision-free
    plan from the current state; under the rounds policy they are whole rounds.
    """
    done = {mv.index for mv in ex.moves}
    plan = [e for p, e in enumerate(sup.plan) if p not in done]
    if policy == "rounds":
        k, rounds = 0, []
        for n in sup.rounds:
            if k >= len(done):
                rounds.append(n)
            k += n
    else:
        rounds = split_rounds(sup.models, plan)
    return Supervisor.from_plan(sup.models, ex.state, plan, rounds, sup.stats)


def _parked_forever(w: Controller, end: float) -> dict[RobotId, float]:
    out = dict(w.removed)
    for r, rb in w.robots.items():
        if rb.status == "delivered":
            out.pop(r, None)  # sampled as off the grid after its delivery move
    return out


def _combined_detector(
    sup: Supervisor, box: TimedEvent | None, falls: list[TimedEvent]
) -> Callable[[Move], float | None] | None:
    """Interrupt when a robot notices the fallen box, or leaves a cell a box is due on."""
    if box is None and not falls:
        return None
    seen = _detector(sup, box) if box is not None else None
    due = {ev.target for ev in falls}

    def detect(mv: Move) -> float | None:
        times = []
        if seen is not None and (x := seen(mv)) is not None:
            times.append(x)
        if mv.src in due:
            times.append(mv.report)
        return min(times, default=None)

    return detect


def _detector(sup: Supervisor, box: TimedEvent) -> Callable[[Move], float | None]:
    """A robot notices the box on reaching the cell before it on its own route (the paper's
    robot travelling to 44, above 54), or when it is about to enter the box cell."""
    before: dict[RobotId, set[Cell]] = {}
    for m in sup.models:
        before[m.robot] = {
            m.cells[s] for s, _, t in m.transitions() if m.cells[t] == box.target
        }

    def detect(mv: Move) -> float | None:
        if mv.dst == box.target and mv.report > box.at:
            return max(mv.command, box.at)
        if mv.dst in before[mv.robot] and mv.report >= box.at:
            return mv.report
        return None

    return detect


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
    if rb.status != "active" or not (0 < rb.cell < lay.delivery):
        w.failure_log.append({"robot": r, "time": t, "cell": rb.cell, "note": "not on the grid"})
        return sup
    rb.status = "failed"
    cell = rb.cell
    w.failed_cells[r] = cell
    order = w.orders.get(r)
    carrying = w.current_task(r).carrying
    rescuer = w.next_id()
    start = _nearest(lay.allowed_starts(), lay.cols, cell)
    goal = _nearest(lay.allowed_goals(), lay.cols, cell)
    w.add_robot(Task(rescuer, start, goal, item=cell, rescue=True), t)
    w.rescuer_of[rescuer] = r
    note: dict[str, object] = {"robot": r, "time": t, "cell": cell, "rescuer": rescuer}
    if order is not None and order.status == "open":
        if carrying:
            order.status, order.note = "carried", f"carried out by rescue robot {rescuer}"
        else:
            replacement = w.next_id()
            w.add_robot(Task(replacement, order.start, order.goal, item=order.item), t,
                        note=f"reassigned from failed robot {r}")
            order.status, order.note = "reassigned", f"reassigned to robot {replacement}"
            note["replacement"] = replacement
    w.failure_log.append(note)
    say(f"t={t:.1f}: robot {r} failed in cell {cell}; rescue robot {rescuer}")
    return w.recompute(t, f"robot {r} failed in cell {cell}", cell)
