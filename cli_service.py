"""``fleet serve`` and ``fleet robots``: the scheduling service and its robot clients.

The commands' arguments are added to the main parser by :func:`add_commands` (:mod:`cli`).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import os
import socket
import sys
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from fleet.errors import FleetError

__all__ = ["add_commands", "default_fleet"]

DEFAULT_PORT = 8000


def default_fleet(sc: Any) -> int:
    """The world's fleet size, or the number of robots the scenario's batches name."""
    if sc.world is not None and "fleet" in sc.world:
        return int(sc.world["fleet"])
    return max((t.robot for t in sc.tasks()), default=10)


def _token(args: argparse.Namespace) -> str | None:
    """The operator token given (``None``: none, the service generates one)."""
    token = args.token or os.environ.get("FLEET_TOKEN")
    if token is not None and (not 16 <= len(token) <= 200 or not token.isprintable()
                              or " " in token):
        raise FleetError("--token / FLEET_TOKEN: give 16 to 200 printable characters, no spaces")
    return token


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _check_port(host: str, port: int) -> None:
    """Refuse, in one line, an address that cannot be bound (in use, not this machine's)."""
    try:
        info = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
        with socket.socket(info[0], socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(info[4])
    except OSError as e:
        raise FleetError(f"--host {host} --port {port}: cannot listen there "
                         f"({e.strerror or e})") from None


def _server_class() -> type:
    import uvicorn

    class Server(uvicorn.Server):
        """uvicorn's server, which tells the service at once when it is asked to stop: the
        robots' long-polls then return within uvicorn's grace period instead of being
        cancelled at its end (a traceback in the log)."""

        def __init__(self, config: Any, svc: Any) -> None:
            super().__init__(config)
            self.svc = svc

        def handle_exit(self, sig: int, frame: Any) -> None:
            super().handle_exit(sig, frame)
            with contextlib.suppress(RuntimeError):  # (no loop running yet: nothing waits)
                asyncio.get_running_loop().call_soon_threadsafe(self.svc.stop)

    return Server


def _cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from cli import _scenario_path, _Terminated
    from fleet.config.io import load_scenario
    from fleet.config.outputs import safe_name
    from fleet.service.app import create_app
    from fleet.service.server import Service

    path = _scenario_path(args)
    sc = load_scenario(path)
    fleet = args.fleet or default_fleet(sc)
    token = _token(args)
    journal = Path(args.journal or f"fleet-serve-{safe_name(sc.name)}.journal")
    if journal.exists() and not journal.is_file():
        raise FleetError(f"--journal {journal}: not a file")
    if not journal.parent.is_dir():
        raise FleetError(f"--journal {journal}: folder {journal.parent} does not exist")
    window = args.batching_window
    if window is None:
        window = float(sc.world.get("batching_window", 0.0)) if sc.world else 0.0
    _check_port(args.host, args.port)  # (first: a refused start writes no journal)
    svc = Service(sc, fleet=fleet, journal=journal, token=token, time_scale=args.time_scale,
                  mode=args.mode, seed=args.seed, window=window, sync=args.sync,
                  new_token=args.new_token, say=lambda msg: None)
    url = f"http://{args.host}:{args.port}"
    print(f"fleet serve: {sc.name} ({path}), {fleet} robots, journal {journal}"
          + (" (restored)" if svc.restarted else ""), flush=True)
    if svc.token_generated:
        print(f"  operator token (pass --token or FLEET_TOKEN to keep it): {svc.token}",
              flush=True)
    if args.new_token and svc.restarted:
        print("  operator token replaced: robots registered before register again", flush=True)
    if not _loopback(args.host):
        print(f"  warning: serving on {args.host}, not a loopback address", file=sys.stderr)
    print(f"  {url}/ live page, {url}/docs API, {url}/metrics", flush=True)
    config = uvicorn.Config(create_app(svc), host=args.host, port=args.port, log_level="warning",
                            access_log=False, timeout_graceful_shutdown=2)
    server = _server_class()(config, svc)
    # (the engine's cycles run in a worker thread beside the event loop: with Python's
    # default 5 ms switch interval a thread waiting for the interpreter lock adds up to that
    # to a command's latency each time it hands over)
    sys.setswitchinterval(0.0005)
    # (uvicorn raises the signal again once it has stopped: that is the stop asked for)
    with contextlib.suppress(KeyboardInterrupt, _Terminated):
        server.run()
    return 0 if server.started else 2


def _cmd_robots(args: argparse.Namespace) -> int:
    from cli import _scenario_path
    from fleet.config.io import load_scenario
    from fleet.operations.world import world_from_dict
    from fleet.service.clients import run_clients
    from fleet.service.feed import scenario_feed, world_feed

    parts = urlsplit(args.url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise FleetError(f"URL {args.url!r}: expected http://HOST:PORT")
    token = args.token or os.environ.get("FLEET_TOKEN")
    if not token:
        raise FleetError("--token / FLEET_TOKEN: the operator token of the service is needed")
    path = _scenario_path(args)
    sc = load_scenario(path)
    failure_rate, unit = 0.0, 1.0
    if args.no_orders:
        feed = []
    elif sc.batches:
        feed = scenario_feed(sc)
    elif sc.world is not None:
        cfg = world_from_dict(sc.world, str(path))
        feed = world_feed(sc, cfg, args.seed, args.horizon or cfg.horizon)
        failure_rate, unit = cfg.failure_rate, cfg.time_unit_seconds
    else:
        raise FleetError(f"{path}: no batches and no world section: no orders to send")
    if args.failure_rate is not None:
        failure_rate = args.failure_rate
    lo, hi = args.speed_min, args.speed_max
    if not 0 < lo <= hi:
        raise FleetError(f"--speed-min {lo} / --speed-max {hi}: need 0 < min <= max")
    robots = args.robots or default_fleet(sc)
    print(f"fleet robots: {robots} robots and {len(feed)} orders and events for {args.url}",
          flush=True)
    st = run_clients(args.url.rstrip("/"), token, robots, feed, seed=args.seed,
                     speed_range=(lo, hi), delay=args.delay, failure_rate=failure_rate,
                     time_unit_seconds=unit, max_seconds=args.max_seconds,
                     say=lambda msg: print(f"  {msg}", flush=True))
    o = st.final.get("orders", {})
    o0 = st.before.get("orders", {})
    left = sum(o.get(k, 0) for k in ("queued", "held", "open", "carried"))
    rt = sorted(st.report_ms)
    lat = st.final.get("command_latency_ms") or {}

    def ms(x: float | None) -> str:
        return "-" if x is None else f"{x:.1f}"

    def q(p: float) -> float | None:
        return rt[min(len(rt) - 1, int(p * len(rt)))] if rt else None

    done = {k: o.get(k, 0) - o0.get(k, 0) for k in ("delivered", "impossible")}
    earlier = "" if not o0.get("delivered") and not o0.get("impossible") else (
        f" (the service's totals, with its earlier orders: {o.get('delivered', 0)} delivered, "
        f"{o.get('impossible', 0)} impossible)")
    print(f"  robots {st.robots}, moves {st.moves}, breakdowns {st.failures}, orders this "
          f"command sent {st.orders_sent}; the service's orders in this run (any client's): "
          f"delivered {done['delivered']}, impossible {done['impossible']}, unfinished "
          f"{left}{earlier}")
    print(f"  report round trip (ms): median {ms(q(0.5))}, p99 {ms(q(0.99))}; command latency "
          f"(ms): p50 {ms(lat.get('p50'))}, p99 {ms(lat.get('p99'))}")
    for line in st.refused[:5]:
        print(f"  refused: {line}")
    return 0 if left == 0 and not st.refusals else 1


def add_commands(sub: Any, within: Any) -> None:
    """Add ``serve`` and ``robots`` to the subcommands ``sub`` (``within``: the numeric
    argument type of :mod:`cli`)."""
    from fleet.service.journal import SYNC
    from fleet.supervision.isupcon import MODES

    sv = sub.add_parser("serve", help="the scheduling service: orders in, commands out, "
                        "reports back (HTTP/JSON, live page, journal)")
    sv.add_argument("scenario", nargs="?", help="scenario YAML: its layout (default: the case "
                    "study)")
    sv.add_argument("--host", default="127.0.0.1", help="address to bind (loopback by default)")
    sv.add_argument("--port", type=within(1, 65535, int), default=DEFAULT_PORT, help="TCP port")
    sv.add_argument("--journal", metavar="FILE", help="SQLite journal; restarting with it "
                    "restores the state (default: fleet-serve-NAME.journal here)")
    sv.add_argument("--sync", choices=SYNC, default="full",
                    help="journal durability: each commit on the disk (survives a power cut), "
                         "or with the OS (survives a crash of the service; no disk wait)")
    sv.add_argument("--token", help="operator token for orders, events and registration "
                    "(default: FLEET_TOKEN, or a new random one, printed); a journal "
                    "keeps the token it was started with")
    sv.add_argument("--new-token", action="store_true",
                    help="replace the journal's operator token by this one (robots registered "
                         "under the old one register again)")
    sv.add_argument("--fleet", type=within(1, 5000, int), default=None,
                    help="robots 1..N take orders (default: the world's fleet, or the "
                         "scenario's robots)")
    sv.add_argument("--time-scale", type=within(0.01, 1000.0), default=1.0,
                    help="service seconds per wall-clock second (robot clients follow it)")
    sv.add_argument("--batching-window", type=within(0.0, 3600.0), default=None,
                    help="dispatch queued orders this long (time units) after the first one "
                         "could go (default: the world's batching_window, else 0)")
    sv.add_argument("--mode", choices=MODES, default="default", help="iSupCon mode")
    sv.add_argument("--seed", type=int, default=0, help="seed of the searches")
    sv.set_defaults(func=_cmd_serve)

    rb = sub.add_parser("robots", help="point-mass robots (and the scenario's orders) as "
                        "clients of a running fleet serve")
    rb.add_argument("url", nargs="?", default=f"http://127.0.0.1:{DEFAULT_PORT}",
                    help="the service")
    rb.add_argument("scenario", nargs="?", help="scenario YAML whose batches or world section "
                    "give the orders (default: the case study)")
    rb.add_argument("--robots", type=within(1, 5000, int), default=None,
                    help="robot clients 1..N (default: the scenario's fleet)")
    rb.add_argument("--token", help="the service's operator token (default: FLEET_TOKEN)")
    rb.add_argument("--seed", type=int, default=0, help="seed of orders, speeds, delays, "
                    "breakdowns")
    rb.add_argument("--speed-min", type=within(0.01, 10.0), default=1.0,
                    help="robot speed factors from ...")
    rb.add_argument("--speed-max", type=within(0.01, 10.0), default=1.0, help="... to")
    rb.add_argument("--delay", type=within(0.0, 100.0), default=0.0,
                    help="mean random delay before each move (time units)")
    rb.add_argument("--failure-rate", type=within(0.0, 100.0), default=None,
                    help="breakdowns per robot-hour of moving (default: the world's, else 0)")
    rb.add_argument("--horizon", type=within(1.0, 1e7), default=None,
                    help="a world's orders up to this time (default: its horizon)")
    rb.add_argument("--no-orders", action="store_true", help="robots only; orders come "
                    "from elsewhere")
    rb.add_argument("--max-seconds", type=within(1.0, 1e7), default=float("inf"),
                    help="stop after this many wall-clock seconds (default: when every order "
                         "is finished)")
    rb.set_defaults(func=_cmd_robots)
