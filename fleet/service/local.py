"""A ``fleet serve`` process on a free loopback port, and what its journal recorded: for the
service's end-to-end tests and its load benchmark (each starts and stops its own server;
requests go to 127.0.0.1 only).

Examples
--------
>>> from pathlib import Path
>>> import tempfile
>>> with tempfile.TemporaryDirectory() as tmp, serving(Path(tmp) / "j", "case_study") as srv:
...     srv.url.startswith("http://127.0.0.1:")
True
"""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx

from fleet.errors import FleetError
from fleet.physical.dynamics import PointMass
from fleet.physical.trajectory import TrajectoryReport, check_trajectories
from fleet.service.journal import Journal, Loaded
from fleet.service.snapshot import move_from_row

__all__ = ["LOCAL_TOKEN", "LocalServer", "free_port", "start", "stop", "serving",
           "journal_trajectories"]

LOCAL_TOKEN = "local-operator-token-0123456789"
"""The operator token of the servers started here."""
START_SECONDS = 60.0
"""How long a server is given to answer before :func:`start` gives up."""


@dataclass(frozen=True)
class LocalServer:
    """A running ``fleet serve`` process."""

    url: str
    proc: subprocess.Popen[bytes]
    journal: Path

    def kill(self) -> None:
        """``kill -9``."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)


def free_port() -> int:
    """A loopback port free now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start(journal: Path, *args: str, port: int | None = None, scale: float = 20.0) -> LocalServer:
    """Start ``fleet serve ARGS`` with ``journal`` at time scale ``scale``; returns once it
    answers (raises :class:`~fleet.errors.FleetError` if it exits or does not answer)."""
    port = port or free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "cli", "serve", *args, "--port", str(port), "--journal",
         str(journal), "--token", LOCAL_TOKEN, "--time-scale", str(scale)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + START_SECONDS
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            err = proc.stderr.read().decode(errors="replace")[-800:] if proc.stderr else ""
            raise FleetError(f"fleet serve exited: {err.strip()}")
        with contextlib.suppress(httpx.TransportError):
            if httpx.get(f"{url}/api/info", timeout=2, trust_env=False).status_code == 200:
                return LocalServer(url, proc, journal)
        time.sleep(0.1)
    proc.kill()
    raise FleetError(f"fleet serve did not answer within {START_SECONDS:g} s")


def stop(s: LocalServer) -> str:
    """Stop the server as Ctrl-C does (killed if it has not stopped after 20 s); what it
    wrote to its standard error."""
    if s.proc.poll() is None:
        s.proc.send_signal(signal.SIGINT)
        try:
            s.proc.wait(20)
        except subprocess.TimeoutExpired:
            s.proc.kill()
            s.proc.wait(10)
    return s.proc.stderr.read().decode(errors="replace") if s.proc.stderr else ""


@contextlib.contextmanager
def serving(journal: Path, *args: str, scale: float = 20.0) -> Iterator[LocalServer]:
    """:func:`start`, then :func:`stop` on leaving."""
    s = start(journal, *args, scale=scale)
    try:
        yield s
    finally:
        stop(s)


def journal_trajectories(journal: Path, pm: PointMass, delivery: int, cols: int
                         ) -> tuple[Loaded, TrajectoryReport]:
    """The journal's content and the trajectory checker on every move the robots reported."""
    j = Journal(journal)
    try:
        got = j.load(moves=True)
    finally:
        j.close()
    moves = [move_from_row(r) for r in got.moves]
    robots = sorted({m.robot for m in moves})
    end = max((m.report for m in moves), default=0.0)
    # (a failed robot picked up by its rescuer is no body from the docking on)
    removed = {r: t for r, t in got.parts.get("maps", {}).get("removed", [])}
    return got, check_trajectories(moves, pm, robots, t_end=end, delivery=delivery, cols=cols,
                                   removed=removed)
