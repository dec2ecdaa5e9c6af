"""The controller's plans executed by the robots' reports: the paper's command/report loop (3.2).

:class:`LiveFleet` is the scheduling service's core, with no network in it: orders, boxes, clears,
failures and the robots' reports go in (:meth:`LiveFleet.step`), commands come out. It keeps
the controller's fleet state (:class:`~fleet.operations.control.state.FleetState`) and
reconfigures exactly as a simulated run does: every change is applied by the controller's
functions (:func:`~fleet.operations.control.changes.apply_event`) and followed by
:func:`~fleet.operations.control.reconfigure.recompute` from the current state, with the rest
of the plan in force; every plan is checked by the independent verifier before a robot is
commanded (:func:`~fleet.operations.control.reconfigure.check_plan`).

When a robot may move (the dependency policy, driven by reports instead of predicted times): a
robot is commanded the next event of the plan once its previous command has been reported and
the plan's previous occupant of the target cell has reported leaving it (its *lead*,
:func:`~fleet.physical.dependency.cell_leads`). Moves commanded under an earlier plan that have
not reported yet are *in flight*: the new plan is computed from the cells they reach (as the
controller's cut does), and its first move into the cell such a move leaves waits for that
report. So the commands issued at any time are closed under the plan's order, whatever the
robots' speeds and delays: the cells they hold are those of a prefix of a verified
collision-free plan.

Before a dispatch is recomputed for, the engine commits a horizon: each moving robot whose
next move waits only for its own report is given that move as *held*
(:mod:`fleet.service.horizon`), released at its report whatever plan is then in force; the new
plan starts from the cells the held moves reach. So the service can command the robots that
report while the new plan is computed (:meth:`LiveFleet.run` beside
:meth:`LiveFleet.take_reports`; :mod:`fleet.service.server`).

Decisions where the issue is silent: orders are dispatched first in, first out to the idle
robots of the fleet (lowest number first), entering at the start cell nearest to the item and
leaving at the goal cell nearest to it (:class:`~fleet.operations.stations.Stations`), unless
the order names them; an order whose way the known boxes cut waits for a clear, and one whose
robot a box or a failed robot cuts off on its way goes back to the queue (the robot leaves by a
goal it can reach), held until a cell blocked then is free, as in a world; a box is known
once reported (``detect: immediate``) and falls on a cell a robot holds only once the robot has
left it; a robot fails in the cell it stands in, so the failure of a moving robot takes effect
at its report (a robot may also report its own failure with the report of its last move). Rescue and
replacement robots are numbered above the fleet (:meth:`LiveFleet.wanted` lists the robots the
service commands, for the clients that drive them). A robot is idle again once it has reported
leaving the grid at its goal (a world's return time is the robot's own affair), and a robot
waits for its lead's report, not for its start: the report is the only signal a robot gives
(the simulated dependency policy also lets a robot follow a leader moving the same way).
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from fleet.config.scenario import Scenario, TimedEvent
from fleet.errors import RequestError
from fleet.models.tasks import pickable_items
from fleet.operations.control.changes import apply_event
from fleet.operations.control.incremental import Rest
from fleet.operations.control.reconfigure import Change, recompute, safe_to_run
from fleet.operations.control.recorder import Recorder
from fleet.operations.control.remodel import PathCache
from fleet.operations.control.state import OFF, FleetState, RobotStatus
from fleet.operations.stations import Stations
from fleet.physical.moves import Move, Point, waypoint
from fleet.service.execution import ReportedPlan
from fleet.service.horizon import HeldMove, give_up, hold_next_moves
from fleet.service.messages import (
    Command,
    Cycle,
    EventRequest,
    OrderRequest,
    QueueState,
    Report,
    report_is_new,
)
from fleet.supervision.supervisor import Supervisor
from fleet.types import Cell, RobotId, Task

__all__ = ["LiveFleet", "Recomputing"]


@dataclass
class Recomputing:
    """A recomputation prepared by :meth:`LiveFleet.step` and computed by
    :meth:`LiveFleet.run`: the change, the rest of the plan in force, and once run the new
    plan, checked and walked for execution (``None``: none, or it failed the check: the robots
    hold), and the seconds the search took."""

    change: Change
    prev: Supervisor | None
    rest: Rest | None
    held: tuple[RobotId, ...] = ()
    """The robots given held moves just before."""
    plan: ReportedPlan | None = None
    seconds: float = 0.0


class LiveFleet:
    """A fleet commanded by its robots' reports.

    Parameters
    ----------
    sc
        The layout (its dynamics give the waypoints' meaning; the robots run them).
    fleet
        Robots 1..``fleet`` take orders; rescue and replacement robots are numbered above.
    mode
        iSupCon's mode (as ``fleet run --mode``).
    seed
        Seeds the searches and the start/goal draws on maps without shelves.
    window
        The dispatcher's batching window (service time units; the world's
        ``batching_window``): queued orders are dispatched this long after the change that
        woke the dispatcher, all at once, as one recomputation.
    speed
        Each robot's speed factor, as its client runs it (1 if not given).
    say
        Progress messages.
    """

    def __init__(self, sc: Scenario, fleet: int, *, mode: str = "default", seed: int = 0,
                 window: float = 0.0, speed: Callable[[RobotId], float] = lambda r: 1.0,
                 say: Callable[[str], None] | None = None) -> None:
        self.sc, self.fleet, self.mode, self.seed = sc, fleet, mode, seed
        self.window = window
        self.due: float | None = None
        """When the queued orders are dispatched next (``window`` after the first change that
        can dispatch one: an order, a robot back, a clear), ``None``: not due."""
        self.speed = speed
        self.state = FleetState(sc.layout, lambda: 1.0, id_floor=fleet, hand_back=True)
        self.records = Recorder(say or (lambda msg: None))
        self.stations = Stations(sc.layout)
        self.items = frozenset(pickable_items(sc.layout)) if sc.layout.shelf_cells() else frozenset()
        self.queue: list[OrderRequest] = []
        self.held: set[int] = set()
        self.fleet_order: dict[int, int] = {}
        """Service order id -> the controller's order id (once dispatched)."""
        self.requests: dict[int, OrderRequest] = {}
        """Service order id -> the order as accepted, while dispatched (to queue it again)."""
        self.cut: dict[int, frozenset[Cell]] = {}
        """Service orders handed back when their robot's way was cut (the controller's
        ``hand_back``), queued again, with the cells blocked then: each is held until one of
        them is free."""
        self.service_order: dict[int, int] = {}
        """The other way round."""
        self.in_flight: dict[RobotId, tuple[Command, Move, ReportedPlan | None]] = {}
        """Commands issued and not reported yet, with their moves and plans."""
        self.held_moves: dict[RobotId, HeldMove] = {}
        """Moves committed behind a move in flight, released at its report."""
        self.issued: dict[RobotId, int] = {}
        """The last command number issued to each robot."""
        self.last_seq: dict[RobotId, int] = {}
        """The last command number each robot reported."""
        self.moves: list[Move] = []
        """Moves reported since the last :meth:`take_moves`, with their service times (the
        engine keeps no history of moves: its memory stays bounded over a day)."""
        self._paths = PathCache(sc.layout)
        self._aisles = frozenset(sc.layout.aisle_cells())
        self._rng = random.Random(f"{seed}:dispatch")
        self._plan: ReportedPlan | None = None
        self._vacate: dict[Cell, RobotId] = {}
        """Cells left by moves in flight from an earlier plan -> the robot leaving."""
        self._replan_on: set[tuple[RobotId, int]] = set()
        self._fix: dict[tuple[RobotId, int], tuple[int, str]] = {}
        self._fail_on_report: set[RobotId] = set()
        self._boxes_due: list[Cell] = []
        self._free: tuple[frozenset[Cell], Sequence[Cell], Sequence[Cell]] | None = None
        self._released: list[Command] = []
        """Held moves released by the reports of the cycle under way."""
        self._failing_meanwhile: set[RobotId] = set()
        """Robots a failure event names that arrived while a job runs (:meth:`take_reports`)."""
        self.timed_orders: set[int] = set()
        """Orders whose pick or delivery time a report set (the service journals them and
        clears this)."""
        self._journal_all = False
        """A command released a replacement robot: the cycle changed robots it does not name."""

    # -- reading ----------------------------------------------------------------------------
    @property
    def sup(self) -> Supervisor | None:
        """The plan in force (``None``: none; the robots hold or have finished)."""
        return self._plan.sup if self._plan is not None else None

    def idle(self) -> list[RobotId]:
        """Robots of the fleet in the waiting area with no order, in number order."""
        return list(self._idle())

    def _idle(self) -> Iterator[RobotId]:
        st = self.state
        return (r for r in range(1, self.fleet + 1)
                if r not in st.robots or st.robots[r].status in OFF)

    def wanted(self) -> list[RobotId]:
        """Robots beyond the fleet (rescue, replacement) that the service has put in play."""
        return sorted(r for r, rb in self.state.robots.items()
                      if r > self.fleet and rb.status is RobotStatus.ACTIVE)

    def robots_view(self, to: Mapping[RobotId, Point]) -> dict[RobotId, dict[str, Any]]:
        """Each robot as ``GET /api/state`` shows it: its status, ``cell`` (of its last
        command: it may still be on its way there), ``x``, ``y`` (where it last reported),
        ``to`` (the point of its command in flight, from ``to``) and order. A failed robot
        its rescuer has carried off is no body any more: no cell nor point, and ``removed``
        says when (it had stayed in its old cell, beside the robots passing there)."""
        st = self.state
        out = {}
        for r, rb in list(st.robots.items()):
            gone = st.removed.get(r)
            xy = None if gone is not None else st.xy.get(r)
            aim = to.get(r)
            out[r] = {"robot": r, "status": rb.status.value,
                      "cell": None if gone is not None else rb.cell,
                      "x": xy[0] if xy else None, "y": xy[1] if xy else None,
                      "to": list(aim) if aim else None, "order": rb.order, "removed": gone}
        return out

    def position(self, r: RobotId) -> Point | None:
        """Where robot ``r`` last reported being (``None``: waiting area or never moved)."""
        return self.state.xy.get(r)

    def order_status(self, oid: int) -> dict[str, object]:
        """The status of service order ``oid`` (raises :class:`RequestError` 404 if unknown)."""
        fo = self.fleet_order.get(oid)
        if fo is None:
            for q in self.queue:
                if q.order == oid:
                    held = oid in self.held
                    return {"order": oid, "status": (QueueState.HELD if held
                                                     else QueueState.QUEUED).value,
                            "item": q.item, "arrival": q.arrival,
                            "note": self._held_note(oid) if held else ""}
            raise RequestError(404, f"no order {oid}")
        o = self.state.orders[fo]
        return {"order": oid, "status": o.status.value, "robot": o.robot, "item": o.item,
                "start": o.start, "goal": o.goal, "dispatched": o.dispatched,
                "picked": o.picked, "delivered": o.delivered, "note": o.note}

    def _held_note(self, oid: int) -> str:
        """Why queued order ``oid`` is held (its status's ``note``, as dispatched ones have)."""
        cut = self.cut.get(oid)
        if cut is not None:
            cells = ", ".join(str(c) for c in sorted(cut)[:8]) + (", ..." if len(cut) > 8 else "")
            return (f"handed back: its robot was cut off on its way; waits until one of the "
                    f"cells blocked then is free ({cells})")
        return "waits for a clear: the known boxes cut its way"

    def take_moves(self) -> list[Move]:
        """The moves reported since the last call (for the journal, the trajectory checker)."""
        out, self.moves = self.moves, []
        return out

    # -- saved and restored state (:mod:`fleet.service.snapshot`) ---------------------------
    def boxes_due(self) -> list[Cell]:
        """Boxes reported on held cells, to fall once the cells are free."""
        return list(self._boxes_due)

    def failing(self) -> list[RobotId]:
        """Moving robots whose failure takes effect at their report."""
        return sorted(self._fail_on_report)

    def pending_on(self, r: RobotId) -> dict[str, Any] | None:
        """What robot ``r``'s report of its command in flight will do besides (order times
        to set, a replan after a rescuer's docking)."""
        got = self.in_flight.get(r)
        if got is None:
            return None
        key = (r, got[0].seq)
        fix = self._fix.get(key)
        return {"fix": list(fix) if fix else None, "replan": key in self._replan_on}

    def resume_flight(self, cmd: Command, mv: Move, pending: Mapping[str, Any] | None) -> None:
        """Restore a command in flight (no plan: its report releases the cell it leaves)."""
        self.in_flight[cmd.robot] = (cmd, mv, None)
        key = (cmd.robot, cmd.seq)
        if pending and pending.get("fix"):
            oid, what = pending["fix"]
            self._fix[key] = (int(oid), str(what))
        if pending and pending.get("replan"):
            self._replan_on.add(key)

    def resume_held(self, r: RobotId, mv: Move, before: Sequence[int]) -> None:
        """Restore a held move (recorded in the fleet state already) behind robot ``r``'s move
        in flight."""
        cell, phase, heading, commanded = (int(x) for x in before)
        self.held_moves[r] = HeldMove(mv, None, (cell, phase, heading, commanded))

    def resume_pending(self, boxes_due: Sequence[Cell], failing: Sequence[RobotId]) -> None:
        self._boxes_due = list(boxes_due)
        self._fail_on_report = set(failing)

    # -- validation (before an input is journaled) ------------------------------------------
    def check_order(self, item: Cell | None, start: Cell | None, goal: Cell | None) -> None:
        """Raise :class:`RequestError` (422) if the order does not fit the layout."""
        if item is None and self.items:
            raise RequestError(422, "an order needs an item (a shelf cell) on this layout")
        if item is not None and item not in self.items:
            raise RequestError(422, f"item {item} is not a pickable shelf cell")
        if start is not None and start not in self.stations.starts:
            raise RequestError(422, f"start {start} is not an allowed start cell")
        if goal is not None and goal not in self.stations.goals:
            raise RequestError(422, f"goal {goal} is not an allowed goal cell")

    def check_event(self, kind: str, target: int) -> None:
        """Raise :class:`RequestError` if the box, clear or failure does not fit: a box or clear
        off the aisles (422), a failure of a robot not in play (409)."""
        if kind in ("box", "clear"):
            if target not in self._aisles:
                raise RequestError(422, f"cell {target} is not an aisle cell")
            return
        if target > self.fleet:
            raise RequestError(409, f"robot {target} is not in the fleet: only the fleet's "
                                    f"robots 1..{self.fleet} fail in the model")
        rb = self.state.robots.get(target)
        if rb is None or rb.status is not RobotStatus.ACTIVE:
            raise RequestError(409, f"robot {target} is not active")

    def check_report(self, rep: Report) -> bool:
        """Whether ``rep`` is new (``False``: a repeat of a report already taken); raises
        :class:`RequestError` 409 for a command the robot was not given."""
        got = self.in_flight.get(rep.robot)
        return report_is_new(rep.robot, rep.seq, got[0].seq if got else None,
                             self.last_seq.get(rep.robot, 0))

    # -- the loop ---------------------------------------------------------------------------
    def step(self, inputs: Sequence[OrderRequest | EventRequest | Report], now: float,
             cause: str | None = None, *, defer: bool = False) -> Cycle:
        """Apply ``inputs`` in order at service time ``now``, recompute where a change asks for
        it (and in any case with ``cause``, such as a restart), and issue every command the
        reports allow.

        A failure of a moving robot takes effect at its report (it fails in the cell it
        reaches); a box on a cell a robot holds falls once the robot has left it. A dispatch
        first commands what the plan in force allows now and commits the horizon (see the
        module); with ``defer`` its recomputation is not run but returned (:attr:`Cycle.job`:
        :meth:`run` it, meanwhile :meth:`take_reports`, then :meth:`finish`)."""
        out = Cycle()
        replan = False
        for inp in inputs:
            if isinstance(inp, Report):
                replan |= self._reported(inp, now)
                if inp.failed:
                    self._fail_on_report.add(inp.robot)
                if inp.robot in self._fail_on_report and inp.robot not in self.in_flight:
                    self._fail_on_report.discard(inp.robot)
                    if self._change(EventRequest("failure", inp.robot), now, out):
                        replan = False
            elif isinstance(inp, OrderRequest):
                self.queue.append(inp)
            elif inp.kind == "failure" and inp.target in self.in_flight:
                self._fail_on_report.add(inp.target)
            elif inp.kind == "box" and self._held(inp.target):
                self._boxes_due.append(inp.target)
            else:
                if self._change(inp, now, out):
                    replan = False
        for cell in [c for c in self._boxes_due if not self._held(c)]:
            self._boxes_due.remove(cell)
            if self._change(EventRequest("box", cell), now, out):
                replan = False
        if self.due is None and self.queue and next(self._idle(), None) is not None:
            self.due = now + self.window
        dispatched: list[RobotId] = []
        if self.due is not None and now >= self.due:
            self.due = None
            dispatched = self._dispatch(now)
        early: list[Command] = []
        if dispatched:
            early = self._release(now)
            job = self._prepare(Change(now, f"dispatch of {len(dispatched)} orders"),
                                held=self._commit_horizon(now))
            if defer:
                out.job = job
            else:
                self.run(job)
                self._installed(job, out)
        elif replan or (cause is not None and not out.recomputations):
            self._recompute(Change(now, cause or "replacement robot after a rescue"), out)
        released, self._released = self._released, []
        out.commands = released + early + (self._release(now) if out.job is None else [])
        if out.recomputations or self._journal_all:
            out.robots = None
            self._journal_all = False
        elif out.robots is not None:
            out.robots.update(x.robot for x in inputs if isinstance(x, Report))
            out.robots.update(c.robot for c in out.commands)
            if out.job is not None:  # (the robots dispatched and those given held moves)
                out.robots.update(dispatched, out.job.held)
        return out

    def is_quick(self, inputs: Sequence[OrderRequest | EventRequest | Report], now: float,
                 cause: str | None = None) -> bool:
        """Whether :meth:`step` on these arguments surely neither recomputes nor dispatches (a
        cycle of reports and orders that costs microseconds: the service runs it without a
        hand-over to a worker thread). Conservative: ``False`` may still be quick."""
        if cause is not None or self._boxes_due:
            return False
        if self.due is not None and now >= self.due:
            return False
        orders = bool(self.queue)
        for x in inputs:
            if isinstance(x, EventRequest):
                return False
            if isinstance(x, OrderRequest):
                orders = True
            elif x.failed or x.robot in self._fail_on_report or (x.robot, x.seq) in self._replan_on:
                return False
        return not (orders and self.due is None and self.window <= 0)

    def _held(self, cell: Cell) -> bool:
        """Whether a robot stands in ``cell`` or moves into or out of it."""
        return bool(self.state.robots_in(cell)) or any(
            cell in (c.src, c.dst) for c, _, _ in self.in_flight.values())

    def _change(self, ev: EventRequest, now: float, out: Cycle) -> bool:
        """Apply a box, clear or failure now; whether it was recomputed for."""
        if ev.kind == "failure":
            rb = self.state.robots.get(ev.target)
            if ev.target > self.fleet or rb is None or rb.status is not RobotStatus.ACTIVE:
                # (only the fleet's robots fail in the model, as check_event says; one
                # delivered or failed meanwhile: nothing to do)
                return False
        change = apply_event(self.state, TimedEvent(now, ev.kind, ev.target, "immediate"),
                             now, self.records)
        if change is None:
            return False
        self._recompute(change, out)
        return True

    def _dispatch(self, now: float) -> list[RobotId]:
        """Give queued orders to idle robots; the robots dispatched."""
        idle = self.idle()
        tasks = []
        keep: list[OrderRequest] = []
        boxes = self.state.boxes
        for q in self.queue:
            if not idle:
                keep.append(q)
                continue
            if (q.item is not None and self.stations.held_by_boxes(q.item, boxes)) or (
                    q.order in self.cut and not self.state.way_may_be_open(self.cut[q.order])):
                # (its shelf cut off by boxes, or handed back and every cell that cut its
                # robot off still blocked: it would be cut off again)
                self.held.add(q.order)
                keep.append(q)
                continue
            self.held.discard(q.order)
            self.cut.pop(q.order, None)
            r = idle.pop(0)
            start, goal = self._ends(q)
            fo = self.state.add_robot(Task(r, start, goal, item=q.item), now)
            self.state.robots[r].speed = self.speed(r)
            if fo is not None:
                self.fleet_order[q.order] = fo
                self.service_order[fo] = q.order
                self.requests[q.order] = q
            tasks.append(r)
        self.queue = keep
        return tasks

    def _ends(self, q: OrderRequest) -> tuple[Cell, Cell]:
        if q.item is not None:
            s, g = self.stations.ends(q.item)
            return q.start or s, q.goal or g
        starts, goals = self._free_ends()
        return q.start or self._rng.choice(starts), q.goal or self._rng.choice(goals)

    def _free_ends(self) -> tuple[Sequence[Cell], Sequence[Cell]]:
        """The start and goal cells not blocked (all if every one is), kept while the blocked
        cells are the same (on a map without shelves every aisle cell is both: thousands)."""
        blocked = frozenset(self.state.blocked())
        if self._free is None or self._free[0] != blocked:
            st = self.stations
            self._free = (blocked, [c for c in st.starts if c not in blocked] or st.starts,
                          [c for c in st.goals if c not in blocked] or st.goals)
        return self._free[1], self._free[2]

    def _recompute(self, change: Change, out: Cycle) -> None:
        """Recompute from the state now, with the rest of the plan in force (as the controller
        does at a cut: the moves in flight count as made)."""
        job = self._prepare(change)
        self.run(job)
        self._installed(job, out)

    def _prepare(self, change: Change, held: Sequence[RobotId] = ()) -> Recomputing:
        prev: Supervisor | None = None
        rest: Rest | None = None
        if self._plan is not None:
            sup, timed, untaken = self._plan.rest()
            prev, rest = sup, Rest(sup, timed, untaken)
        return Recomputing(change, prev, rest, tuple(held))

    def run(self, job: Recomputing) -> None:
        """Compute ``job``'s plan, check it with the verifier and walk it for execution
        (:meth:`step` with ``defer``). It reads and changes the fleet state and reads the plan
        in force, but nothing :meth:`take_reports` changes, so the two may run at once (in two
        threads); nothing else may meanwhile."""
        t0 = time.perf_counter()
        res = recompute(self.state, job.change, job.prev, job.rest, paths=self._paths,
                        recorder=self.records, mode=self.mode, seed=self.seed)
        job.seconds = time.perf_counter() - t0
        if res.sup is not None and safe_to_run(self.state, res.sup, self.records,
                                               job.change.time):
            job.plan = ReportedPlan.of(res.sup, self.sc.layout.delivery, self._plan)

    def _installed(self, job: Recomputing, out: Cycle) -> None:
        out.seconds.append(job.seconds)
        out.recomputations += 1
        self._install(job.plan)
        self._take_returned()

    def _take_returned(self) -> None:
        """Queue again, in arrival order, the orders the recomputation handed back (their
        robots were cut off on their way and leave by a goal they can reach)."""
        back = self.state.take_returned()
        for rec, cut in back:
            so = self.service_order.pop(rec.order, None)
            if so is None:
                continue
            del self.fleet_order[so]
            self.queue.append(self.requests.pop(so))
            self.cut[so] = cut
        if back:
            self.queue.sort(key=lambda q: q.order)

    def take_reports(self, inputs: Sequence[OrderRequest | EventRequest | Report], now: float
                     ) -> tuple[list[Command], list[OrderRequest | EventRequest | Report]]:
        """While a job is run: take the reports among ``inputs`` that release a held move
        (those of the move a robot's held move waits for, with no failure: none of a robot
        that a failure event among ``inputs`` or the inputs left since the job began names);
        the commands released, and the inputs left, in order, to wait for :meth:`finish`."""
        self._failing_meanwhile.update(
            x.target for x in inputs if isinstance(x, EventRequest) and x.kind == "failure")
        left: list[OrderRequest | EventRequest | Report] = []
        for x in inputs:
            got = self.in_flight.get(x.robot) if isinstance(x, Report) else None
            if (isinstance(x, Report) and x.robot in self.held_moves and got is not None
                    and got[0].seq == x.seq and not x.failed
                    and x.robot not in self._fail_on_report
                    and x.robot not in self._failing_meanwhile
                    and (x.robot, x.seq) not in self._replan_on):
                self._reported(x, now)
            else:
                left.append(x)
        released, self._released = self._released, []
        return released, left

    def finish(self, job: Recomputing, inputs: Sequence[OrderRequest | EventRequest | Report],
               now: float) -> Cycle:
        """Install ``job``'s plan (once :meth:`run`), then :meth:`step` (with ``defer``) on the
        inputs that arrived meanwhile and were not taken."""
        out = Cycle()
        self._installed(job, out)
        self._failing_meanwhile.clear()
        cyc = self.step(inputs, now, defer=True)
        cyc.recomputations += out.recomputations
        cyc.seconds = out.seconds + cyc.seconds
        cyc.robots = None
        return cyc

    def _install(self, plan: ReportedPlan | None) -> None:
        self._plan = plan
        if plan is None:
            return  # the robots hold where they are until the next change
        delivery = self.sc.layout.delivery
        self._vacate = {c.src: r for r, (c, _, _) in self.in_flight.items()
                        if 0 < c.src < delivery}
        self._vacate.update((h.move.src, r) for r, h in self.held_moves.items())

    def _commit_horizon(self, now: float) -> list[RobotId]:
        """Hold the next moves that wait only for their robots' own reports
        (:func:`~fleet.service.horizon.hold_next_moves`); the robots given one."""
        if self._plan is None:
            return []
        held = hold_next_moves(self._plan, self.state, self.in_flight, self._vacate,
                               skip=self.held_moves.keys() | self._fail_on_report)
        self.held_moves.update(held)
        return list(held)

    def _take_held(self, r: RobotId, now: float, failing: bool) -> None:
        """Robot ``r`` reported the move its held move waits for: command the held move, or
        give it up if the robot fails (its cell, phase, heading and count restored; its
        automaton is built again and the plan recomputed from the cells the robots hold)."""
        h = self.held_moves.pop(r)
        st = self.state
        mv = h.move
        if failing:
            give_up(st, h)
            self._plan = None
            return
        x0 = st.xy.get(r) or mv.x1
        real = mv._replace(command=now, start=now, report=now, x0=x0)
        self._released.append(self._command(real, h.plan, self.issued.get(r, 0) + 1, now))

    def _release(self, now: float) -> list[Command]:
        """Command every robot whose next move the reports allow."""
        plan = self._plan
        if plan is None:
            return []
        return [self._issue(plan, r, p, now) for r, p in plan.ready(self.in_flight, self._vacate)]

    def _issue(self, plan: ReportedPlan, r: RobotId, p: int, now: float) -> Command:
        lay, st = self.sc.layout, self.state
        mv = plan.commit(p)
        plan.next[r] += 1
        m = plan.model_of(r)
        rb = st.robots[r]
        x1 = waypoint(lay, m, mv.dst)
        x0 = st.xy.get(r) or waypoint(lay, m, mv.src)
        real = mv._replace(command=now, start=now, report=now, x0=x0, x1=x1, speed=rb.speed)
        order = st.order_of(r)
        before = (order.picked, order.delivered) if order is not None else (None, None)
        st.absorb([real], plan.model_of)
        seq = self.issued.get(r, 0) + 1
        if order is not None:
            if before[0] is None and order.picked is not None:
                self._fix[(r, seq)] = (order.order, "picked")
            if before[1] is None and order.delivered is not None:
                self._fix[(r, seq)] = (order.order, "delivered")
        if st.replan:
            self._replan_on.add((r, seq))
            self._journal_all = True  # (the replacement robot and its order are new parts)
        return self._command(real, plan, seq, now)

    def _command(self, mv: Move, plan: ReportedPlan | None, seq: int, now: float) -> Command:
        """Issue command ``seq`` for move ``mv`` (timed, with its start and target points) of
        ``plan``: it is in flight from now."""
        r = mv.robot
        cmd = Command(r, seq, mv.event, mv.src, mv.dst, mv.x1[0], mv.x1[1], now, mv.x0[0],
                      mv.x0[1])
        self.issued[r] = seq
        self.in_flight[r] = (cmd, mv, plan)
        return cmd

    def _reported(self, rep: Report, now: float) -> bool:
        """Take a report; whether it asks for a replan (a rescuer docked)."""
        got = self.in_flight.get(rep.robot)
        if got is None or got[0].seq != rep.seq:
            return False  # a repeat (checked by check_report)
        cmd, mv, plan = got
        del self.in_flight[rep.robot]
        r, st = rep.robot, self.state
        self.last_seq[r] = cmd.seq
        start = min(cmd.issued + max(0.0, rep.started), now)
        stop = (rep.x, rep.y)
        real = mv._replace(start=start, report=now, stop=None if stop == mv.x1 else stop)
        self.moves.append(real)  # (not in the recorder's log: the journal is the record)
        if st.robots[r].free <= now:
            st.robots[r].free = now
        if cmd.dst == self.sc.layout.delivery:
            st.xy.pop(r, None)  # off the plane; a new order enters from the waiting area
        else:
            st.xy[r] = stop
        fix = self._fix.pop((r, cmd.seq), None)
        if fix is not None:
            setattr(st.orders[fix[0]], fix[1], now)
            self.timed_orders.add(fix[0])
        now_plan = self._plan
        if plan is not None and plan is now_plan:
            plan.report(mv.position)
        if self._vacate.get(cmd.src) == r:
            del self._vacate[cmd.src]
            if now_plan is not None:
                now_plan.vacated(cmd.src)
        if now_plan is not None:
            now_plan.wake(r)
        if r in self.held_moves:
            # (a failure the model ignores, of a robot above the fleet or not active, leaves
            # the robot moving: its held move goes ahead)
            failing = ((rep.failed or r in self._fail_on_report) and r <= self.fleet
                       and st.robots[r].status is RobotStatus.ACTIVE)
            self._take_held(r, now, failing)
            if failing:
                return True  # (the plan was dropped: recomputed for the failure, or else now)
        if (r, cmd.seq) in self._replan_on:
            self._replan_on.discard((r, cmd.seq))
            return True
        return False
