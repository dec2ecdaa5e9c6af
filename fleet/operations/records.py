"""Plain records of a run: recomputations, orders and the run's totals."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

from fleet.physical.executor import Move
from fleet.physical.trajectory import TrajectoryReport
from fleet.types import Cell, RobotId

__all__ = ["Recomputation", "OrderStatus", "OrderRecord", "RunResult"]


@dataclass
class Recomputation:
    """One iSupCon computation of a run."""

    time: float
    cause: str
    robots: int
    affected: tuple[RobotId, ...]
    states: int
    rounds: int
    seconds: float
    outcome: str
    backed_off: tuple[RobotId, ...] = ()
    """Robots the new plan lets back off to let others pass, the only moves that reverse
    (:mod:`fleet.supervision.yielding`)."""


class OrderStatus(str, Enum):
    """What became of an order. A ``str`` enum: it compares equal to, serialises and prints as
    its value (``"delivered"``) in CSV, JSON and SQLite outputs."""

    OPEN = "open"
    """Dispatched, not delivered yet."""
    CARRIED = "carried"
    """Its robot failed carrying the item: a rescue robot carries both to delivery."""
    DELIVERED = "delivered"
    IMPOSSIBLE = "impossible"
    """Given up: no supervisor with the models tried, or no way left to the item or goal."""
    RETURNED = "returned"
    """Its robot was cut off from the item or goal (a box, a failed robot) and left: the order
    was handed back to the world's dispatcher, which serves it again as a new record with the
    same arrival once the way may be open (:class:`~fleet.operations.control.state.FleetState`'s
    ``hand_back``)."""

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)


@dataclass
class OrderRecord:
    """One task (order) and what became of it."""

    order: int
    robot: RobotId
    start: Cell
    item: Cell | None
    goal: Cell
    dispatched: float
    picked: float | None = None
    delivered: float | None = None
    status: OrderStatus = OrderStatus.OPEN
    note: str = ""
    reassigned_from: tuple[RobotId, ...] = ()
    """Failed robots that held this order before ``robot`` (the order keeps its id)."""


@dataclass
class RunResult:
    """Everything a run produced, as plain records."""

    scenario: str
    policy: str
    seed: int
    moves: list[Move]
    log: list[tuple[float, RobotId, str, int, Cell, Cell]]
    recomputations: list[Recomputation]
    orders: dict[int, OrderRecord]
    """By order id (1, 2, ... in dispatch order)."""
    robots: list[RobotId]
    removed: dict[RobotId, float]
    boxes: list[dict[str, object]]
    failures: list[dict[str, object]]
    makespan: float
    trajectory: TrajectoryReport | None = None
    deadlocks: int = 0
    rejected_plans: list[dict[str, object]] = field(default_factory=list)
    """Plans the pre-execution check refused (time, robots, first problem): robots held instead."""

    @property
    def deliveries(self) -> int:
        return sum(o.status is OrderStatus.DELIVERED for o in self.orders.values())

    def summary(self) -> dict[str, object]:
        tr = self.trajectory
        return {
            "scenario": self.scenario,
            "policy": self.policy,
            "seed": self.seed,
            "makespan": round(self.makespan, 6),
            "orders": len(self.orders),
            "deliveries": self.deliveries,
            "impossible": sum(o.status is OrderStatus.IMPOSSIBLE for o in self.orders.values()),
            "returned": sum(o.status is OrderStatus.RETURNED for o in self.orders.values()),
            "recomputations": len(self.recomputations),
            "gave_up": sum(r.outcome.startswith("gave up") for r in self.recomputations),
            "max_recompute_seconds": max((r.seconds for r in self.recomputations), default=0.0),
            "min_separation": None if tr is None else round(tr.min_separation, 6),
            "collisions": None if tr is None else tr.collisions,
            "cell_order_violations": None if tr is None else tr.cell_order_violations,
            "deadlocks": self.deadlocks,
            "rejected_plans": len(self.rejected_plans),
        }
