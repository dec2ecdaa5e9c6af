"""Robots simulated in process for the service's engine: each command is carried out by the
point-mass dynamics (speed factor, seeded exponential delay) and reported when the robot reaches
its waypoint, in time order. The HTTP robot clients do the same over the network
(:mod:`fleet.service.clients`); this drives :class:`~fleet.service.engine.LiveFleet` directly."""

from __future__ import annotations

import heapq
import random
from collections.abc import Sequence
from dataclasses import dataclass, field

from fleet.config.scenario import Scenario
from fleet.errors import RequestError
from fleet.operations.control.state import RobotStatus
from fleet.physical.dynamics import PointMass
from fleet.physical.moves import Move, Timing
from fleet.physical.trajectory import TrajectoryReport, check_trajectories
from fleet.service.engine import LiveFleet
from fleet.service.messages import Command, EventRequest, OrderRequest, Report


@dataclass
class Drive:
    engine: LiveFleet
    end: float
    cycles: int
    trajectory: TrajectoryReport
    moves: list[Move]
    """Every move reported (those of ``before`` first)."""
    refused: list[str] = field(default_factory=list)


def case_inputs(sc: Scenario) -> list[tuple[float, OrderRequest | EventRequest]]:
    """The scenario's batches as orders (their item, start and goal) and its events, timed."""
    out: list[tuple[float, OrderRequest | EventRequest]] = []
    oid = 0
    for b in sc.batches:
        for t in b.tasks:
            oid += 1
            out.append((b.at, OrderRequest(oid, t.item, t.start, t.goal, b.at)))
    out += [(ev.at, EventRequest(ev.kind, ev.target)) for ev in sc.events]
    return sorted(out, key=lambda x: (x[0], isinstance(x[1], EventRequest)))


def drive(sc: Scenario, fleet: int, inputs: Sequence[tuple[float, OrderRequest | EventRequest]],
          *, seed: int = 0, speed: tuple[float, float] = (1.0, 1.0), delay: float = 0.0,
          engine: LiveFleet | None = None, start: float = 0.0,
          until: float = float("inf"), before: Sequence[Move] = (),
          recompute_time: float = 0.0, taken: list[Report] | None = None) -> Drive:
    """Run ``inputs`` through an engine with simulated robots until nothing is left to do
    or until ``until`` (moves then in flight stay so); ``engine``, ``start``: carry on with an
    engine at that time (its moves in flight are carried out first), ``before`` the moves
    reported until then (the trajectory checker reads them all).

    ``recompute_time`` > 0: as the service runs it, a dispatch's recomputation is deferred and
    takes that long (service time): the reports arriving meanwhile go to
    :meth:`~LiveFleet.take_reports` at their time (those it takes are appended to ``taken``),
    the rest and the other inputs to :meth:`~LiveFleet.finish`."""
    pm = PointMass(sc.dynamics.gain, sc.dynamics.stop_distance)
    timing = Timing.of(pm)
    rng = random.Random(seed)
    speeds = {r: rng.uniform(*speed) for r in range(1, 10 * fleet + 50)}
    eng = engine or LiveFleet(sc, fleet, seed=seed, speed=speeds.__getitem__)
    todo = list(inputs)
    heap: list[tuple[float, int, int, float, tuple[float, float]]] = []
    now, cycles, refused = start, 0, []
    moves = list(before)

    def carry(c: Command) -> None:
        if eng.state.robots[c.robot].status is RobotStatus.FAILED:
            raise AssertionError(f"robot {c.robot} was commanded after it failed")
        mv = eng.in_flight[c.robot][1]
        wait = rng.expovariate(1.0 / delay) if delay > 0 else 0.0
        dur, stop = timing(mv.x0, mv.x1, mv.speed)
        heapq.heappush(heap, (now + wait + dur, c.robot, c.seq, wait, stop))

    for r in sorted(eng.in_flight):  # (in flight when the engine was handed over)
        carry(eng.in_flight[r][0])
    while todo or heap:
        now = min(todo[0][0] if todo else float("inf"), heap[0][0] if heap else float("inf"))
        if now > until:
            now = until
            break
        batch: list[OrderRequest | EventRequest | Report] = []
        while todo and todo[0][0] <= now:
            _, obj = todo.pop(0)
            if isinstance(obj, EventRequest):
                try:
                    eng.check_event(obj.kind, obj.target)
                except RequestError as e:
                    refused.append(str(e))
                    continue
            batch.append(obj)
        while heap and heap[0][0] <= now:
            _, r, seq, wait, stop = heapq.heappop(heap)
            batch.append(Report(r, seq, stop[0], stop[1], started=wait))
        cycles += 1
        cyc = eng.step(batch, now, defer=recompute_time > 0)
        for c in cyc.commands:  # (the engine commands no failed robot)
            carry(c)
        while cyc.job is not None:  # (the service's light cycles, until the plan is ready)
            ready = now + recompute_time
            waiting: list[OrderRequest | EventRequest | Report] = []
            while (heap and heap[0][0] <= ready) or (todo and todo[0][0] <= ready):
                x: OrderRequest | EventRequest | Report
                if todo and todo[0][0] <= ready and not (heap and heap[0][0] < todo[0][0]):
                    now, x = todo.pop(0)
                else:
                    now, r, seq, wait, stop = heapq.heappop(heap)
                    x = Report(r, seq, stop[0], stop[1], started=wait)
                released, left = eng.take_reports([x], now)
                waiting += left
                if isinstance(x, Report) and not left and taken is not None:
                    taken.append(x)
                for c in released:
                    carry(c)
            now = ready
            eng.run(cyc.job)
            cyc = eng.finish(cyc.job, waiting, now)
            for c in cyc.commands:
                carry(c)
        moves += eng.take_moves()
        if cycles > 200_000:
            raise RuntimeError("the simulated robots did not finish")
    st = eng.state
    traj = check_trajectories(moves, pm, sorted(st.robots), t_end=now,
                              delivery=sc.layout.delivery, initial=st.initial_xy,
                              initial_cells=st.initial_cells, removed=st.removed,
                              cols=sc.layout.cols)
    return Drive(eng, now, cycles, traj, moves, refused)
