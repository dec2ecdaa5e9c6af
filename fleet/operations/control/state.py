"""The state of a running fleet as plain data: robots, obstacles, orders and rescues.

The controller (:mod:`fleet.operations.control.controller`) owns one :class:`FleetState` and
changes it in three ways only: execution records the moves the robots made
(:meth:`FleetState.absorb`), a change (:mod:`fleet.operations.control.changes`) adds orders,
boxes or failures, and a recomputation (:mod:`fleet.operations.control.reconfigure`) records the
automata of the plan it adopts. Everything here is a query on that data or one of those
bookkeeping steps; no search runs here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

from fleet.config.scenario import TimedEvent
from fleet.errors import ScenarioError
from fleet.models.automaton import TO_GOAL, RobotModel, picks
from fleet.models.layout import Layout
from fleet.operations.records import OrderRecord, OrderStatus
from fleet.physical.moves import Move
from fleet.types import Cell, RobotId, Task

__all__ = ["RobotStatus", "RobotState", "FleetState", "OFF", "UNDER_WAY"]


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


OFF = (RobotStatus.DELIVERED, RobotStatus.WAITING_IMPOSSIBLE)
"""Statuses of robots no longer on the grid nor waiting to enter it."""
UNDER_WAY = (OrderStatus.OPEN, OrderStatus.CARRIED)
"""Statuses of orders not finished yet."""


@dataclass
class RobotState:
    """One robot: its task, where it is, and the automaton of the plan in force."""

    task: Task
    cell: Cell = 0
    phase: int = 0
    status: RobotStatus = RobotStatus.ACTIVE
    speed: float = 1.0
    order: int | None = None
    model: RobotModel | None = None
    """The automaton of the last plan, kept while it still describes the robot's task (see
    :func:`~fleet.operations.control.remodel.model_for`); ``state`` is the robot's local state
    in it."""
    state: int = 0
    model_blocked: frozenset[Cell] = frozenset()
    model_slack: int = 0
    heading: int = 0
    """Direction (1, 3, 5, 7: N, E, S, W) of the robot's last move on the grid, 0 if none: a
    detour model from its cell does not reverse it."""
    free: float = 0.0
    """Report time of the robot's last commanded move."""


@dataclass
class FleetState:
    """The fleet and the grid now.

    ``draw_speed`` gives a new robot its speed factor and ``id_floor`` is the number above which
    rescue and replacement robots are numbered (a world's fleet keeps 1..N for itself), and
    ``hand_back`` says what becomes of the order of a robot cut off from its item or goal: it
    goes back to a dispatcher (``True``: :data:`~fleet.operations.records.OrderStatus.RETURNED`,
    listed in :attr:`returned`), or is impossible (``False``: a scenario's tasks have no
    dispatcher). All are configuration, given at construction.
    """

    layout: Layout
    draw_speed: Callable[[], float]
    id_floor: int = 0
    hand_back: bool = False
    robots: dict[RobotId, RobotState] = field(default_factory=dict)
    xy: dict[RobotId, tuple[float, float]] = field(default_factory=dict)
    """Where each robot stopped, for robots that moved (others start at their cell's centre)."""
    initial_xy: dict[RobotId, tuple[float, float]] = field(default_factory=dict)
    initial_cells: dict[RobotId, Cell] = field(default_factory=dict)
    boxes: set[Cell] = field(default_factory=set)
    pending_box: TimedEvent | None = None
    """A box fallen but not noticed yet (``detect: robot``)."""
    pending_falls: list[TimedEvent] = field(default_factory=list)
    """Boxes due on a cell a robot holds: they fall when it has left."""
    failed_cells: dict[RobotId, Cell] = field(default_factory=dict)
    parked: set[RobotId] = field(default_factory=set)
    orders: dict[int, OrderRecord] = field(default_factory=dict)
    rescuer_of: dict[RobotId, RobotId] = field(default_factory=dict)
    """Rescuer -> the failed robot it fetches."""
    rescue_order: dict[RobotId, int] = field(default_factory=dict)
    """Rescuer -> the order it carries out with the failed robot."""
    replacement_after: dict[RobotId, tuple[Task, int]] = field(default_factory=dict)
    """Rescuer -> the replacement task and the order it takes over once the rescuer has docked."""
    removed: dict[RobotId, float] = field(default_factory=dict)
    """Failed robots picked up by their rescuers, with the time they stopped being a body."""
    slack: dict[RobotId, int] = field(default_factory=dict)
    """Detour allowance per robot, for the recomputation that needs it."""
    commanded: dict[RobotId, int] = field(default_factory=dict)
    """Moves commanded so far per robot number (numbers the delays)."""
    replan: bool = False
    """A replacement robot was released (its rescuer docked): it must be planned."""
    gave_up_on: tuple[frozenset[tuple[RobotId, int, Cell]], frozenset[Cell]] | None = None
    """The grid state on which a search last gave up, if any."""
    returned: list[tuple[int, frozenset[Cell]]] = field(default_factory=list)
    """Orders handed back (``hand_back``) and not yet taken by the dispatcher
    (:meth:`take_returned`), each with the cells blocked when it was."""

    def way_may_be_open(self, cut: frozenset[Cell]) -> bool:
        """Whether an order handed back with the cells ``cut`` blocked may be served again:
        one of them is free now (while all are blocked, its robot would be cut off again)."""
        return not cut <= self.blocked()

    def take_returned(self) -> list[tuple[OrderRecord, frozenset[Cell]]]:
        """The records of the orders handed back since the last call, in order, each with the
        cells blocked when it was (its way may be open once one of them is free)."""
        out = [(self.orders[o], cut) for o, cut in self.returned]
        self.returned = []
        return out

    # -- queries ----------------------------------------------------------------------------
    def status(self, r: RobotId) -> RobotStatus | None:
        """Robot ``r``'s status (``None`` if it was never put in play)."""
        rb = self.robots.get(r)
        return rb.status if rb is not None else None

    def on_grid(self, r: RobotId) -> bool:
        """Robot ``r`` stands in a grid cell now (not waiting, not delivered)."""
        rb = self.robots.get(r)
        return rb is not None and 0 < rb.cell < self.layout.delivery

    def active(self) -> list[RobotId]:
        """The robots in play, in number order."""
        return [r for r in sorted(self.robots) if self.robots[r].status is RobotStatus.ACTIVE]

    def robots_in(self, cell: Cell) -> list[RobotId]:
        """Robots holding ``cell`` now (active, failed or parked)."""
        return [r for r, rb in self.robots.items() if rb.cell == cell and rb.status not in OFF]

    def blocked(self) -> set[Cell]:
        """Cells no robot may enter: boxes, failed and parked robots."""
        out = set(self.boxes) | set(self.failed_cells.values())
        out |= {self.robots[r].cell for r in self.parked}
        return out

    def awaiting_rescue(self) -> dict[Cell, RobotId]:
        """Cell of each failed robot whose rescuer is on its way -> that rescuer: an obstacle
        only until the rescuer docks."""
        return {self.failed_cells[f]: r for r, f in self.rescuer_of.items()
                if f in self.failed_cells and self.robots[r].status is RobotStatus.ACTIVE}

    def current_task(self, r: RobotId) -> Task:
        """The part of robot ``r``'s task it has not done, from the cell it is in."""
        rb = self.robots[r]
        t = rb.task
        on = 0 < rb.cell < self.layout.delivery
        carrying = rb.phase >= TO_GOAL
        return Task(t.robot, t.start, t.goal, item=t.item, position=rb.cell if on else None,
                    carrying=carrying and on, rescue=t.rescue)

    def order_of(self, r: RobotId) -> OrderRecord | None:
        """The open order robot ``r`` is serving (or carrying, as a rescuer)."""
        rb = self.robots[r]
        oid = rb.order if rb.order is not None else self.rescue_order.get(r)
        return self.orders.get(oid) if oid is not None else None

    def next_id(self) -> RobotId:
        """A robot number for a rescue or replacement robot, above every one in use."""
        reserved = (task.robot for task, _ in self.replacement_after.values())
        return max(max(self.robots, default=0), self.id_floor, max(reserved, default=0)) + 1

    def busy(self, now: float) -> dict[RobotId, float]:
        """Robots whose last commanded move reports after ``now``, with that time."""
        return {r: rb.free for r, rb in self.robots.items() if rb.free > now}

    # -- bookkeeping ------------------------------------------------------------------------
    def add_robot(
        self, task: Task, t: float, note: str = "", order: OrderRecord | None = None
    ) -> int | None:
        """Put ``task`` in play: a new robot, or a delivered one dispatched again (its speed
        factor is kept). Returns the new order's id (``None`` for a rescue task); with ``order``
        the robot takes over that order instead, which keeps its id, arrival and dispatch."""
        old = self.robots.get(task.robot)
        if old is not None and old.status not in OFF:
            raise ScenarioError(f"robot id {task.robot} is already in use")
        if old is not None and task.position is not None:
            raise ScenarioError(f"robot {task.robot} is back in the waiting area, not on the grid")
        spd = old.speed if old is not None else self.draw_speed()
        # A robot dispatched again keeps its speed and the report time of its last move.
        rb = RobotState(task, cell=task.position or 0, speed=spd, free=old.free if old else 0.0)
        self.robots[task.robot] = rb
        self.slack.pop(task.robot, None)
        self.xy.pop(task.robot, None)  # back in the waiting area, above its new start cell
        if task.position is not None:
            self.initial_cells[task.robot] = task.position
            self.initial_xy[task.robot] = self.xy[task.robot] = self.layout.centre(task.position)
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

    def release_replacement(self, rescuer: RobotId, t: float) -> bool:
        """Dispatch the replacement robot waiting for ``rescuer`` (docked, or given up)."""
        pending = self.replacement_after.pop(rescuer, None)
        if pending is None:
            return False
        task, oid = pending
        order = self.orders[oid]
        self.add_robot(task, t, note=f"reassigned from failed robot {order.robot}", order=order)
        return True

    def give_up(self, r: RobotId, t: float, note: str) -> None:
        """Robot ``r``'s task is impossible: it parks on the grid (an obstacle) or stays in the
        waiting area; a rescue it was on is given up and its replacement dispatched at once."""
        self.release_replacement(r, t)
        rb = self.robots[r]
        on = 0 < rb.cell < self.layout.delivery
        rb.status = RobotStatus.PARKED if on else RobotStatus.WAITING_IMPOSSIBLE
        if on:
            self.parked.add(r)
        order = self.order_of(r)
        if order is not None and order.status in UNDER_WAY:
            order.status, order.note = OrderStatus.IMPOSSIBLE, note

    def unpark(self, note: str) -> list[RobotId]:
        """Give the parked robots their tasks back (a clear may have opened their way: a robot
        picking in a shelf cell when a box fell below it): active again, their orders under
        way, ``note`` added to the order; one still cut off parks again at the replan. Without
        this a robot parked in a shelf cell held that item's cell for the rest of a day, and
        every later order of the item was impossible."""
        revived = sorted(self.parked)
        for r in revived:
            self.robots[r].status = RobotStatus.ACTIVE
            order = self.order_of(r)
            if order is not None and order.status is OrderStatus.IMPOSSIBLE:
                order.status, order.note = OrderStatus.OPEN, f"{note} (after: {order.note})"
        self.parked.clear()
        return revived

    def absorb(self, moves: list[Move], model_of: Callable[[RobotId], RobotModel], *,
               timed: bool = True) -> None:
        """Record commanded moves (plan order; ``model_of``: each robot's automaton in the plan
        they come from): robots' cells, phases and headings, picks, dockings, deliveries.
        ``timed=False`` records moves not yet commanded (held moves of the service: their
        times are set when they are): the robots' report times and points stay as they are."""
        delivery = self.layout.delivery
        for mv in moves:
            rb = self.robots[mv.robot]
            m = model_of(mv.robot)
            before = rb.phase
            after = m.phases[mv.after]
            rb.cell, rb.phase = mv.dst, after
            if timed:
                rb.free = mv.report
            on_grid = 0 < mv.src < delivery and 0 < mv.dst < delivery
            rb.heading = mv.event % 10 if on_grid else 0
            self.commanded[mv.robot] = self.commanded.get(mv.robot, 0) + 1
            if rb.model is m:
                rb.state = mv.after
            order = self.orders.get(rb.order) if rb.order is not None else None
            if order and order.item is not None and order.picked is None and picks(before, after):
                order.picked = mv.report
            if mv.robot in self.rescuer_of and mv.dst == rb.task.item:
                # The rescuer docks with the failed robot: from the start of this move the
                # failed robot is the rescuer's load, no longer a separate body on the grid.
                failed = self.rescuer_of[mv.robot]
                self.removed.setdefault(failed, mv.start)
                self.failed_cells.pop(failed, None)
                self.replan |= self.release_replacement(mv.robot, mv.report)
            if mv.dst == delivery:
                rb.status = RobotStatus.DELIVERED
                order = self.order_of(mv.robot)
                if order is not None and order.status in UNDER_WAY:
                    order.delivered, order.status = mv.report, OrderStatus.DELIVERED
            if timed:
                self.xy[mv.robot] = mv.stop if mv.stop is not None else mv.x1
