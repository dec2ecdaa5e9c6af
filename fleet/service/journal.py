"""The service's journal: every accepted input and each cycle's outcome, in SQLite (WAL).

Each cycle of the engine is one transaction, committed before any of its inputs (an order, a
box, a clear, a failure, a robot's registration or report) is acknowledged and before any of
its commands is handed to a robot: the inputs it applied are appended, the parts of its state
that changed (:mod:`fleet.service.snapshot`) replace their old values, the moves reported are
appended, and the last input applied is noted. So the journal grows with the inputs and the
moves only, not with the number of cycles, and after a crash (``kill -9``) it holds every
acknowledged input and every command a robot may be carrying out. Restarting with it
(:meth:`Journal.load`) gives the last state committed (and the inputs journaled after it, which
the restarted engine applies again, in order: those taken while a recomputation ran), without
reading the day's reports and moves. A journal also keeps a salted HMAC of its service's
operator token (:meth:`Journal.claim_token`): the robots' tokens derive from it.

By default commits use ``synchronous=FULL``: in WAL mode a commit is on the disk when it
returns, so an acknowledgement survives a power cut too. With ``sync="normal"`` a commit is in
the operating system's hands when it returns: it survives a crash of the service (``kill -9``)
but not of the machine, and costs no wait for the disk (BENCHMARKS.md measures both). Either
way the log is copied into the database (checkpointed) by a thread of the journal's own, not by
the commit that happens to fill it.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import os
import secrets
import sqlite3
import threading
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fleet.errors import FleetError

__all__ = ["JournalError", "TokenMismatchError", "Journal", "Loaded", "INPUT_KINDS", "SYNC",
           "CHECKPOINT_EVERY"]

SYNC = ("full", "normal")
"""Durability levels: on the disk at each commit, or with the operating system."""

INPUT_KINDS = ("order", "event", "report", "register")
"""What the journal records as inputs."""

CHECKPOINT_EVERY = 0.5
"""Seconds between two checkpoints of the journal's write-ahead log, in a thread of its own."""
_RESTART_FRAMES = 16_384
"""Pages in the write-ahead log (4 KiB each) beyond which a checkpoint that could not copy them
all waits for the writer and starts the log again (the log does not grow without bound)."""

_SCHEMA = """
create table if not exists meta (key text primary key, value text not null);
create table if not exists inputs (
    seq integer primary key, wall real not null, t real not null, kind text not null,
    body text not null);
create table if not exists parts (key text primary key, value text not null);
create table if not exists moves (seq integer primary key, row text not null);
create index if not exists inputs_kept on inputs(seq) where kind != 'report';
"""


class JournalError(FleetError):
    """The journal cannot be opened or belongs to another service (names the file)."""


class TokenMismatchError(JournalError):
    """The journal was started under another operator token (:meth:`Journal.claim_token`);
    ``given``: whether the operator gave the token refused (else it was generated for a
    start without one)."""

    def __init__(self, path: Path, given: bool = True) -> None:
        what = "another operator token: pass that one" if given else (
            "an operator token and none was given: pass it")
        super().__init__(
            f"journal {path}: its service has {what} (--token or FLEET_TOKEN), or start "
            "with a new one with --new-token (registered robots then register again)")
        self.path = path
        self.given = given


@dataclass
class Loaded:
    """What a journal holds: the state at its last cycle and the inputs after it."""

    header: dict[str, Any]
    parts: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Each part's last value (robots, orders, maps)."""
    moves: list[list[Any]] = field(default_factory=list)
    """Every reported move, as rows (read only if asked: a restart needs none)."""
    orders: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    """Every accepted order (input seq, body), in acceptance order."""
    registered: dict[int, float] = field(default_factory=dict)
    """Robot -> speed factor, from the registrations."""
    applied: int = 0
    """The last input seq the last cycle had applied."""
    pending: list[tuple[int, str, dict[str, Any]]] = field(default_factory=list)
    """Inputs accepted after that cycle (seq, kind, body), to apply again."""
    time: float = 0.0
    """Service time of the last entry."""
    wall: float | None = None
    """Wall-clock time of the last entry (``None``: a new journal)."""


class Journal:
    """An open journal; a new file is created with ``header``, an existing one must match it
    (the same scenario and fleet). Without ``header`` an existing journal is opened to read it
    (:meth:`load`)."""

    def __init__(self, path: str | Path, header: Mapping[str, Any] | None = None, *,
                 sync: str = "full") -> None:
        self.path = Path(path)
        if sync not in SYNC:
            raise JournalError(f"journal sync {sync!r}: expected one of {', '.join(SYNC)}")
        if header is None and not self.path.is_file():
            raise JournalError(f"journal {self.path}: no such file")
        self._lock = _take_lock(self.path) if header is not None else None
        self._checkpoints: _Checkpoints | None = None
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
            self._db.execute("pragma journal_mode=wal")
            self._db.execute(f"pragma synchronous={sync}")
            self._db.executescript(_SCHEMA)
            row = self._db.execute("select value from meta where key='header'").fetchone()
        except sqlite3.Error as e:
            self._release()
            raise JournalError(f"journal {self.path}: cannot be opened ({e})") from None
        if row is None:
            if header is None:
                self.close()
                raise JournalError(f"journal {self.path}: not a journal of fleet serve")
            self._db.execute("insert into meta values ('header', ?)", (json.dumps(dict(header)),))
            self.header = dict(header)
        else:
            # (a restart reads the day's record: a page damaged anywhere, even outside the
            # tables read, is refused rather than taken silently)
            try:
                check = self._db.execute("pragma quick_check(1)").fetchone()
            except sqlite3.DatabaseError as e:
                check = (str(e),)
            if check is None or check[0] != "ok":
                self.close()
                said = " ".join(str(check[0] if check else "no answer").split())
                said = said.removeprefix("*** in database main *** ")
                raise JournalError(f"journal {self.path}: damaged (SQLite's integrity check: "
                                   f"{said[:80]}); restore it from a copy")
            self.header = json.loads(row[0])
            want = dict(header) if header is not None else self.header
            for key in ("scenario", "fleet"):
                if self.header.get(key) != want.get(key):
                    self.close()
                    raise JournalError(
                        f"journal {self.path}: written for {key} {self.header.get(key)!r}, "
                        f"not {want.get(key)!r}")
        self._last: dict[str, str] = {}
        row = self._db.execute("select value from meta where key='applied'").fetchone()
        self.applied = int(row[0]) if row else 0
        """The last input seq a committed cycle applied."""
        if header is not None:
            # SQLite copies the log into the database in the commit that takes it past 1,000
            # pages, and the commands waiting for that commit wait for the copy too: a thread
            # of the journal does it instead (BENCHMARKS.md: the large map's first 120 s,
            # commit p99 5.1-5.6 -> 3.5-3.8 ms). If the thread cannot have a connection,
            # the commits go on checkpointing (the log must not grow until the journal closes).
            try:
                self._checkpoints = _Checkpoints(self.path, sync)
            except sqlite3.Error:
                pass
            else:
                self._db.execute("pragma wal_autocheckpoint=0")

    def close(self) -> None:
        if self._checkpoints is not None:
            self._checkpoints.stop()
            self._checkpoints = None
        self._db.close()
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            os.close(self._lock)  # (the lock goes with its descriptor)
            self._lock = None

    def claim_token(self, token: str, *, replace: bool = False, given: bool = True) -> None:
        """Bind the journal to the operator's ``token``: the robots' tokens derive from it, so a
        restart under another one would leave every registered robot refused. A journal
        without a token yet (new, or from before this check) takes ``token``; one with
        another raises :class:`TokenMismatchError` (``given``: whether the operator gave
        ``token``, for its message), unless ``replace`` (the robots then register again).
        Only a salted HMAC of the token is stored."""
        row = self._db.execute("select value from meta where key='token'").fetchone()
        if row is not None and not replace:
            try:
                held = json.loads(row[0])
                same = hmac.compare_digest(_mac(bytes.fromhex(held["salt"]), token),
                                           str(held["mac"]))
            except (ValueError, KeyError, TypeError):
                self.close()
                raise JournalError(f"journal {self.path}: its operator token record is "
                                   "damaged (--new-token writes a new one)") from None
            if same:
                return
            self.close()
            raise TokenMismatchError(self.path, given)
        salt = secrets.token_bytes(16)
        self._db.execute("insert or replace into meta values ('token', ?)",
                         (json.dumps({"salt": salt.hex(), "mac": _mac(salt, token)}),))

    def add_cycle(self, inputs: Iterable[tuple[str, float, Mapping[str, Any]]], t: float,
                  parts: Mapping[str, str], moves: list[list[Any]], *, replayed: int = 0
                  ) -> list[int]:
        """Commit a cycle in one transaction: the new inputs it applied ``(kind, service time,
        body)``, the parts that differ from the last written, the moves reported, and the last
        input applied (``replayed``: the last of the inputs journaled earlier that it applied
        again); returns the new inputs' sequence numbers."""
        changed = {k: v for k, v in parts.items() if self._last.get(k) != v}
        wall = time.time()
        with _transaction(self._db) as db:
            seqs = _insert(db, inputs, wall)
            applied = max(seqs[-1] if seqs else 0, replayed, self.applied)
            db.executemany("insert or replace into parts values (?, ?)", changed.items())
            db.executemany("insert into moves(row) values (?)",
                           [(json.dumps(m),) for m in moves])
            db.executemany("insert or replace into meta values (?, ?)",
                           [("applied", str(applied)), ("time", repr(t)),
                            ("wall", repr(wall))])
        self._last.update(changed)
        self.applied = applied
        return seqs

    def add_inputs(self, inputs: Iterable[tuple[str, float, Mapping[str, Any]]]) -> list[int]:
        """Commit inputs ``(kind, service time, body)`` that no cycle has applied yet (taken
        while a recomputation runs: a restart applies them again, in order, as it does any
        input after the last cycle); their sequence numbers."""
        with _transaction(self._db) as db:
            return _insert(db, inputs, time.time())

    def load(self, *, moves: bool = False) -> Loaded:
        """The journal's content (see :class:`Loaded`; the reported moves with ``moves``).

        A day's journal holds millions of reports: the restart reads the orders and
        registrations (an index of the inputs that are not reports) and the inputs after the
        last cycle, not the reports before it, nor (unless asked) the moves. A damaged journal
        raises :class:`JournalError` (and is closed)."""
        try:
            return self._load(moves)
        except (sqlite3.DatabaseError, ValueError, KeyError, TypeError) as e:
            self.close()
            raise JournalError(f"journal {self.path}: damaged ({type(e).__name__}: "
                               f"{str(e)[:80]}); restore it from a copy") from None

    def _load(self, moves: bool) -> Loaded:
        out = Loaded(dict(self.header))
        db = self._db
        meta = dict(db.execute("select key, value from meta where key != 'header'").fetchall())
        if "applied" in meta:
            out.applied, out.time = int(meta["applied"]), float(meta["time"])
            out.wall = float(meta["wall"])
        for k, v in db.execute("select key, value from parts"):
            out.parts[k] = json.loads(v)
            self._last[k] = v
        if moves:
            out.moves = [json.loads(r) for (r,) in db.execute("select row from moves order by seq")]
        kept = db.execute("select seq, wall, t, kind, body from inputs where kind != 'report' "
                          "order by seq").fetchall()
        after = db.execute("select seq, wall, t, kind, body from inputs where seq > ? "
                           "order by seq", (out.applied,)).fetchall()
        for seq, _, _, kind, body in kept:
            d = json.loads(body)
            if kind == "order":
                out.orders.append((seq, d))
            elif kind == "register":
                out.registered[int(d["robot"])] = float(d["speed"])
        for seq, wall, t, kind, body in after:
            out.pending.append((seq, kind, json.loads(body)))
            if out.wall is None or wall >= out.wall:
                out.time, out.wall = max(out.time, t), wall
        return out


class _Checkpoints:
    """Checkpoints of a journal's write-ahead log every :data:`CHECKPOINT_EVERY` seconds, on a
    connection of their own in a thread of their own: a passive checkpoint copies what it can
    without waiting for the writer (who goes on appending meanwhile, as WAL mode allows)."""

    def __init__(self, path: Path, sync: str) -> None:
        """Raises :class:`sqlite3.Error` if the connection cannot be opened (no thread then)."""
        db = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
        try:
            db.execute(f"pragma synchronous={sync}")
        except sqlite3.Error:
            db.close()
            raise
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(db,),
                                        name="journal checkpoints", daemon=True)
        self._thread.start()

    def _run(self, db: sqlite3.Connection) -> None:
        try:
            while not self._stop.wait(CHECKPOINT_EVERY):
                _checkpoint(db)
        finally:
            db.close()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


@contextlib.contextmanager
def _transaction(db: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    """One write transaction on ``db``: committed, or rolled back if the block raises."""
    db.execute("begin immediate")
    try:
        yield db
        db.execute("commit")
    except BaseException:
        db.execute("rollback")
        raise


def _insert(db: sqlite3.Connection, inputs: Iterable[tuple[str, float, Mapping[str, Any]]],
            wall: float) -> list[int]:
    """Append ``inputs`` (in a transaction of the caller's); their sequence numbers."""
    seqs = []
    for kind, t, body in inputs:
        cur = db.execute("insert into inputs(wall, t, kind, body) values (?, ?, ?, ?)",
                         (wall, t, kind, json.dumps(dict(body))))
        seqs.append(int(cur.lastrowid or 0))
    return seqs


def _checkpoint(db: sqlite3.Connection) -> tuple[int, int]:
    """One checkpoint of the journal open in ``db``: its log's pages and how many of them are
    in the database now (``-1, -1``: it failed this time; the writer's own commits say if
    the disk has a real problem)."""
    try:
        _, log, done = db.execute("pragma wal_checkpoint(PASSIVE)").fetchone()
        if log > _RESTART_FRAMES and done < log:
            _, log, done = db.execute("pragma wal_checkpoint(RESTART)").fetchone()
    except sqlite3.Error:
        return -1, -1
    return int(log), int(done)


def _mac(salt: bytes, token: str) -> str:
    """What a journal keeps of an operator token: its HMAC under the journal's salt."""
    return hmac.new(salt, token.encode(), hashlib.sha256).hexdigest()


def _take_lock(path: Path) -> int | None:
    """Hold ``PATH.lock`` exclusively for as long as the journal is open for writing (raises
    :class:`JournalError` if another process holds it): two services on one journal would
    number their orders alike and lose one of each pair. A file of its own, since closing
    any other descriptor of the database would drop SQLite's own locks; ``None`` where the
    system has no ``flock``."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    lock = path.with_name(path.name + ".lock")
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o600)
    except OSError as e:
        raise JournalError(f"journal {path}: cannot create its lock file ({e.strerror})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise JournalError(f"journal {path}: in use by another fleet serve (stop it first)"
                           ) from None
    return fd
