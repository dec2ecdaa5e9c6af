"""The report of a ``fleet montecarlo`` folder (``runs.sqlite``), for operations planners.

Per sweep value, in the sweep's numeric order: throughput and latency with 95 % confidence
intervals, utilisation, faults and the safety record (``batch.csv``: numbers only, units in the
headers, CI half-widths in columns of their own); throughput against the swept parameter; the
latency distribution per value (outlines, so that none hides another); the day as time series,
mean and 95 % band over the runs of each value (throughput, queue, robots moving / waiting /
idle); recomputation time against robots. The batch's records are also written as Parquet
tables (:mod:`analysis.parquet`).
"""

from __future__ import annotations

import base64
import csv
import html
import json
import math
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np

from analysis.parquet import export_batch
from analysis.store import read_config, sweep_order, sweep_values, world_values
from analysis.tables import markdown_table, percentile
from fleet.errors import FleetError
from fleet.operations.stats import t_half_width

__all__ = ["BATCH_COLUMNS", "BATCH_KEYS", "NO_SERIES", "batch_report"]

BATCH_KEYS = ("throughput_per_hour", "latency_mean", "latency_p95", "collisions", "deadlocks")
"""Numbers each run's totals in a Monte Carlo store must hold for the batch report."""
BATCH_COLUMNS = (
    "runs", "throughput (/h)", "throughput 95% CI half-width (/h)", "latency mean (s)",
    "latency mean 95% CI half-width (s)", "latency p95 (s)", "utilisation (fraction)",
    "unfinished (mean per run)", "boxes (all runs)", "failures (all runs)", "collisions",
    "deadlocks",
)
"""The columns of ``batch.csv`` after the sweep's key (latencies in seconds)."""
NO_SERIES = ("No time series: the runs were stored by a fleet older than 2026-12-20 (before "
             "series were recorded), or their horizons differ.")
_STYLE = ("body{font-family:sans-serif;max-width:64em;margin:1em auto}"
          "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px}"
          "td{text-align:right}img{max-width:100%}")


def _mean_band(values: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Per column of ``values`` (runs x intervals): the mean and its 95 % CI half-width."""
    a = np.array(values, dtype=float)
    mean = np.nanmean(a, axis=0)
    n = np.sum(~np.isnan(a), axis=0)
    sd = np.nanstd(a, axis=0, ddof=1) if a.shape[0] > 1 else np.zeros(a.shape[1])
    half = np.where(n > 1, t_half_width(sd, np.maximum(n, 2)), 0.0)
    return mean, half


def _time_unit(cfg: dict[str, Any]) -> float:
    """The batch's seconds per time unit (its scenario's ``world.time_unit_seconds``, after
    overrides; 1 if the values of the sweep disagree or it is missing)."""
    given = world_values(cfg, "time_unit_seconds")
    units = {float(u) if isinstance(u, (int, float)) and u > 0 else 1.0
             for u in (given.get(str(sw), 1.0) for sw in cfg.get("data") or {})}
    return units.pop() if len(units) == 1 else 1.0


def _being_written(folder: Path) -> bool:
    """Whether a ``fleet montecarlo`` holds the batch's lock now (it is still running)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return False
    try:
        with open(folder / ".lock") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                return True
            fcntl.flock(f, fcntl.LOCK_UN)
    except OSError:
        return False
    return False


def batch_report(folder: Path, formats: tuple[str, ...], unit: float | None) -> list[Path]:
    """Write the batch report into ``folder/report`` (see the module docstring); ``unit`` is
    seconds per time unit (``None``: the batch's own)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from analysis.report import _bin_edges, _save
    from fleet.operations.montecarlo import mean_ci

    db = sqlite3.connect(folder / "runs.sqlite")
    try:
        cfg = read_config(db)
        runs = db.execute("SELECT sweep, seed, totals FROM runs ORDER BY sweep, seed").fetchall()
        lat_rows = db.execute(
            "SELECT sweep, delivered - COALESCE(arrival, dispatched) FROM orders "
            "WHERE status = 'delivered'").fetchall()
        recs = db.execute("SELECT robots, seconds, cause FROM recomputations").fetchall()
        util_rows = db.execute("SELECT sweep, utilisation FROM robots").fetchall()
        faults = db.execute("SELECT sweep, kind, COUNT(*) FROM faults GROUP BY sweep, kind").fetchall()
        has_series = db.execute("SELECT COUNT(*) FROM sqlite_master WHERE name='series'"
                                ).fetchone()[0]
        series = db.execute(
            "SELECT sweep, seed, interval, t_end, throughput_per_hour, queue, robots_moving, "
            "robots_waiting, robots_idle FROM series ORDER BY sweep, seed, interval"
        ).fetchall() if has_series else []
    except (sqlite3.DatabaseError, TypeError, ValueError) as exc:
        raise FleetError(f"{folder}: runs.sqlite is not a fleet montecarlo store ({exc})") from exc
    finally:
        db.close()
    if not isinstance(cfg, dict):
        raise FleetError(f"{folder}: runs.sqlite: its configuration is damaged (not a mapping)")
    if not runs:
        raise FleetError(f"{folder}: the batch has no finished runs yet")
    if unit is None:
        unit = _time_unit(cfg)
    key = cfg.get("sweep") or "scenario"
    by: dict[str, list[dict[str, Any]]] = {}
    for sw, seed, tot in runs:
        try:
            t = json.loads(tot)
        except (TypeError, ValueError) as exc:
            raise FleetError(f"{folder}: runs.sqlite: the totals of run {sw}/{seed} are damaged "
                             f"({exc})") from exc
        if not isinstance(t, dict) or any(
                not isinstance(t.get(k, ""), (int, float, type(None))) for k in BATCH_KEYS):
            raise FleetError(f"{folder}: runs.sqlite: the totals of run {sw}/{seed} are damaged "
                             "(numbers missing)")
        by.setdefault(sw, []).append(t)
    # The sweep in its own order: numbers by value (5, 10, 15), else as text.
    sweeps = sweep_order(sorted(by))
    values = sweep_values(sweeps)
    numeric = all(isinstance(v, (int, float)) for v in values)
    xs = values if numeric else list(range(len(sweeps)))
    fault_count = {(sw, k): n for sw, k, n in faults}
    out = folder / "report"
    out.mkdir(exist_ok=True)
    data_rows: list[list[Any]] = []
    for sw, x in zip(sweeps, xs, strict=True):
        tots = by[sw]
        thr, thr_h = mean_ci([t["throughput_per_hour"] for t in tots])
        lat, lat_h = mean_ci([t["latency_mean"] for t in tots if t["latency_mean"] is not None])
        p95s = [t["latency_p95"] for t in tots if t["latency_p95"] is not None]
        utils = [u for s2, u in util_rows if s2 == sw]
        data_rows.append([
            x if numeric else sw, len(tots), thr, thr_h, lat * unit, lat_h * unit,
            float(np.mean(p95s)) * unit if p95s else math.nan,
            float(np.mean(utils)) if utils else math.nan,
            float(np.mean([t["unfinished"] for t in tots])),
            fault_count.get((sw, "box"), 0), fault_count.get((sw, "failure"), 0),
            sum(t["collisions"] or 0 for t in tots), sum(t["deadlocks"] for t in tots)])
    written: list[Path] = []
    tmp = out / "batch.csv.part"
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([key, *BATCH_COLUMNS])
        w.writerows([["" if isinstance(c, float) and math.isnan(c) else
                      round(c, 6) if isinstance(c, float) else c for c in r] for r in data_rows])
    tmp.replace(out / "batch.csv")
    written.append(out / "batch.csv")

    def fmt(c: Any, digits: int = 1) -> str:
        return "-" if isinstance(c, float) and math.isnan(c) else (
            f"{c:.{digits}f}" if isinstance(c, float) else str(c))

    header = [key, "runs", "throughput/h", "± 95%", "latency mean (s)", "± 95%",
              "latency p95 (s)", "utilisation", "unfinished", "boxes", "failures", "collisions",
              "deadlocks"]
    rows = [[fmt(r[0]), r[1], fmt(r[2]), fmt(r[3]), fmt(r[4]), fmt(r[5]), fmt(r[6]),
             "-" if math.isnan(r[7]) else f"{r[7]:.1%}", fmt(r[8]), *r[9:]] for r in data_rows]
    plots: dict[str, Path] = {}
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.errorbar(xs, [r[2] for r in data_rows], yerr=[r[3] for r in data_rows], fmt="o-",
                capsize=3)
    if numeric and all(isinstance(v, int) for v in xs):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if not numeric:
        ax.set_xticks(xs, sweeps)
    ax.set_xlabel(key)
    ax.set_ylabel("orders per hour (95% CI)")
    plots["throughput"] = _save(fig, out / "throughput.png")
    fig, ax = plt.subplots(figsize=(5, 3))
    edges = _bin_edges([float(x) * unit for _, x in lat_rows], 30)
    for sw in sweeps:
        ax.hist([x * unit for s2, x in lat_rows if s2 == sw], bins=edges, histtype="step",
                linewidth=1.5, label=str(sw))
    ax.set_xlabel("order latency (s)")
    ax.set_ylabel("orders")
    if len(by) > 1:
        ax.legend(title=key, fontsize=7)
    plots["latency"] = _save(fig, out / "latency.png")
    if series:
        fig, axes = plt.subplots(3, 1, figsize=(6, 7), sharex=True)
        for sw in sweeps:
            mine = [r for r in series if r[0] == sw]
            seeds = sorted({r[1] for r in mine})
            n_iv = max(r[2] for r in mine) + 1
            t_end = [r[3] * unit / 3600 for r in mine if r[1] == seeds[0]]
            if len(t_end) != n_iv:
                continue  # (runs of unequal horizons: no common axis)
            for ax, col, label in ((axes[0], 4, "throughput (/h)"), (axes[1], 5, "queue"),
                                   (axes[2], 6, "robots moving")):
                grid = [[r[col] for r in mine if r[1] == s] for s in seeds]
                grid = [g for g in grid if len(g) == n_iv]
                mean, half = _mean_band(grid)
                line = ax.plot(t_end, mean, label=str(sw))[0]
                ax.fill_between(t_end, np.maximum(mean - half, 0), mean + half, alpha=0.2,
                                color=line.get_color())
                ax.set_ylabel(label)
        axes[-1].set_xlabel("time (h)")
        if len(by) > 1:
            axes[0].legend(title=key, fontsize=7)
        axes[0].set_title("mean over runs, 95% band", fontsize=9)
        plots["series"] = _save(fig, out / "series.png")
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.scatter([r for r, _, _ in recs], [s * 1000 for _, s, _ in recs], s=6, alpha=0.5)
    ax.set_xlabel("robots in the recomputation")
    ax.set_ylabel("compute time (ms)")
    plots["recompute"] = _save(fig, out / "recomputation.png")
    written += plots.values()
    written += export_batch(folder)
    title = f"Monte Carlo report: {cfg.get('scenario')} ({len(runs)} runs)"
    expected = (cfg.get("runs") or 0) * len(cfg.get("data") or {})
    if _being_written(folder):
        title += ", a batch still being written: the runs finished so far"
    elif isinstance(expected, int) and 0 < len(runs) < expected:
        title += (f", an interrupted batch: {len(runs)} of {expected} runs "
                  "(fleet montecarlo --resume completes it)")
    rec_line = (f"{len(recs)} recomputations; p50 "
                f"{percentile([s for _, s, _ in recs], 50) * 1000:.2f} ms, p95 "
                f"{percentile([s for _, s, _ in recs], 95) * 1000:.2f} ms.")
    unit_line = (f"One simulated time unit = {unit:g} s; latencies in seconds. Tables: "
                 "batch.csv, and the records as Parquet in ../tables/.")
    if "md" in formats:
        md = [f"# {title}", "", unit_line, "", f"Source: `{folder}`.", "",
              "## Throughput and latency", "", markdown_table(header, rows), "",
              f"![throughput]({plots['throughput'].name})", "",
              f"![latency]({plots['latency'].name})", ""]
        md += ["## The day", "", f"![series]({plots['series'].name})" if "series" in plots
               else NO_SERIES, ""]
        md += ["## Recomputations", "", rec_line, "",
               f"![recomputation]({plots['recompute'].name})", ""]
        p = out / "report.md"
        p.write_text("\n".join(md) + "\n")
        written.append(p)
    if "html" in formats:
        def img(k: str) -> str:
            data = base64.b64encode(plots[k].read_bytes()).decode()
            return f'<img alt="{k}" src="data:image/png;base64,{data}">'

        th = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
        trs = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>"
                      for r in rows)
        body = [f"<h1>{html.escape(title)}</h1><p>{html.escape(unit_line)}</p>",
                f"<h2>Throughput and latency</h2><table><tr>{th}</tr>{trs}</table>",
                img("throughput"), img("latency")]
        body += ["<h2>The day</h2>", img("series") if "series" in plots
                 else f"<p>{html.escape(NO_SERIES)}</p>"]
        body += [f"<h2>Recomputations</h2><p>{html.escape(rec_line)}</p>", img("recompute")]
        p = out / "report.html"
        p.write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
                     f"</title><style>{_STYLE}</style></head><body>{''.join(body)}</body></html>\n")
        written.append(p)
    return written
