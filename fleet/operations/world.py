"""The stochastic warehouse world in SimPy: orders, boxes, failures, a fleet and its dispatcher.

SimPy processes generate the changes; the fleet :class:`~fleet.operations.control.Controller` executes and
reconfigures exactly as in a scenario run (no second implementation). The environment is passed
explicitly and every random draw comes from a stream seeded by ``(seed, source)``, so the same
world and seed give the same records, and two dispatchers or fleet sizes see the same orders.

Processes:

- *orders* arrive as a Poisson process (a rate per hour, or a per-hour rate table) or on a fixed
  schedule; each names an item (a pickable shelf cell) drawn uniformly, by Zipf popularity, or by
  ABC classes;
- *boxes* fall at a rate on free aisle cells (not start or goal cells, which would close the
  warehouse, except on maps where every aisle cell is one), noticed at once, each cleared after
  an exponential time (or never);
- *failures* strike each robot of the fleet on the grid (moving, or standing between moves) at
  ``failure_rate`` per robot-hour; rescue and reassignment are the controller's. Rescue robots are service robots outside the fleet;
- the *fleet* of N robots waits in the waiting area; after a delivery a robot returns in an
  exponential return time and is idle again;
- the *dispatcher* assigns queued orders first in, first out to idle robots (start: the start
  cell nearest to the item, by grid distance; goal: the goal cell nearest to it; on a map without
  shelves a random start and goal), optionally gathering changes for a batching window, and has
  the controller recompute. An order whose shelf a box cuts off (on the item's cell, or on
  every cell it is picked from) stays queued until a clear (at the horizon: unfinished,
  "waiting for a box ... to be cleared"), rather than being dispatched and found impossible;
  an order whose robot a box or a failed robot cuts off on its way is handed back (the robot
  leaves by a goal it can reach) and queued again, with its arrival, once a cell blocked then
  is free (its first dispatch is recorded as ``returned``).

Decisions: the world acts only at real changes; between them the plan runs undisturbed, and the
time a robot delivers is read off the current plan's schedule (the one the controller executes),
so the dispatcher wakes exactly when a robot is back. Times are in the dynamics' time units; ``time_unit_seconds`` converts rates
per hour.
"""

from __future__ import annotations

import bisect
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from fleet.config.scenario import Scenario, TimedEvent
from fleet.errors import ScenarioError
from fleet.models.tasks import pickable_items
from fleet.operations.control import Controller, RobotStatus
from fleet.operations.dispatching import DISPATCH_POLICIES
from fleet.operations.records import OrderStatus, RunResult
from fleet.operations.stations import Stations
from fleet.operations.stats import percentile
from fleet.operations.world_config import (
    MAX_EVENTS,
    MAX_FLEET,
    MAX_RATE,
    WorldConfig,
    world_from_dict,
    world_schema,
)
from fleet.physical.dynamics import PointMass
from fleet.types import Cell, RobotId, Task

__all__ = ["DISPATCH_POLICIES", "MAX_EVENTS", "MAX_FLEET", "MAX_RATE", "WorldConfig", "WorldResult",
           "item_weights", "simulate", "world_from_dict", "world_schema"]


@dataclass
class WorldResult:
    """A run's records: the controller's, plus arrivals and the unfinished orders."""

    run: RunResult
    config: WorldConfig
    seed: int
    arrivals: dict[int, float]
    """Order id -> arrival time."""
    unfinished: list[dict[str, Any]] = field(default_factory=list)
    total_arrivals: int = 0
    utilisation: dict[RobotId, float] = field(default_factory=dict)
    """Share of the horizon each fleet robot spent moving."""

    def accounted(self) -> bool:
        """Every order that arrived is delivered or listed as unfinished with a reason."""
        done = sum(o.status is OrderStatus.DELIVERED for o in self.run.orders.values())
        return done + len(self.unfinished) == self.total_arrivals

    def record(self, totals: dict[str, Any] | None = None) -> dict[str, Any]:
        """The world's own account of its orders, as plain data (a run folder's
        ``summary.json`` keeps it under ``world``): its horizon and time unit, the
        :meth:`totals` (``totals``: those already computed), whether every order that arrived
        is accounted for, and each unfinished order with its reason (orders still queued at the
        horizon have no order id)."""
        return {"horizon": self.config.horizon,
                "time_unit_seconds": self.config.time_unit_seconds,
                "accounted": self.accounted(),
                "totals": totals if totals is not None else self.totals(),
                "unfinished": [dict(u) for u in self.unfinished]}

    def totals(self) -> dict[str, Any]:
        delivered = [o for o in self.run.orders.values() if o.status is OrderStatus.DELIVERED]
        lat = sorted(o.delivered - self.arrivals.get(o.order, o.dispatched)  # type: ignore[operator]
                     for o in delivered)
        hours = self.config.horizon * self.config.time_unit_seconds / 3600.0
        s = self.run.summary()

        def q(p: float) -> float | None:
            return percentile(lat, p) if lat else None

        util = list(self.utilisation.values())
        return {
            "seed": self.seed,
            "utilisation_mean": sum(util) / len(util) if util else None,
            "generated": self.total_arrivals,
            "orders": len(self.arrivals),
            "delivered": len(delivered),
            "throughput_per_hour": len(delivered) / hours if hours > 0 else None,
            "latency_mean": sum(lat) / len(lat) if lat else None,
            "latency_p50": q(50),
            "latency_p95": q(95),
            "unfinished": len(self.unfinished),
            "recomputations": s["recomputations"],
            "max_recompute_seconds": s["max_recompute_seconds"],
            "min_separation": s["min_separation"],
            "collisions": s["collisions"],
            "cell_order_violations": s["cell_order_violations"],
            "deadlocks": s["deadlocks"],
            "rejected_plans": s["rejected_plans"],
            "gave_up": s["gave_up"],
            "boxes": sum(1 for b in self.run.boxes if "detected" in b),
            "failures": len(self.run.failures),
        }


class _World:
    def __init__(self, env: Any, sc: Scenario, cfg: WorldConfig, seed: int, check: bool) -> None:
        self.env, self.sc, self.cfg, self.check = env, sc, cfg, check
        # One stream per source (common random numbers): changing the dispatcher or the fleet
        # leaves the order, box and failure streams as they were.
        self.rng = {name: random.Random(f"{seed}:{name}") for name in (
            "arrivals", "items", "dispatch", "returns", "boxes", "clears", "failures")}
        lay = sc.layout
        # Rescue and replacement robots are numbered above the fleet's 1..N.
        self.ctrl = Controller(sc, cfg.policy, cfg.mode, seed,
                               PointMass(sc.dynamics.gain, sc.dynamics.stop_distance),
                               id_floor=cfg.fleet, hand_back=True)
        self.items = pickable_items(lay) if lay.shelf_cells() else []
        self.starts, self.goals = lay.allowed_starts(), lay.allowed_goals()
        self.queue: list[tuple[int, Cell | None, float]] = []  # (order number, item, arrival)
        self.idle: list[RobotId] = list(range(1, cfg.fleet + 1))
        self.busy: set[RobotId] = set()
        self.arrivals: dict[int, float] = {}
        self.number_of: dict[int, int] = {}  # order id -> the world's number of the order
        self.returned: list[tuple[int, Cell | None, float, frozenset[Cell]]] = []
        """Orders handed back when their robot's way was cut, with the cells blocked then:
        each waits until one of those cells is free before it is queued again."""
        self.next_order = 0
        self.expect: dict[RobotId, float] = {}
        self.generation: dict[RobotId, int] = {}
        self.wake = env.event()
        self.weights = item_weights(cfg, len(self.items))
        ends = set(self.starts) | set(self.goals)
        # Boxes spare the start and goal cells, which would close the warehouse; on a map where
        # every aisle cell is one (MovingAI), they fall anywhere, and the dispatcher then draws
        # starts and goals among the cells free of boxes.
        self.box_cells = [c for c in lay.aisle_cells() if c not in ends] or lay.aisle_cells()
        self.stations = Stations(lay)

    # -- draws ------------------------------------------------------------------------------
    def _rate(self, t: float) -> float:
        c = self.cfg
        if c.rate_table:
            hour = int(t * c.time_unit_seconds // 3600) % len(c.rate_table)
            return c.rate_table[hour]
        return c.arrival_rate

    def _per_unit(self, per_hour: float) -> float:
        return per_hour * self.cfg.time_unit_seconds / 3600.0

    # -- processes --------------------------------------------------------------------------
    def orders(self) -> Any:
        env, c = self.env, self.cfg
        if c.schedule:
            for at in sorted(c.schedule):
                if at > c.horizon:
                    break
                yield env.timeout(max(0.0, at - env.now))
                self._arrive()
            return
        # Poisson with a piecewise-constant rate: thinning against the largest rate.
        top = self._per_unit(max(c.rate_table) if c.rate_table else c.arrival_rate)
        if top <= 0:
            return
        while True:
            yield env.timeout(self.rng["arrivals"].expovariate(top))
            if env.now > c.horizon:
                return
            if self.rng["arrivals"].random() * top <= self._per_unit(self._rate(env.now)):
                self._arrive()

    def _arrive(self) -> None:
        self.next_order += 1
        item = self.rng["items"].choices(self.items, self.weights)[0] if self.items else None
        self.queue.append((self.next_order, item, self.env.now))
        self._kick()

    def _kick(self) -> None:
        if not self.wake.triggered:
            self.wake.succeed()

    def dispatcher(self) -> Any:
        env, c = self.env, self.cfg
        while True:
            yield self.wake
            self.wake = env.event()
            if c.batching_window > 0:
                yield env.timeout(c.batching_window)
            self._dispatch()

    def _take_returned(self) -> None:
        """Take the orders the controller handed back (their robots were cut off and left)."""
        for rec, cut in self.ctrl.take_returned():
            self.returned.append((self.number_of.pop(rec.order), rec.item,
                                  self.arrivals.pop(rec.order), cut))

    def _requeue(self) -> None:
        """Queue again, in arrival order, the orders handed back whose way may be open: a cell
        blocked when they were handed back is free now (before, they would be cut off again)."""
        self._take_returned()
        if not self.returned:
            return
        ready: list[tuple[int, Cell | None, float, frozenset[Cell]]] = []
        waiting: list[tuple[int, Cell | None, float, frozenset[Cell]]] = []
        for x in self.returned:
            (ready if self.ctrl.way_may_be_open(x[3]) else waiting).append(x)
        if ready:
            self.returned = waiting
            self.queue = sorted(self.queue + [(n, item, a) for n, item, a, _ in ready])

    def _dispatch(self) -> None:
        tasks: list[Task] = []
        numbers: list[int] = []
        arrivals: list[float] = []
        choose = DISPATCH_POLICIES[self.cfg.dispatch]
        held: list[tuple[int, Cell | None, float]] = []
        self._requeue()
        while self.queue and self.idle:
            number, item, arrival = self.queue.pop(choose(self.queue, self))
            if item is not None and self.stations.held_by_boxes(item, self.ctrl.boxes):
                # Its shelf cannot be reached past the boxes now; boxes are cleared, so the
                # order waits in the queue for a clear rather than being declared impossible.
                held.append((number, item, arrival))
                continue
            r = self.idle.pop(0)
            if item is None:  # no shelves (MovingAI maps): a random trip between free cells
                blocked = self.ctrl.blocked()
                rng = self.rng["dispatch"]
                start = rng.choice([c for c in self.starts if c not in blocked])
                goal = rng.choice([c for c in self.goals if c not in blocked])
            else:
                start, goal = self.stations.ends(item)
            tasks.append(Task(r, start, goal, item=item))
            self.busy.add(r)
            numbers.append(number)
            arrivals.append(arrival)
        if held:  # back in arrival order (order numbers grow with arrival)
            self.queue = sorted(self.queue + held)
        if tasks:
            self.ctrl.advance(self.env.now)
            oids = self.ctrl.dispatch(tasks, self.env.now, f"dispatch of {len(tasks)} orders")
            for oid, number, arrival in zip(oids, numbers, arrivals, strict=True):
                if oid is not None:
                    self.arrivals[oid] = arrival
                    self.number_of[oid] = number
            self._watch_returns()

    def _watch_returns(self) -> None:
        """Schedule each busy robot's return from the time it will deliver.

        The delivery times are read off the current plan's schedule (computed once, and executed
        by the controller at the next change); a later change makes a new prediction, which
        supersedes the old one.
        """
        ctrl = self.ctrl
        pred = ctrl.predicted_deliveries()
        for r in sorted(self.busy):
            status = ctrl.status(r)
            if status is None:
                continue
            if r in self.expect and status in (
                    RobotStatus.DELIVERED, RobotStatus.WAITING_IMPOSSIBLE):
                continue  # its return is already on its way
            if status is RobotStatus.WAITING_IMPOSSIBLE:
                t: float | None = self.env.now  # never set out: idle again at once
            elif status is RobotStatus.DELIVERED:
                t = ctrl.free_at(r)  # its delivery move may still be under way
            else:
                t = pred.get(r)
            if t is not None and self.expect.get(r) != t:
                self.expect[r] = t
                self.generation[r] = self.generation.get(r, 0) + 1
                self.env.process(self._come_back(r, t, self.generation[r]))

    def _come_back(self, r: RobotId, delivered: float, generation: int) -> Any:
        wait = self.rng["returns"].expovariate(1.0 / self.cfg.return_mean) if self.cfg.return_mean > 0 else 0.0
        yield self.env.timeout(max(0.0, delivered - self.env.now) + wait)
        if self.generation.get(r) != generation or r not in self.busy:
            return  # superseded by a later prediction, or the robot failed
        self.ctrl.advance(self.env.now)
        status = self.ctrl.status(r)
        if status in (RobotStatus.FAILED, RobotStatus.PARKED):
            self.busy.discard(r)  # out of service for the rest of the run
            return
        if status not in (RobotStatus.DELIVERED, RobotStatus.WAITING_IMPOSSIBLE):
            self.expect.pop(r, None)  # not done yet: the next prediction reschedules it
            self._watch_returns()
            return
        self.busy.discard(r)
        self.expect.pop(r, None)
        bisect.insort(self.idle, r)
        self._kick()

    def poisson(self, stream: str, per_hour: float, act: Any) -> Any:
        """A Poisson source up to the horizon: at each event the controller is brought up to
        the present and ``act()`` runs; a change it makes re-predicts the returns."""
        rate = self._per_unit(per_hour)
        if rate <= 0:
            return
        while True:
            yield self.env.timeout(self.rng[stream].expovariate(rate))
            if self.env.now > self.cfg.horizon:
                return
            self.ctrl.advance(self.env.now)
            if act():
                self._watch_returns()

    def _drop_box(self) -> bool:
        free = [x for x in self.box_cells
                if x not in self.ctrl.boxes and not self.ctrl.robots_in(x)]
        if not free:
            return False
        cell = self.rng["boxes"].choice(free)
        self.ctrl.apply(TimedEvent(self.env.now, "box", cell, "immediate"), self.env.now)
        if self.cfg.clear_mean is not None:
            self.env.process(self._clear(cell))
        return True

    def _clear(self, cell: Cell) -> Any:
        yield self.env.timeout(self.rng["clears"].expovariate(1.0 / self.cfg.clear_mean)
                               if self.cfg.clear_mean else 0.0)
        if self.env.now > self.cfg.horizon:
            return
        self.ctrl.advance(self.env.now)
        self.ctrl.apply(TimedEvent(self.env.now, "clear", cell), self.env.now)
        self._watch_returns()
        self._kick()  # (orders held for this box go out now)

    def _fail(self) -> bool:
        """A candidate failure, drawn at ``failure_rate`` times the fleet size: it strikes with
        probability (robots on the grid) / (fleet), so each robot on the grid fails at
        ``failure_rate`` per hour (thinning), and one of them is struck at random. Robots
        holding with no plan (a search gave up) stand still and do not fail."""
        moving = [] if self.ctrl.sup is None else [
            r for r in sorted(self.busy)
            if self.ctrl.status(r) is RobotStatus.ACTIVE and self.ctrl.on_grid(r)]
        rng = self.rng["failures"]
        if rng.random() * self.cfg.fleet >= len(moving):
            return False
        r = rng.choice(moving)
        self.ctrl.apply(TimedEvent(self.env.now, "failure", r), self.env.now)
        self.busy.discard(r)
        return True


def item_weights(cfg: WorldConfig, n: int) -> list[float]:
    """Weights of ``n`` items (in :func:`~fleet.models.tasks.pickable_items` order) under the
    world's popularity: uniform, Zipf with exponent ``zipf_s``, or ABC classes (the first 20 %
    of the items class A, the next 30 % B, the rest C, sharing ``abc``)."""
    c = cfg
    if n == 0:
        return []
    if c.popularity == "uniform":
        return [1.0] * n
    if c.popularity == "zipf":
        return [1.0 / (k + 1) ** c.zipf_s for k in range(n)]
    if c.popularity == "abc":
        na, nb = max(1, round(0.2 * n)), max(1, round(0.3 * n))
        out = []
        for k in range(n):
            cls, size = (0, na) if k < na else ((1, nb) if k < na + nb else (2, n - na - nb))
            out.append(c.abc[cls] / max(size, 1))
        if not any(out):  # few items: the classes that hold any all have share 0
            raise ScenarioError(f"world.abc: {list(c.abc)} gives the {n} items no weight")
        return out
    raise ScenarioError(f"popularity {c.popularity!r} is not uniform, zipf or abc")


def _ticks(env: Any, horizon: float, progress: Callable[[float], None]) -> Any:
    for _ in range(19):  # (a count, not a condition on the clock: a tiny horizon/20 is 0)
        yield env.timeout(horizon / 20)
        progress(env.now)


def simulate(
    sc: Scenario, cfg: WorldConfig, seed: int, *, check: bool = True,
    progress: Callable[[float], None] | None = None,
) -> WorldResult:
    """One seeded run of the world over ``cfg.horizon`` time units; ``progress`` is called
    with the simulated time every twentieth of the horizon."""
    import simpy

    if cfg.fleet < 1:
        raise ScenarioError(f"world.fleet {cfg.fleet} must be at least 1")
    if cfg.horizon <= 0:
        raise ScenarioError(f"world.horizon {cfg.horizon} must be positive")
    env = simpy.Environment()
    w = _World(env, sc, cfg, seed, check)
    env.process(w.orders())
    env.process(w.dispatcher())
    if w.box_cells:
        env.process(w.poisson("boxes", cfg.box_rate, w._drop_box))
    env.process(w.poisson("failures", cfg.failure_rate * cfg.fleet, w._fail))
    if progress is not None:
        env.process(_ticks(env, cfg.horizon, progress))
    env.run(until=cfg.horizon)
    w.ctrl.advance(cfg.horizon)
    run = w.ctrl.result(sc.name, check=check)
    unfinished: list[dict[str, Any]] = [
        {"order": None, "arrival": a,
         "reason": "waiting for a box on its way to be cleared" if item is not None
         and w.stations.held_by_boxes(item, w.ctrl.boxes) else "waiting for a robot at the horizon"}
        for _, item, a in w.queue
    ]
    w._take_returned()
    unfinished += [{"order": None, "arrival": a,
                    "reason": "handed back when its robot's way was cut (a box or a failed "
                              "robot), waiting for the way to open"}
                   for _, _, a, _ in sorted(w.returned)]
    for o in run.orders.values():
        if o.status in (OrderStatus.OPEN, OrderStatus.CARRIED):
            unfinished.append({"order": o.order, "arrival": w.arrivals.get(o.order),
                               "reason": "in progress at the horizon"})
        elif o.status is OrderStatus.IMPOSSIBLE:
            unfinished.append({"order": o.order, "arrival": w.arrivals.get(o.order),
                               "reason": o.note or "impossible"})
    moving = {r: 0.0 for r in range(1, cfg.fleet + 1)}
    for mv in run.moves:
        if mv.robot in moving:
            moving[mv.robot] += min(mv.report, cfg.horizon) - mv.start
    utilisation = {r: max(0.0, v) / cfg.horizon for r, v in moving.items()}
    return WorldResult(run, cfg, seed, w.arrivals, unfinished, w.next_order, utilisation)
