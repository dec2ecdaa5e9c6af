"""A ``fleet serve`` process on a free loopback port, for the service's end-to-end tests (every
test starts and stops its own server; requests go to 127.0.0.1 only)."""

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

from fleet.physical.dynamics import PointMass
from fleet.physical.trajectory import TrajectoryReport, check_trajectories
from fleet.service.journal import Journal, Loaded
from fleet.service.snapshot import move_from_row
from tests.conftest import ROOT

TOKEN = "test-operator-token-0123456789"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Server:
    url: str
    proc: subprocess.Popen[bytes]
    journal: Path

    def kill(self) -> None:
        """``kill -9``."""
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)


def start(journal: Path, *args: str, port: int | None = None, scale: float = 20.0) -> Server:
    port = port or free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "cli", "serve", *args, "--port", str(port), "--journal",
         str(journal), "--token", TOKEN, "--time-scale", str(scale)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"fleet serve exited: {proc.stderr.read().decode()[-800:]}"
                               if proc.stderr else "fleet serve exited")
        with contextlib.suppress(httpx.TransportError):
            if httpx.get(f"{url}/api/info", timeout=2, trust_env=False).status_code == 200:
                return Server(url, proc, journal)
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError("fleet serve did not answer within 60 s")


@contextlib.contextmanager
def serving(journal: Path, *args: str, scale: float = 20.0) -> Iterator[Server]:
    s = start(journal, *args, scale=scale)
    try:
        yield s
    finally:
        stop(s)


def stop(s: Server) -> None:
    if s.proc.poll() is None:
        s.proc.send_signal(signal.SIGINT)
        try:
            s.proc.wait(20)
        except subprocess.TimeoutExpired:
            s.proc.kill()
            s.proc.wait(10)


def journal_trajectories(journal: Path, pm: PointMass, delivery: int, cols: int
                         ) -> tuple[Loaded, TrajectoryReport]:
    """The journal's content and the trajectory checker on every move the robots reported."""
    j = Journal(journal)
    try:
        got = j.load()
    finally:
        j.close()
    moves = [move_from_row(r) for r in got.moves]
    robots = sorted({m.robot for m in moves})
    end = max((m.report for m in moves), default=0.0)
    # (a failed robot picked up by its rescuer is no body from the docking on)
    removed = {r: t for r, t in got.parts.get("maps", {}).get("removed", [])}
    return got, check_trajectories(moves, pm, robots, t_end=end, delivery=delivery, cols=cols,
                                   removed=removed)
