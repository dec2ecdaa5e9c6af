"""Point-mass robots and a warehouse as clients of the service (``fleet robots``).

Each robot registers, long-polls its next command, drives to the waypoint under the project's
dynamics (``u = F(x* - x)`` with its speed factor, after a seeded exponential delay: the
duration and stop point of :class:`~fleet.physical.moves.Timing`), sleeping that long divided
by the service's time scale, and posts its report; a robot may break down on a move at the
world's failure rate (it says so in the report of that move and stops). Rescue and replacement
robots the service puts in play get clients of their own as soon as the service lists them.
The warehouse side submits the scenario's feed (:mod:`fleet.service.feed`) at its times.

Requests that fail for want of the service (a restart) are retried until it answers; a 4xx
answer is not retried and is counted. Only the URL given is contacted.
"""

from __future__ import annotations

import asyncio
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import httpx

from fleet.errors import FleetError
from fleet.physical.dynamics import PointMass
from fleet.physical.moves import Timing
from fleet.service.feed import FeedItem

__all__ = ["CONNECT_SECONDS", "ClientStats", "ServiceUnreachable", "run_clients"]

RETRY_SECONDS = 0.2
"""Pause between attempts while the service does not answer."""
CONNECT_SECONDS = 30.0
"""How long the first contact is retried before the clients give up."""
POLL_SECONDS = 10.0
"""A robot's long-poll for its next command lasts between half and one and a half times this
(drawn at each poll, so that the idle robots' polls do not all expire at once)."""


class ServiceUnreachable(FleetError):
    """No fleet service answers at the URL, or it refuses the token."""


@dataclass
class ClientStats:
    """What the clients saw."""

    robots: int = 0
    moves: int = 0
    failures: int = 0
    orders_sent: int = 0
    refused: list[str] = field(default_factory=list)
    """4xx answers (first 20), one line each."""
    refusals: int = 0
    report_ms: list[float] = field(default_factory=list)
    """Round trip of each report (journaled before the answer)."""
    before: dict[str, Any] = field(default_factory=dict)
    """The service's state when the clients began (a journal may hold earlier orders)."""
    final: dict[str, Any] = field(default_factory=dict)
    """The service's state at the end."""


class _Client:
    def __init__(self, http: httpx.AsyncClient, token: str, stats: ClientStats,
                 stop: asyncio.Event) -> None:
        self.http, self.token, self.stats, self.stop = http, token, stats, stop

    async def call(self, method: str, path: str, token: str | None = None,
                   give_up: float = math.inf, **kw: Any) -> dict[str, Any] | None:
        """The JSON answer; ``None`` on a 4xx (counted); retried while unreachable (for at
        most ``give_up`` seconds: then :class:`ServiceUnreachable`)."""
        headers = {"Authorization": f"Bearer {token or self.token}"}
        deadline = time.monotonic() + give_up
        while not self.stop.is_set():
            try:
                r = await self.http.request(method, path, headers=headers, **kw)
            except (httpx.TransportError, httpx.TimeoutException) as e:
                if time.monotonic() > deadline:
                    raise ServiceUnreachable(f"no service answers at {self.http.base_url} "
                                             f"({type(e).__name__})") from None
                await asyncio.sleep(RETRY_SECONDS)
                continue
            if r.status_code >= 500:
                await asyncio.sleep(RETRY_SECONDS)
                continue
            if r.status_code >= 400:
                self.stats.refusals += 1
                if len(self.stats.refused) < 20:
                    self.stats.refused.append(f"{method} {path}: {r.status_code} "
                                              f"{r.json().get('error', '')}")
                return None
            out: dict[str, Any] = r.json()
            return out
        return None


async def _robot(shared: _Client, r: int, speed: float, pm: PointMass, scale: float,
                 delay: float, fail_per_unit: float, seed: int, delivery: int) -> None:
    # (a connection pool of its own, as a robot on the floor has: one pool for hundreds of
    # robots' long-polls spent seconds of this process's time per round of polls)
    async with httpx.AsyncClient(base_url=shared.http.base_url, timeout=shared.http.timeout,
                                 limits=httpx.Limits(max_connections=2), trust_env=False) as http:
        await _drive(_Client(http, shared.token, shared.stats, shared.stop), r, speed, pm,
                     scale, delay, fail_per_unit, seed, delivery)


async def _drive(c: _Client, r: int, speed: float, pm: PointMass, scale: float,
                 delay: float, fail_per_unit: float, seed: int, delivery: int) -> None:
    rng = random.Random(f"{seed}:robot:{r}")
    polls = random.Random(f"{seed}:poll:{r}")
    reg = await c.call("POST", f"/api/robots/{r}/register", json={"speed": speed})
    if reg is None:
        return
    token = reg["token"]
    c.stats.robots += 1
    timing = Timing.of(pm)
    pos: tuple[float, float] | None = None
    after = 0
    while not c.stop.is_set():
        got = await c.call("GET", f"/api/robots/{r}/command", token,
                           params={"wait": POLL_SECONDS * (0.5 + polls.random()),
                                   "after": after})
        if got is None or got["status"] in ("failed", "done"):
            return
        cmd = got["command"]
        if cmd is None:
            continue
        wait = rng.expovariate(1.0 / delay) if delay > 0 else 0.0
        start = pos if pos is not None else (cmd["x0"], cmd["y0"])
        dur, stop = timing(start, (cmd["x"], cmd["y"]), speed)
        await asyncio.sleep((wait + dur) / scale)
        failed = 0 < cmd["dst"] < delivery and fail_per_unit > 0 and (
            rng.random() < 1.0 - math.exp(-fail_per_unit * dur))
        body = {"seq": cmd["seq"], "x": stop[0], "y": stop[1], "started": wait, "failed": failed}
        t0 = time.perf_counter()
        ok = await c.call("POST", f"/api/robots/{r}/reports", token, json=body)
        c.stats.report_ms.append(1000 * (time.perf_counter() - t0))
        if ok is None:
            return
        c.stats.moves += 1
        after = cmd["seq"]
        pos = None if cmd["dst"] == delivery else stop  # off the plane after delivering
        if failed:
            c.stats.failures += 1
            return


async def _warehouse(c: _Client, feed: list[FeedItem], scale: float, t0: float) -> None:
    for item in feed:
        due = t0 + item.at / scale - time.monotonic()
        if due > 0:
            await asyncio.sleep(due)
        path = "/api/orders" if item.kind == "order" else "/api/events"
        if await c.call("POST", path, json=item.body) is not None and item.kind == "order":
            c.stats.orders_sent += 1


async def _main(url: str, token: str, robots: int, feed: list[FeedItem], *, seed: int,
                speed_range: tuple[float, float], delay: float, failure_rate: float,
                time_unit_seconds: float, until_done: bool, max_seconds: float,
                say: Callable[[str], None]) -> ClientStats:
    stats = ClientStats()
    stop = asyncio.Event()
    async with httpx.AsyncClient(base_url=url, timeout=httpx.Timeout(30.0, connect=5.0),
                                 trust_env=False) as http:
        c = _Client(http, token, stats, stop)
        give_up = min(CONNECT_SECONDS, max_seconds)

        async def patience() -> None:
            await asyncio.sleep(min(2.0, give_up / 2))
            say(f"no answer from {url} yet: trying for up to {give_up:g} s")

        notice = asyncio.create_task(patience())
        try:
            info = await c.call("GET", "/api/info", give_up=give_up)
        finally:
            notice.cancel()
        if info is None or "time_scale" not in info:
            raise ServiceUnreachable(f"{url} is not a fleet service (/api/info)")
        if await c.call("GET", "/api/operator") is None:
            raise ServiceUnreachable(f"{url} refused the operator token")
        stats.before = await c.call("GET", "/api/state") or {}
        scale = float(info["time_scale"])
        pm = PointMass(tuple(info["gain"]), float(info["stop_distance"]))
        delivery = int(info["delivery"])
        rng = random.Random(f"{seed}:speeds")
        per_unit = failure_rate * time_unit_seconds / 3600.0

        def spawn(r: int, speed: float) -> asyncio.Task[None]:
            # (breakdowns strike the fleet's robots: rescue robots do not fail in the model)
            rate = per_unit if r <= robots else 0.0
            return asyncio.create_task(_robot(c, r, speed, pm, scale, delay, rate, seed,
                                              delivery))

        tasks = {r: spawn(r, rng.uniform(*speed_range)) for r in range(1, robots + 1)}
        t0 = time.monotonic()
        feeder = asyncio.create_task(_warehouse(c, feed, scale, t0))
        last_say = 0.0
        while True:
            await asyncio.sleep(0.2)
            state = await c.call("GET", "/api/state")
            if state is None:
                continue
            for r in state.get("wanted", []):
                if r not in tasks:
                    tasks[r] = spawn(r, 1.0)  # rescue and replacement robots: nominal speed
            o = state["orders"]
            left = o["queued"] + o["held"] + o["open"] + o["carried"]
            if time.monotonic() - last_say > 5:
                last_say = time.monotonic()
                say(f"t={state['time']:.0f}: the service's orders: {o['delivered']} delivered, "
                    f"{left} under way; {state['moving']} "
                    f"{'robot' if state['moving'] == 1 else 'robots'} moving")
            if time.monotonic() - t0 > max_seconds:
                say(f"stopping after {max_seconds:g} s")
                break
            if feeder.done() and (not until_done or (left == 0 and not state["moving"])):
                break
        stats.final = state or {}
        stop.set()
        feeder.cancel()
        for t in tasks.values():
            t.cancel()
        await asyncio.gather(feeder, *tasks.values(), return_exceptions=True)
    return stats


def run_clients(url: str, token: str, robots: int, feed: list[FeedItem], *, seed: int = 0,
                speed_range: tuple[float, float] = (1.0, 1.0), delay: float = 0.0,
                failure_rate: float = 0.0, time_unit_seconds: float = 1.0,
                until_done: bool = True, max_seconds: float = math.inf,
                say: Callable[[str], None] | None = None) -> ClientStats:
    """Run ``robots`` robot clients and the warehouse feed against the service at ``url``
    until the feed is sent and (``until_done``) every order is finished, or ``max_seconds``
    of wall-clock time have passed.

    ``failure_rate``: breakdowns per robot-hour of moving (``time_unit_seconds``: seconds per
    service time unit)."""
    return asyncio.run(_main(url, token, robots, feed, seed=seed, speed_range=speed_range,
                             delay=delay, failure_rate=failure_rate,
                             time_unit_seconds=time_unit_seconds, until_done=until_done,
                             max_seconds=max_seconds, say=say or (lambda msg: None)))
