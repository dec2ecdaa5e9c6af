"""The HTTP/JSON interface of the scheduling service (FastAPI; OpenAPI docs at ``/docs``).

Operators (the warehouse management system) submit orders and report boxes, clears and
failures with the operator's token; each robot registers once (the operator's token; the answer
is the robot's own token), then long-polls its next command and posts its reports with its own
token, which is good for that robot only. Reading the state, the stream, the metrics and the live
page needs no token. Every body is size-limited (:data:`MAX_BODY`) and schema-checked; a bad
request gets a 4xx JSON ``{"error": ...}`` naming the problem.
"""


import asyncio
import contextlib
import hmac
import json
import math
from collections.abc import AsyncIterator, Awaitable, Callable, MutableMapping
from importlib import resources
from typing import Annotated, Any, Literal

from fastapi import Depends, FastAPI, Path, Query, Request, Security
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, Response, StreamingResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi_offline import FastAPIOffline
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from fleet.errors import RequestError
from fleet.service.server import STOPPING, Service

__all__ = ["MAX_BODY", "ErrorBody", "create_app"]

MAX_BODY = 16_384
"""Largest request body accepted, in bytes."""

Id = Annotated[int, Field(ge=1, le=10_000_000)]
Coordinate = Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False)]


class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class OrderBody(_Body):
    """An order: an item (shelf cell); the start and goal cells are optional (nearest)."""

    item: Id | None = None
    start: Id | None = None
    goal: Id | None = None


class EventBody(_Body):
    """A box on a cell, its clear, or a robot's failure."""

    kind: Literal["box", "clear", "failure"]
    cell: Id | None = None
    robot: Id | None = None


class RegisterBody(_Body):
    """A robot joining: its speed factor (its dynamics run at this multiple)."""

    speed: Annotated[float, Field(gt=0.0, le=10.0, allow_inf_nan=False)] = 1.0


class ReportBody(_Body):
    """The report signal: the robot reached the waypoint of command ``seq``, standing at
    ``(x, y)``; ``started``: seconds it waited before setting off; ``failed``: it broke down
    there."""

    seq: Id
    x: Coordinate
    y: Coordinate
    started: Annotated[float, Field(ge=0.0, le=1e6, allow_inf_nan=False)] = 0.0
    failed: bool = False


class ErrorBody(BaseModel):
    """Every refusal (4xx) and 503: one line naming the problem."""

    error: str


def _errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI's entries for the refusals a route may answer (all in :class:`ErrorBody`)."""
    return {c: {"model": ErrorBody, "description": _WHY[c]} for c in codes}


_WHY = {
    401: "No bearer token (Authorization: Bearer ...)",
    403: "Not the token this route needs",
    404: "No such order or robot",
    409: "The input contradicts the state (a failure of a robot not in play, a report of a "
         "command not given)",
    413: f"Body over {MAX_BODY} bytes",
    422: "The body or a parameter does not fit its schema or the layout",
    503: "The service is stopping: retry once it is back",
}


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _one_line(exc: RequestValidationError) -> str:
    errs = exc.errors()
    if not errs:
        return "invalid request"
    e = errs[0]
    if e.get("type") == "json_invalid":
        return "the body is not valid JSON"
    where = ".".join(str(x) for x in e.get("loc", ()) if x != "body") or "body"
    more = f" (and {len(errs) - 1} more)" if len(errs) > 1 else ""
    return f"{where}: {e.get('msg', 'invalid')}{more}"


class _LimitBody:
    """ASGI middleware: refuse bodies over ``limit`` bytes (413), declared or streamed."""

    def __init__(self, app: Any, limit: int) -> None:
        self.app, self.limit = app, limit
        self.too_large = _error(413, f"body over {limit} bytes")  # (sent as often as needed)

    async def __call__(self, scope: MutableMapping[str, Any], receive: Callable[[], Awaitable[Any]],
                       send: Callable[[Any], Awaitable[None]]) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        too_large = self.too_large
        for k, v in scope.get("headers", ()):
            if k == b"content-length" and (not v.isdigit() or int(v) > self.limit):
                await too_large(scope, receive, send)
                return
        seen = 0
        refused = False

        async def limited() -> Any:
            nonlocal seen, refused
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > self.limit:
                    # (answered here, since the framework reports any error raised while it
                    # reads a body as a parsing error; the application sees the client gone)
                    if not refused:
                        refused = True
                        await too_large(scope, receive, send)
                    return {"type": "http.disconnect"}
            return msg

        async def guarded(message: Any) -> None:
            if not refused:
                await send(message)

        await self.app(scope, limited, guarded)


def create_app(svc: Service) -> FastAPI:
    """The service's ASGI application; its lifespan runs :meth:`Service.pump`."""

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        task = asyncio.create_task(svc.pump())
        try:
            yield
        finally:
            # Let the cycle under way finish (its commit included), then close the journal.
            svc.stop()
            try:
                await asyncio.wait_for(task, 30.0)
            except (TimeoutError, asyncio.CancelledError):
                task.cancel()
            svc.journal.close()

    # (the API docs' pages with Swagger UI and ReDoc served from the package, not a CDN: a
    # warehouse's network may have no way out)
    app = FastAPIOffline(title="fleet scheduling service", lifespan=lifespan,
                         description="Orders in, commands out, reports back (iSupCon "
                                     "supervisors).")
    app.add_middleware(_LimitBody, limit=MAX_BODY)

    @app.exception_handler(RequestError)
    async def _request_error(request: Request, exc: RequestError) -> JSONResponse:
        return _error(exc.status, str(exc))

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        return _error(422, _one_line(exc))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return _error(exc.status_code, str(exc.detail))

    scheme = HTTPBearer(auto_error=False, description=(
        "The operator's token (fleet serve --token) for orders, events and registration; a "
        "robot's own token (its registration's answer) for its command and reports."))

    async def bearer(cred: Annotated[HTTPAuthorizationCredentials | None, Security(scheme)]
                     ) -> str:
        if cred is None:
            raise RequestError(401, "no bearer token (Authorization: Bearer ...)")
        return cred.credentials

    async def operator(token: Annotated[str, Depends(bearer)]) -> None:
        # (bytes: compare_digest refuses str with non-ASCII characters, a 500)
        if not hmac.compare_digest(token.encode(), svc.token.encode()):
            raise RequestError(403, "wrong operator token")

    async def robot(r: Annotated[int, Path(ge=1, le=10_000_000)],
                    token: Annotated[str, Depends(bearer)]) -> int:
        if r not in svc.registered:  # (robot numbers are public: GET /api/state lists them)
            raise RequestError(404, f"robot {r} is not registered "
                                    f"(POST /api/robots/{r}/register first)")
        if not hmac.compare_digest(token.encode(), svc.robot_token(r).encode()):
            raise RequestError(403, f"not robot {r}'s token")
        return r

    Operator = Annotated[None, Depends(operator)]
    Robot = Annotated[int, Depends(robot)]

    @app.get("/", response_class=HTMLResponse, include_in_schema=False)
    async def page() -> HTMLResponse:
        return HTMLResponse(resources.files("fleet.service").joinpath("live.html").read_text())

    @app.get("/api/info")
    async def info() -> dict[str, Any]:
        """The layout (for drawing it) and the service's settings."""
        lay = svc.sc.layout
        return {"scenario": svc.sc.name, "fleet": svc.fleet, "time_scale": svc.time_scale,
                "rows": lay.rows, "cols": lay.cols, "delivery": lay.delivery,
                "kinds": lay.kinds.tolist(), "starts": lay.allowed_starts(),
                "goals": lay.allowed_goals(), "gain": list(svc.sc.dynamics.gain),
                "stop_distance": svc.sc.dynamics.stop_distance}

    @app.get("/api/state")
    async def state() -> dict[str, Any]:
        """The fleet now: robots (each with its status, ``cell``: the cell of its last
        command, which it may still be on its way to; ``x``, ``y``: where it last reported;
        ``to``: the point its command in flight leads to; ``removed``: when a failed robot's
        rescuer carried it off, after which it has no cell), boxes, order counts,
        recomputations."""
        async with svc.lock:  # (the engine is not changing)
            view = svc.view
        return {**view, "time": svc.now(), "command_latency_ms": svc.metrics.latency_ms(),
                "recompute_ms": svc.metrics.recompute_ms(),
                "recomputing_cycle_ms": svc.metrics.recomputing_ms(),
                "commit_ms": svc.metrics.commit_ms()}

    @app.get("/api/stream")
    async def stream(request: Request) -> StreamingResponse:
        """Server-sent events: the fleet's state at each change (at most 10 a second)."""

        async def events() -> AsyncIterator[str]:
            seen = -1
            while not svc.stopping:
                if await request.is_disconnected():
                    return
                await svc.wait_change(seen, 10.0)
                if svc.version == seen:
                    yield ": keep-alive\n\n"
                    continue
                seen = svc.version
                async with svc.lock:
                    view = svc.view
                yield f"event: state\ndata: {json.dumps(view)}\n\n"
                await asyncio.sleep(0.1)

        return StreamingResponse(events(), media_type="text/event-stream")

    @app.get("/metrics")
    async def metrics() -> Response:
        """Prometheus text format."""
        async with svc.lock:
            svc.view  # noqa: B018 - (brings the gauges up to date)
        return Response(svc.metrics.text(), media_type="text/plain; version=0.0.4")

    @app.get("/api/operator", responses=_errors(401, 403))
    async def check_operator(_: Operator) -> dict[str, Any]:
        """Whether the token is the operator's (403 if not)."""
        return {"operator": True}

    @app.post("/api/orders", status_code=202, responses=_errors(401, 403, 413, 422, 503))
    async def submit_order(body: OrderBody, _: Operator) -> dict[str, Any]:
        """Accept an order (journaled before this answer); its id."""
        async with svc.lock:
            svc.engine.check_order(body.item, body.start, body.goal)
        oid = await svc.submit("order", body.model_dump())
        return {"order": oid, "status": "queued"}

    @app.get("/api/orders/{oid}", responses=_errors(404, 422))
    async def order(oid: Annotated[int, Path(ge=1, le=10_000_000)]) -> dict[str, Any]:
        """An order's status and times; ``note`` says why (an order held in the queue: what
        it waits for; a dispatched one: what became of it)."""
        async with svc.lock:
            return svc.engine.order_status(oid)

    @app.post("/api/events", status_code=202,
              responses=_errors(401, 403, 409, 413, 422, 503))
    async def event(body: EventBody, _: Operator) -> dict[str, Any]:
        """A box fell on ``cell``, was cleared from it, or ``robot`` failed."""
        target = body.robot if body.kind == "failure" else body.cell
        if target is None:
            need = "robot" if body.kind == "failure" else "cell"
            raise RequestError(422, f"a {body.kind} needs '{need}'")
        async with svc.lock:
            svc.engine.check_event(body.kind, target)
        await svc.submit("event", {"kind": body.kind, "target": target})
        return {"accepted": True}

    @app.post("/api/robots/{r}/register", responses=_errors(401, 403, 404, 413, 422, 503))
    async def register(r: Annotated[int, Path(ge=1, le=10_000_000)], _: Operator,
                       body: RegisterBody | None = None) -> dict[str, Any]:
        """A robot joins: its token for its command and report endpoints."""
        async with svc.lock:
            allowed = svc.may_register(r)
        if not allowed:
            raise RequestError(404, f"robot {r} is neither in the fleet of {svc.fleet} nor "
                                    "wanted by the service")
        await svc.submit("register", {"robot": r, "speed": (body or RegisterBody()).speed})
        return {"robot": r, "token": svc.robot_token(r)}

    @app.get("/api/robots/{r}/command", responses=_errors(401, 403, 404, 422, 503))
    async def command(r: Robot, wait: Annotated[float, Query(ge=0.0, le=60.0)] = 0.0,
                      after: Annotated[int, Query(ge=0)] = 0) -> dict[str, Any]:
        """Robot ``r``'s command in flight (the same until reported), waiting up to ``wait``
        seconds for one newer than ``after``; ``status``: moving, idle, failed or done."""
        if not math.isfinite(wait):
            raise RequestError(422, "wait must be finite")
        while True:
            cmd = svc.commands.get(r)
            if cmd is not None and cmd["seq"] > after:
                return {"command": cmd, "status": "moving"}
            if svc.stopping:  # (not an empty answer, which would read as a poll timed out)
                raise RequestError(503, STOPPING)
            status = svc.robot_status(r)
            if wait <= 0 or status in ("failed", "done"):
                return {"command": None, "status": status}
            t0 = asyncio.get_running_loop().time()
            await svc.wait_robot(r, wait)
            wait -= asyncio.get_running_loop().time() - t0

    @app.post("/api/robots/{r}/reports", responses=_errors(401, 403, 404, 409, 413, 422, 503))
    async def report(r: Robot, body: ReportBody) -> dict[str, Any]:
        """Robot ``r`` reached the waypoint of command ``seq`` (journaled before this
        answer; a repeat is answered the same and taken once)."""
        if not svc.check_report(r, body.seq):
            return {"accepted": True, "repeat": True}
        await svc.submit("report", {"robot": r, **body.model_dump()})
        return {"accepted": True, "repeat": False}

    return app
