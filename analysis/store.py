"""SQLite store of Monte Carlo records: one transaction per finished run.

A batch that is killed loses at most the runs in flight; ``done()`` tells ``--resume`` which
``(sweep value, seed)`` pairs are already stored, and the primary keys forbid duplicates. One
process at a time writes a store (a lock on ``folder/.lock``); a store to resume is checked first
(SQLite's quick check, every table present), so that a damaged one is reported, never silently
recreated.
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from fleet.errors import FleetError
from fleet.operations.timeseries import SERIES_COLUMNS

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no lock
    fcntl = None  # type: ignore[assignment]

__all__ = ["RunStore", "TABLES", "read_config", "sweep_number", "sweep_order", "sweep_values",
           "world_values"]

TABLES = ("meta", "runs", "orders", "unfinished", "recomputations", "faults", "robots")
"""The tables every store has (``series`` too, from 2026-12-20 on: older stores get it empty)."""
_INTEGER = {"interval", "arrivals", "deliveries", "queue", "in_progress"}

# The time series of each run (fleet/operations/timeseries.py); created in older stores too.
_SERIES = ("CREATE TABLE IF NOT EXISTS series (sweep TEXT, seed INTEGER, "
           + ", ".join(f"{c} {'INTEGER' if c in _INTEGER else 'REAL'}" for c in SERIES_COLUMNS)
           + ", PRIMARY KEY (sweep, seed, interval));")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS runs (
    sweep TEXT, seed INTEGER, totals TEXT, accounted INTEGER, PRIMARY KEY (sweep, seed));
CREATE TABLE IF NOT EXISTS orders (
    sweep TEXT, seed INTEGER, ord INTEGER, robot INTEGER, item INTEGER, arrival REAL,
    dispatched REAL, picked REAL, delivered REAL, status TEXT, note TEXT,
    PRIMARY KEY (sweep, seed, ord));
CREATE TABLE IF NOT EXISTS unfinished (sweep TEXT, seed INTEGER, ord INTEGER, arrival REAL,
    reason TEXT);
CREATE TABLE IF NOT EXISTS recomputations (sweep TEXT, seed INTEGER, time REAL, cause TEXT,
    robots INTEGER, states INTEGER, rounds INTEGER, seconds REAL, outcome TEXT);
CREATE TABLE IF NOT EXISTS faults (sweep TEXT, seed INTEGER, kind TEXT, record TEXT);
CREATE TABLE IF NOT EXISTS robots (sweep TEXT, seed INTEGER, robot INTEGER, utilisation REAL,
    delivered INTEGER, PRIMARY KEY (sweep, seed, robot));
""" + _SERIES



class RunStore:
    """Records of a batch in ``folder/runs.sqlite``."""

    def __init__(self, folder: Path, *, existing: bool = False) -> None:
        """Open (``existing``: an existing store, checked; else a new one) and lock it."""
        folder = Path(folder)
        self.path = folder / "runs.sqlite"
        self._lock = _lock(folder)
        try:
            self.db = sqlite3.connect(self.path)
            if existing:
                ok = self.db.execute("PRAGMA quick_check").fetchone()[0]
                names = {r[0] for r in self.db.execute(
                    "SELECT name FROM sqlite_master WHERE type = 'table'")}
                if ok == "ok":
                    self.db.executescript(_SERIES)
            else:
                self.db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise FleetError(f"{folder}: runs.sqlite is not a fleet montecarlo store ({exc})") from exc
        if existing:
            if ok != "ok":
                raise FleetError(f"{folder}: runs.sqlite is damaged (SQLite quick check: "
                                 f"{str(ok)[:80]})")
            missing = [t for t in TABLES if t not in names]
            if missing:
                raise FleetError(f"{folder}: runs.sqlite lacks the table(s) {', '.join(missing)}: "
                                 "a damaged store, not resumed")

    def close(self) -> None:
        self.db.close()
        self._lock.close()

    def set_meta(self, key: str, value: Any) -> None:
        with self.db:
            self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value)))

    def meta(self, key: str) -> Any:
        try:
            row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
            return None if row is None else json.loads(row[0])
        except (sqlite3.DatabaseError, ValueError, TypeError) as exc:
            raise FleetError(f"{self.path}: meta {key!r} is damaged ({exc})") from exc

    def done(self) -> set[tuple[str, int]]:
        try:
            return {(str(s), int(k)) for s, k in self.db.execute("SELECT sweep, seed FROM runs")}
        except (sqlite3.DatabaseError, ValueError, TypeError) as exc:
            raise FleetError(f"{self.path}: the table of runs is damaged ({exc})") from exc

    def add(self, rec: dict[str, Any]) -> None:
        """Store one run's records atomically."""
        sw, seed = str(rec["sweep"]), int(rec["seed"])
        with self.db:
            self.db.execute("INSERT INTO runs VALUES (?, ?, ?, ?)",
                            (sw, seed, json.dumps(rec["totals"]), int(rec["accounted"])))
            self.db.executemany(
                "INSERT INTO orders VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [(sw, seed, o["order"], o["robot"], o["item"], o["arrival"], o["dispatched"],
                  o["picked"], o["delivered"], o["status"], o["note"]) for o in rec["orders"]])
            self.db.executemany(
                "INSERT INTO unfinished VALUES (?, ?, ?, ?, ?)",
                [(sw, seed, u["order"], u["arrival"], u["reason"]) for u in rec["unfinished"]])
            self.db.executemany(
                "INSERT INTO recomputations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [(sw, seed, r["time"], r["cause"], r["robots"], r["states"], r["rounds"],
                  r["seconds"], r["outcome"]) for r in rec["recomputations"]])
            self.db.executemany(
                "INSERT INTO robots VALUES (?, ?, ?, ?, ?)",
                [(sw, seed, x["robot"], x["utilisation"], x["delivered"])
                 for x in rec.get("robots", [])])
            self.db.executemany(
                f"INSERT INTO series VALUES (?, ?{', ?' * len(SERIES_COLUMNS)})",
                [(sw, seed, *(x[c] for c in SERIES_COLUMNS)) for x in rec.get("series", [])])
            self.db.executemany(
                "INSERT INTO faults VALUES (?, ?, ?, ?)",
                [(sw, seed, "box", json.dumps(b)) for b in rec["boxes"]]
                + [(sw, seed, "failure", json.dumps(f)) for f in rec["failures"]])

    def totals(self) -> dict[str, list[dict[str, Any]]]:
        out: dict[str, list[dict[str, Any]]] = {}
        try:
            for sw, seed, tot in self.db.execute(
                    "SELECT sweep, seed, totals FROM runs ORDER BY sweep, seed"):
                t = json.loads(tot)
                if not isinstance(t, dict):
                    raise ValueError(f"the totals of run {sw}/{seed} are not a mapping")
                out.setdefault(sw, []).append(t)
        except (sqlite3.DatabaseError, ValueError, TypeError) as exc:
            raise FleetError(f"{self.path}: the table of runs is damaged ({exc})") from exc
        return out


def read_config(db: sqlite3.Connection) -> Any:
    """The batch configuration stored in ``meta`` (as ``fleet montecarlo`` wrote it), read
    without taking the batch's lock (reports read a batch while it runs); ``ValueError`` if it
    is missing or not JSON."""
    row = db.execute("SELECT value FROM meta WHERE key = 'config'").fetchone()
    if row is None:
        raise ValueError("it holds no batch configuration (meta 'config')")
    return json.loads(row[0])


def world_values(cfg: Any, key: str) -> dict[str, Any]:
    """Per sweep value, the batch's ``world.<key>`` as run (after its overrides), where set."""
    data = cfg.get("data") if isinstance(cfg, dict) else None
    out: dict[str, Any] = {}
    for sw, doc in (data if isinstance(data, dict) else {}).items():
        world = doc.get("world") if isinstance(doc, dict) else None
        if isinstance(world, dict) and key in world:
            out[str(sw)] = world[key]
    return out


def sweep_number(text: str) -> int | float | None:
    """A sweep value as a finite number (an int if written as one), or ``None``."""
    try:
        x = float(text)
    except ValueError:
        return None
    if not math.isfinite(x):
        return None
    return int(x) if x.is_integer() and "." not in text and "e" not in text.lower() else x


def sweep_values(values: Sequence[str]) -> list[Any]:
    """The sweep values as numbers if every one is (ints if all are), else as given."""
    nums = [sweep_number(v) for v in values]
    if values and all(n is not None for n in nums):
        if all(isinstance(n, int) for n in nums):
            return nums
        return [float(n) for n in nums if n is not None]
    return list(values)


def sweep_order(values: Sequence[str]) -> list[str]:
    """The sweep values by number if every one is a number (5, 10, 15), else in the order
    given."""
    nums = sweep_values(values)
    if all(isinstance(n, (int, float)) for n in nums):
        return [v for _, v in sorted(zip(nums, values, strict=True), key=lambda p: p[0])]
    return list(values)


def _lock(folder: Path) -> IO[str]:
    """An exclusive lock on ``folder/.lock``, held while the file is open."""
    try:
        f = open(folder / ".lock", "w")  # noqa: SIM115 - held for the store's lifetime
    except OSError as exc:
        raise FleetError(f"{folder}: cannot lock the store ({exc.strerror})") from exc
    if fcntl is not None:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            f.close()
            raise FleetError(f"{folder}: another fleet montecarlo is writing to this batch") from exc
    return f
