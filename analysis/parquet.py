"""A batch's records as Parquet tables with real columns (pyarrow), for pandas and friends.

``fleet montecarlo`` stores its runs in SQLite (``runs.sqlite``: one transaction per run, so an
interrupted batch resumes); :func:`export_batch` writes the same records as Parquet files in
``tables/`` next to it, one per table, with typed columns: the per-run totals (stored in SQLite
as one JSON text per run) become one column each, the faults' records (boxes, failures) too,
and the sweep value is a number where every value of the sweep is one. Loading a batch::

    import pandas as pd
    runs = pd.read_parquet("out/tables/runs.parquet")      # one row per run
    series = pd.read_parquet("out/tables/series.parquet")  # one row per run and interval

The tables: ``runs`` (totals, ``accounted``), ``orders``, ``unfinished``, ``recomputations``,
``robots`` (utilisation, deliveries), ``faults`` (``kind`` box or failure and its record's
fields) and ``series`` (:mod:`fleet.operations.timeseries`). Each file's schema metadata
holds the sweep's key (``fleet.sweep``; ``scenario`` without a sweep).
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path
from typing import Any

from analysis.store import read_config, sweep_values
from fleet.errors import FleetError, OutputError

__all__ = ["FAULT_COLUMNS", "PARQUET_TABLES", "export_batch"]

PARQUET_TABLES = ("runs", "orders", "unfinished", "recomputations", "robots", "faults", "series")
FAULT_COLUMNS = ("cell", "fell", "detected", "by", "at_cell", "cleared", "robot", "time",
                 "rescuer", "replacement")
"""The columns of ``faults`` after sweep, seed and kind, present whatever the batch held (boxes:
cell, fell, detected, by, at_cell, cleared; failures: robot, time, cell, rescuer, replacement),
so that tables of different batches concatenate; empty where a record has no such field."""


def _columns(rows: list[dict[str, Any]], first: list[str]) -> dict[str, list[Any]]:
    """Rows of dicts as columns: ``first`` in order, then every other key in order of first
    appearance (missing values null)."""
    keys = list(first)
    for r in rows:
        keys += [k for k in r if k not in keys]
    return {k: [r.get(k) for r in rows] for k in keys}


def _read(db: sqlite3.Connection, table: str) -> tuple[list[str], list[tuple[Any, ...]]]:
    cur = db.execute(f"SELECT * FROM {table}")  # (table names are ours, not input)
    return [d[0] for d in cur.description], cur.fetchall()


def export_batch(folder: str | Path) -> list[Path]:
    """Write ``folder/tables/*.parquet`` from ``folder/runs.sqlite``; returns the files.

    Each file is written under a temporary name and renamed, so a reader never sees half of
    one; raises :class:`~fleet.errors.FleetError` for a damaged store."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = Path(folder)
    db = sqlite3.connect(folder / "runs.sqlite")
    tables: dict[str, dict[str, list[Any]]] = {}
    try:
        cfg = read_config(db)
        key = str(cfg.get("sweep") or "scenario") if isinstance(cfg, dict) else "scenario"
        names = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        sweeps = sorted({r[0] for r in db.execute("SELECT DISTINCT sweep FROM runs")})
        as_value = dict(zip(sweeps, sweep_values(sweeps), strict=True))
        runs = []
        for sw, seed, tot, acc in db.execute(
                "SELECT sweep, seed, totals, accounted FROM runs ORDER BY sweep, seed"):
            t = json.loads(tot)
            if not isinstance(t, dict):
                raise ValueError(f"the totals of run {sw}/{seed} are not a mapping")
            runs.append({"sweep": as_value[sw], "seed": seed, "accounted": bool(acc),
                         **{k: v for k, v in t.items() if k != "seed"}})
        runs.sort(key=lambda r: (r["sweep"], r["seed"]))  # (numbers by value: 5, 10, 15)
        tables["runs"] = _columns(runs, ["sweep", "seed", "accounted"])
        faults = []
        for sw, seed, kind, rec in db.execute(
                "SELECT sweep, seed, kind, record FROM faults ORDER BY sweep, seed"):
            r = json.loads(rec)
            faults.append({"sweep": as_value.get(sw, sw), "seed": seed, "kind": kind,
                           **(r if isinstance(r, dict) else {})})
        faults.sort(key=lambda r: (r["sweep"], r["seed"]))
        tables["faults"] = _columns(faults, ["sweep", "seed", "kind", *FAULT_COLUMNS])
        for name in ("orders", "unfinished", "recomputations", "robots", "series"):
            if name not in names:
                continue
            cols, rows = _read(db, name)
            rows.sort(key=lambda r: (as_value.get(r[0], r[0]), r[1]))  # (sweep, seed first)
            data = {c: [r[i] for r in rows] for i, c in enumerate(cols)}
            data["sweep"] = [as_value.get(s, s) for s in data["sweep"]]
            tables[name] = data
    except (sqlite3.DatabaseError, TypeError, ValueError, KeyError) as exc:
        raise FleetError(f"{folder}: runs.sqlite is not a readable fleet montecarlo store "
                         f"({exc})") from exc
    finally:
        db.close()
    # Every table converted first, then all written beside their files and renamed: a store
    # that cannot be converted leaves the tables as they were.
    converted = {}
    for name, data in tables.items():
        try:
            # (a column of nulls only, like the finder of boxes all found at once, as numbers)
            arrays = {}
            for k, v in data.items():
                a = pa.array(v)
                arrays[k] = a.cast(pa.float64()) if pa.types.is_null(a.type) else a
        except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
            raise FleetError(f"{folder}: runs.sqlite: column {k!r} of table {name!r} mixes "
                             "text and numbers (a damaged store)") from exc
        converted[name] = pa.table(arrays).replace_schema_metadata({"fleet.sweep": key})
    out = folder / "tables"
    written = []
    try:
        out.mkdir(exist_ok=True)
        for name, t in converted.items():
            pq.write_table(t, out / f".{name}.parquet.part")
        for name in converted:
            (out / f".{name}.parquet.part").replace(out / f"{name}.parquet")
            written.append(out / f"{name}.parquet")
    except OSError as exc:
        for name in converted:
            (out / f".{name}.parquet.part").unlink(missing_ok=True)
        raise OutputError(f"{out}: cannot write the Parquet tables ({exc.strerror})") from exc
    return written
