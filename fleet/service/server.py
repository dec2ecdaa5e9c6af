"""The running service: one engine, its journal, and the loop that feeds it (asyncio).

Requests never touch the engine. A request is checked, put in the inbox and answered once the
loop has committed it to the journal. The loop (:meth:`Service.pump`) takes everything in the
inbox at once, runs one engine cycle on those inputs and commits the inputs with the cycle's
outcome in one transaction; only then does it acknowledge the inputs and publish the new
commands and the fleet's state (:attr:`Service.view`) that the requests read. A cycle of
reports and orders runs in the loop's own thread (microseconds, and a commit); one that may
recompute in a worker thread, so that the server keeps answering meanwhile.

A dispatch's recomputation (tens of milliseconds at a few hundred robots, more on a busy
machine) runs in a worker thread of its own while the loop goes on taking the robots' reports:
a report that releases a held move (:mod:`fleet.service.engine`) is journaled and its command
published at once; every other input is journaled and acknowledged, and applied once the new
plan is installed. A restart applies the inputs journaled after the last cycle again, in order,
which releases the same held moves.

Service time runs at ``time_scale`` times the wall clock from the journal's last entry, so the
robot clients may run faster than real time with the same dynamics.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import hmac
import math
import os
import secrets
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fleet.config.scenario import Scenario
from fleet.errors import RequestError
from fleet.operations.control.state import RobotStatus
from fleet.operations.records import OrderStatus
from fleet.service.engine import LiveFleet, Recomputing
from fleet.service.journal import Journal
from fleet.service.messages import Cycle, EventRequest, OrderRequest, Report, report_is_new
from fleet.service.metrics import Metrics
from fleet.service.snapshot import (
    command_dict,
    move_row,
    parts,
    restore,
    unfinished_orders,
)

__all__ = ["Service", "MAX_INBOX"]

MAX_INBOX = 100_000
"""Inputs waiting for the loop beyond which requests are refused (503) rather than queued."""
STOPPING = "the service is stopping: try again once it is back"


class Service:
    """The scheduling service for one scenario.

    Parameters
    ----------
    sc
        The scenario (its layout; its world section's fleet size is the default ``fleet``).
    fleet
        Robots 1..``fleet`` take orders.
    journal
        The SQLite journal (created if missing; restarting with it restores the state).
    token
        The operator's token: orders, events and robot registration need it; each robot's own
        token is derived from it (:meth:`robot_token`). ``None``: a new one is generated
        (:attr:`token`, :attr:`token_generated`), which a journal bound to another refuses.
    time_scale
        Service seconds per wall-clock second.
    mode, seed
        As ``fleet run``.
    window
        The dispatcher's batching window (:class:`~fleet.service.engine.LiveFleet`).
    sync
        The journal's durability (:class:`~fleet.service.journal.Journal`).
    new_token
        Replace the operator token the journal was written under by ``token`` (otherwise a
        different one is refused: :meth:`~fleet.service.journal.Journal.claim_token`).
    say
        Progress messages.
    """

    def __init__(self, sc: Scenario, *, fleet: int, journal: str | Path, token: str | None,
                 time_scale: float = 1.0, mode: str = "default", seed: int = 0,
                 window: float = 0.0, sync: str = "full", new_token: bool = False,
                 say: Callable[[str], None] | None = None) -> None:
        self.token_generated = token is None
        """Whether :attr:`token` was generated here (none was given)."""
        self.token = secrets.token_urlsafe(24) if token is None else token
        self.sc, self.fleet, self.time_scale = sc, fleet, time_scale
        self.say = say or (lambda msg: None)
        self.journal = Journal(journal, {"scenario": sc.name, "fleet": fleet, "mode": mode,
                                         "seed": seed}, sync=sync)
        self.journal.claim_token(self.token, replace=new_token, given=token is not None)
        got = self.journal.load()
        self.registered: dict[int, float] = dict(got.registered)
        speed = self._speed
        self.restarted = got.wall is not None
        """Whether the state was restored from the journal."""
        if got.wall is None:
            self.engine = LiveFleet(sc, fleet, mode=mode, seed=seed, window=window,
                                    speed=speed, say=self.say)
            base = 0.0
            self._restart: str | None = None
        else:
            self.engine = restore(sc, fleet, got.parts,
                                  [_order(d) for seq, d in got.orders if seq <= got.applied],
                                  mode=mode, seed=seed, window=window, speed=speed,
                                  say=self.say)
            base = got.time + max(0.0, time.time() - got.wall) * time_scale
            self._restart = "service restarted from its journal"
        self._pending = [(seq, kind, body) for seq, kind, body in got.pending]
        self.next_order = max((d["order"] for _, d in got.orders), default=0) + 1
        self._base, self._t0 = base, time.monotonic()
        self._inbox: list[tuple[str, dict[str, Any], asyncio.Future[Any] | None]] = []
        self._wake = asyncio.Event()
        self._published = asyncio.Event()
        self.lock = asyncio.Lock()
        """Held by the loop while the engine changes; requests that read it take it too."""
        self._orders_written = len(self.engine.state.orders)
        self._unfinished = unfinished_orders(self.engine)
        """The controller's orders not delivered (a delivered order stays so; one given up may
        be taken up again): the only ones whose parts a cycle may change."""
        self._delivered = len(self.engine.state.orders) - len(self._unfinished)
        self._reported_at: dict[int, float] = {}
        self._recomputed_at = -math.inf
        self.metrics = Metrics()
        self.version = 0
        """Bumped at each publication (the stream and the long-polls wait for it)."""
        self._view: tuple[int, dict[str, Any]] = (-1, {})
        self.commands: dict[int, dict[str, Any]] = {
            r: command_dict(c) for r, (c, _, _) in self.engine.in_flight.items()}
        """Robot -> its command in flight, as published."""
        self.reported: dict[int, int] = dict(self.engine.last_seq)
        self._status: dict[int, str] = {r: self._engine_status(r) for r in self.engine.state.robots}
        """Robot -> its status when not moving, as published (see :meth:`robot_status`)."""
        self._robot_wake: dict[int, asyncio.Event] = {}
        self.stopping = False

    # -- time and identity ------------------------------------------------------------------
    def now(self) -> float:
        """Service time."""
        return self._base + (time.monotonic() - self._t0) * self.time_scale

    def robot_token(self, r: int) -> str:
        """Robot ``r``'s own token (an HMAC of its number under the operator's token)."""
        return hmac.new(self.token.encode(), f"robot:{r}".encode(), hashlib.sha256).hexdigest()

    def _speed(self, r: int) -> float:
        return self.registered.get(r, 1.0)

    def may_register(self, r: int) -> bool:
        """Robots of the fleet, and the rescue and replacement robots the service commands."""
        return 1 <= r <= self.fleet or r in self.view["wanted"]

    # -- inputs -----------------------------------------------------------------------------
    async def submit(self, kind: str, body: dict[str, Any]) -> Any:
        """Queue an input; returns once it is journaled (an order: its id)."""
        if self.stopping:
            raise RequestError(503, STOPPING)
        if len(self._inbox) >= MAX_INBOX:
            raise RequestError(503, "the service is overloaded: try again shortly")
        fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        if kind == "order":
            body = {**body, "order": self.next_order, "arrival": self.now()}
            self.next_order += 1
        elif kind == "report":
            self._reported_at.setdefault(int(body["robot"]), time.perf_counter())
        self._inbox.append((kind, body, fut))
        self._wake.set()
        return await fut

    def check_report(self, r: int, seq: int) -> bool:
        """Whether a report is new (``False``: a repeat); 409 if robot ``r`` has no command
        ``seq`` (judged on the commands published, as the robots see them)."""
        cmd = self.commands.get(r)
        return report_is_new(r, seq, cmd["seq"] if cmd else None, self.reported.get(r, 0))

    # -- the loop ---------------------------------------------------------------------------
    async def pump(self) -> None:
        """Feed the engine until :attr:`stopping`. An error inside it ends the process (exit
        1, one line): the journal holds everything acknowledged, so the service is restarted
        from it rather than run on in a state no test has seen (crash-only)."""
        try:
            await self._pump()
        except Exception as exc:  # pragma: no cover - a defect, not an input
            print(f"fleet serve: error: the engine failed ({type(exc).__name__}: "
                  f"{str(exc)[:200]}); restart with the same journal", file=sys.stderr,
                  flush=True)
            os._exit(1)

    async def _pump(self) -> None:
        if self._restart is not None or self._pending:
            self._wake.set()
        while not self.stopping:
            due = self.engine.due
            wait = None if due is None else max(0.0, (due - self.now()) / self.time_scale)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), wait)
            self._wake.clear()
            batch, self._inbox = self._inbox, []
            now = self.now()
            for kind, body, _ in batch:
                if kind == "register":
                    self.registered[int(body["robot"])] = float(body["speed"])
            inputs = [_input(kind, body) for _, kind, body in self._pending]
            inputs += [_input(kind, body) for kind, body, _ in batch]
            replayed = self._pending[-1][0] if self._pending else 0
            self._pending = []
            cause, self._restart = self._restart, None
            applied = [x for x in inputs if x is not None]
            rows = [(kind, now, body) for kind, body, _ in batch]
            async with self.lock:
                if self.engine.is_quick(applied, now, cause):
                    # (reports and orders only: the step takes microseconds and the commit
                    # well under a millisecond; a hand-over to a thread and back would cost
                    # more, and milliseconds when the processors are busy)
                    cycle = self._cycle(applied, rows, now, cause, replayed)
                else:
                    # (in a worker thread, so that the loop serves on and the inputs arriving
                    # meanwhile make the next batch; one hop and one commit per cycle)
                    cycle = await asyncio.to_thread(self._cycle, applied, rows, now, cause,
                                                    replayed)
                _acknowledge(batch)
                # (the reports re-applied after a restart count too: their robots' last
                # reported command moves on, so that the robots' retries are repeats)
                self._publish(cycle.commands, {x.robot for x in inputs if isinstance(x, Report)},
                              recomputed=cycle.recomputations > 0,
                              refresh=cycle.recomputations > 0 or cycle.job is not None)
                while cycle.job is not None:
                    cycle = await self._meanwhile(cycle.job)
        # (inputs queued behind the last cycle were neither journaled nor acknowledged: their
        # requests are answered, so that their clients retry once the service is back)
        for _, _, fut in self._inbox:
            if fut is not None and not fut.done():
                fut.set_exception(RequestError(503, STOPPING))
        self._inbox = []

    def _cycle(self, inputs: list[OrderRequest | EventRequest | Report],
               rows: list[tuple[str, float, dict[str, Any]]], now: float, cause: str | None,
               replayed: int) -> Cycle:
        """One engine cycle and its commit with the new inputs ``rows`` (the lock held); a
        dispatch's recomputation is left to :meth:`_meanwhile`."""
        t0 = time.perf_counter()
        cycle = self.engine.step(inputs, now, cause, defer=True)
        return self._committed(cycle, t0, rows, replayed, now)

    async def _meanwhile(self, job: Recomputing) -> Cycle:
        """Run ``job`` in a worker thread and take the inputs arriving meanwhile
        (:meth:`_take`); then install its plan and apply the inputs that waited for it (the
        lock held throughout: requests that read the engine wait, the robots' reports do
        not)."""
        t0 = time.perf_counter()
        runner = asyncio.ensure_future(asyncio.to_thread(self.engine.run, job))
        waiting: list[OrderRequest | EventRequest | Report] = []
        replayed = 0
        while True:
            if not runner.done() and not self._inbox:
                woken = asyncio.ensure_future(self._wake.wait())
                await asyncio.wait({runner, woken}, return_when=asyncio.FIRST_COMPLETED)
                woken.cancel()
            self._wake.clear()
            batch, self._inbox = self._inbox, []
            if batch:
                replayed = self._take(batch, waiting)
            if runner.done() and not self._inbox:
                break
        runner.result()  # (an error in it ends the service: see pump)
        cycle = await asyncio.to_thread(self._finish, job, waiting, self.now(), replayed, t0)
        self._publish(cycle.commands, {x.robot for x in waiting if isinstance(x, Report)},
                      recomputed=True, refresh=True)
        return cycle

    def _take(self, batch: list[tuple[str, dict[str, Any], asyncio.Future[Any] | None]],
              waiting: list[OrderRequest | EventRequest | Report]) -> int:
        """While a recomputation runs: take the reports of ``batch`` that release held moves
        (:meth:`~fleet.service.engine.LiveFleet.take_reports`), journal the whole batch (the
        rest is applied after the recomputation, in order), acknowledge it and publish the
        commands; the last sequence number journaled."""
        now = self.now()
        for kind, body, _ in batch:
            if kind == "register":
                self.registered[int(body["robot"])] = float(body["speed"])
        inputs = [x for x in (_input(kind, body) for kind, body, _ in batch) if x is not None]
        commands, left = self.engine.take_reports(inputs, now)
        kept = {id(x) for x in left}
        taken = {x.robot for x in inputs if isinstance(x, Report) and id(x) not in kept}
        waiting += left
        t = time.perf_counter()
        seqs = self.journal.add_inputs([(kind, now, body) for kind, body, _ in batch])
        self.metrics.commit(time.perf_counter() - t)
        _acknowledge(batch)
        self._publish(commands, taken, recomputed=False, refresh=False)
        return seqs[-1]

    def _finish(self, job: Recomputing, waiting: list[OrderRequest | EventRequest | Report],
                now: float, replayed: int, t0: float) -> Cycle:
        """Install ``job``'s plan, apply the inputs that waited, and commit (a worker thread;
        ``t0``: when the recomputation started, for the metrics)."""
        return self._committed(self.engine.finish(job, waiting, now), t0, [], replayed, now)

    def _committed(self, cycle: Cycle, t0: float, rows: list[tuple[str, float, dict[str, Any]]],
                   replayed: int, now: float) -> Cycle:
        """``cycle`` (begun at ``t0``) timed, and committed with the new inputs ``rows`` and the
        robots it names (:attr:`Cycle.robots`; ``None``: all)."""
        t1 = time.perf_counter()
        self.metrics.cycle(t1 - t0, cycle.seconds)
        self._journal_cycle(rows, replayed, now, cycle.robots)
        self.metrics.commit(time.perf_counter() - t1)
        return cycle

    def _journal_cycle(self, rows: list[tuple[str, float, dict[str, Any]]], replayed: int,
                       now: float, robots: set[int] | None) -> None:
        """Commit the cycle: the parts of the robots it changed (all after a recomputation),
        of their orders, of new orders and of orders that closed, and the moves reported."""
        eng = self.engine
        st = eng.state
        new = range(self._orders_written + 1, len(st.orders) + 1)
        self._orders_written = len(st.orders)
        orders = set(new) | eng.timed_orders
        eng.timed_orders.clear()
        if robots is None:
            orders |= self._unfinished
        else:
            for r in robots:
                rb = st.robots.get(r)
                for oid in (rb.order if rb else None, st.rescue_order.get(r)):
                    if oid is not None:
                        orders.add(oid)
        for oid in orders:
            if st.orders[oid].status is not OrderStatus.DELIVERED:
                self._unfinished.add(oid)
            elif oid in self._unfinished or oid in new:
                self._unfinished.discard(oid)
                self._delivered += 1
        moves = [move_row(mv) for mv in eng.take_moves()]
        self.journal.add_cycle(rows, now, parts(eng, sorted(orders), robots), moves,
                               replayed=replayed)

    def _publish(self, commands: list[Any], reported: set[int], *, recomputed: bool,
                 refresh: bool) -> None:
        """Publish the cycle's commands (robots long-polling get them at once); ``reported``:
        robots whose reports the cycle took (a command for one of them counts in the command
        latency); ``recomputed``: the cycle installed a new plan (its reports waited for it);
        ``refresh``: any robot's status may have changed."""
        eng = self.engine
        t = time.perf_counter()
        got = {c.robot for c in commands}
        for r in reported:
            at = self._reported_at.pop(r, None)
            if at is not None and r in got:
                # (a report that arrived while a recomputation ran waited for it too)
                self.metrics.latency(t - at, recomputed or at <= self._recomputed_at)
            if r not in eng.in_flight:
                self.commands.pop(r, None)
            self.reported[r] = eng.last_seq.get(r, 0)
        for c in commands:
            self.commands[c.robot] = command_dict(c)
        # (a recomputation may fail robots or put rescuers in play: every status is read again)
        changed = set(eng.state.robots) | set(self._status) if refresh else got | reported
        for r in changed:
            self._status[r] = self._engine_status(r)
        if recomputed:
            self._recomputed_at = t
        self.version += 1
        done, self._published = self._published, asyncio.Event()
        done.set()
        # (only the robots concerned are woken: waking every long-poll at each publication
        # cost the loop milliseconds at a few hundred robots, which the next report waited for)
        for r in changed:
            ev = self._robot_wake.pop(r, None)
            if ev is not None:
                ev.set()

    @property
    def view(self) -> dict[str, Any]:
        """The fleet's state (robots, boxes, order counts, recomputations), built when asked
        (at most once per publication)."""
        if self._view[0] == self.version:
            return self._view[1]
        eng = self.engine
        st = eng.state
        robots = eng.robots_view({r: (c["x"], c["y"]) for r, c in list(self.commands.items())})
        counts = {s.value: 0 for s in OrderStatus}
        for oid in self._unfinished:  # (not every order of the day: those delivered are counted)
            counts[st.orders[oid].status.value] += 1
        counts[OrderStatus.DELIVERED.value] += self._delivered
        counts["held"] = len(eng.held)
        counts["queued"] = len(eng.queue) - counts["held"]
        recs = eng.records.recomputations
        view = {
            "time": self.now(), "robots": robots, "boxes": sorted(st.boxes),
            "orders": counts, "wanted": eng.wanted(),
            "idle": len(eng.idle()), "moving": len(self.commands),
            "recomputations": len(recs),
            "last_recompute_ms": recs[-1].seconds * 1000 if recs else None,
            "rejected_plans": len(eng.records.rejected_plans),
        }
        self.metrics.publish(view)
        self._view = (self.version, view)
        return view

    def robot_status(self, r: int) -> str:
        """``moving``, ``idle`` (no command now), ``failed`` or ``done`` (off the fleet), as
        last published."""
        if r in self.commands:
            return "moving"
        return self._status.get(r, "idle")

    def _engine_status(self, r: int) -> str:
        """Robot ``r``'s status when it has no command (read while no cycle runs)."""
        rb = self.engine.state.robots.get(r)
        if rb is None:
            return "idle"
        if rb.status is RobotStatus.FAILED:
            return "failed"
        if r > self.fleet and rb.status is not RobotStatus.ACTIVE:
            return "done"
        return "idle"

    async def wait_robot(self, r: int, timeout: float) -> None:
        """Return once robot ``r``'s command or status may have changed, or after ``timeout``
        seconds."""
        if self.stopping:
            return
        ev = self._robot_wake.get(r)
        if ev is None:
            ev = self._robot_wake[r] = asyncio.Event()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(ev.wait(), max(0.0, min(timeout, 60.0)))

    def stop(self) -> None:
        """Stop the loop after the cycle under way; wake every request waiting."""
        self.stopping = True
        self._wake.set()
        self._published.set()
        for ev in self._robot_wake.values():
            ev.set()
        self._robot_wake.clear()

    async def wait_change(self, version: int, timeout: float) -> None:
        """Return once :attr:`version` is past ``version`` or after ``timeout`` seconds."""
        if self.version > version or self.stopping:
            return
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._published.wait(), max(0.0, min(timeout, 60.0)))


def _acknowledge(batch: list[tuple[str, dict[str, Any], asyncio.Future[Any] | None]]) -> None:
    """Answer the requests of ``batch`` (journaled): an order with its id."""
    for _, body, fut in batch:
        if fut is not None and not fut.done():
            fut.set_result(body.get("order"))


def _order(d: dict[str, Any]) -> OrderRequest:
    return OrderRequest(int(d["order"]), d.get("item"), d.get("start"), d.get("goal"),
                        float(d.get("arrival", 0.0)))


def _input(kind: str, body: dict[str, Any]) -> OrderRequest | EventRequest | Report | None:
    if kind == "order":
        return _order(body)
    if kind == "event":
        return EventRequest(str(body["kind"]), int(body["target"]))
    if kind == "report":
        return Report(int(body["robot"]), int(body["seq"]), float(body["x"]), float(body["y"]),
                      float(body.get("started", 0.0)), bool(body.get("failed", False)))
    return None  # a registration: the speed is read by the engine when the robot is dispatched
