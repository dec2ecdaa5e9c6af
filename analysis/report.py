"""The report an operations planner reads, from the output folder of ``fleet run``.

Throughput per hour, order latency (table and histogram), robot utilisation, recomputation times,
faults (boxes, failures, impossible orders), a heat map of where the robots spent their time on
the layout, and the safety record; tables also as CSV, plots as PNG, the report as Markdown and/or
HTML with the plots embedded. One simulated time unit is ``time_unit_seconds`` seconds.

A ``fleet montecarlo`` folder (``runs.sqlite``) gets the batch report instead
(:mod:`analysis.batch_report`).
"""

from __future__ import annotations

import base64
import csv
import html
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from analysis.run_outputs import figure_size
from analysis.tables import markdown_table, percentile
from fleet.errors import FleetError

__all__ = ["RunData", "load_run", "write_report"]

FORMATS = ("md", "html")
RUN_KEYS = ("makespan", "orders", "deliveries", "impossible", "recomputations", "collisions",
            "deadlocks", "min_separation")
"""Numbers a run's summary.json must hold for its report."""


class RunData:
    """The files of one run, parsed."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        try:
            self.summary: dict[str, Any] = json.loads((folder / "summary.json").read_text())
            with open(folder / "orders.csv", newline="") as f:
                self.orders = list(csv.DictReader(f))
            with open(folder / "log.csv", newline="") as f:
                self.log = list(csv.DictReader(f))
            npz = np.load(folder / "trajectories.npz")
            self.times, self.positions = npz["times"], npz["positions"]
            self.robots = [int(r) for r in npz["robots"]]
            missing = [k for k in RUN_KEYS if not isinstance(self.summary, dict)
                       or not isinstance(self.summary.get(k, ""), (int, float, type(None)))]
            if missing:
                raise FleetError(f"{folder}: summary.json is damaged (no number for "
                                 f"{', '.join(missing)})")
            if "world" in self.summary and not _world_record_ok(self.summary["world"]):
                raise FleetError(f"{folder}: summary.json is damaged (its world record)")
        except FileNotFoundError as exc:
            raise FleetError(f"{folder}: not a fleet run folder (missing {Path(exc.filename).name})") from exc
        except (json.JSONDecodeError, KeyError, ValueError, csv.Error) as exc:
            raise FleetError(f"{folder}: run files are damaged ({exc})") from exc


def _world_record_ok(world: Any) -> bool:
    """Whether a run's ``world`` record has what the report reads, of the right types."""
    def number(x: Any) -> bool:
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

    totals = world.get("totals") if isinstance(world, dict) else None
    unit = world.get("time_unit_seconds") if isinstance(world, dict) else None
    return (isinstance(totals, dict) and number(world.get("horizon")) and world["horizon"] > 0
            and (unit is None or number(unit) and unit > 0)
            and number(totals.get("generated"))
            and isinstance(world.get("unfinished"), list)
            and all(isinstance(u, dict) for u in world["unfinished"]))


def load_run(folder: str | Path) -> RunData:
    p = Path(folder)
    if not p.is_dir():
        raise FleetError(f"{p}: no such run folder")
    return RunData(p)


def _num(x: str) -> float | None:
    return None if x in ("", "None") else float(x)


def _waited_from(o: dict[str, str]) -> float:
    """When an order's wait began: its arrival in a world's run (it may queue before it is
    dispatched), its dispatch in a scenario's (its tasks are dispatched as they are given)."""
    arrival = _num(o.get("arrival") or "")
    return float(o["dispatched"]) if arrival is None else arrival


def _latencies(run: RunData) -> list[tuple[str, float]]:
    """(robot, latency) of each delivered order, from :func:`_waited_from` to delivery."""
    return [(o["robot"], float(o["delivered"]) - _waited_from(o))
            for o in run.orders if o["status"] == "delivered"]


def _move_spans(run: RunData) -> dict[int, list[tuple[float, float]]]:
    """Per robot, its moves as ``(command time, duration to the report)``, from the log."""
    start: dict[tuple[int, str], float] = {}
    spans: dict[int, list[tuple[float, float]]] = {}
    for row in run.log:
        key = (int(row["robot"]), row["event"])
        t = float(row["time"])
        if row["kind"] == "command":
            start[key] = t
        elif key in start:
            t0 = start.pop(key)
            spans.setdefault(key[0], []).append((t0, t - t0))
    return spans


def _r(x: Any, digits: int = 3) -> Any:
    """A number rounded for a table (``""`` for none or nan)."""
    if x is None or x == "":
        return ""
    v = float(x)
    return "" if math.isnan(v) else round(v, digits)


def _tables(run: RunData, unit: float, latencies: list[tuple[str, float]]
            ) -> dict[str, tuple[list[str], list[list[Any]]]]:
    """The report's tables: numbers in numeric columns (units in the headers), text only in the
    text columns (kinds, causes, outcomes, statuses, notes), empty where there is no value."""
    s = run.summary
    world = s.get("world") if isinstance(s.get("world"), dict) else None
    lat = [x for _, x in latencies]
    span = float(s["makespan"]) or math.nan
    # (a world's throughput is over its horizon, as its own totals and fleet montecarlo's are;
    # a scenario's over its makespan, when its last robot is done)
    hours = (float(world["horizon"]) if world else span) * unit / 3600.0
    headline = [
        *([["orders arrived", world["totals"]["generated"]]] if world else []),
        ["orders dispatched" if world else "orders", s["orders"]],
        ["delivered", s["deliveries"]],
        *([["unfinished (listed with reasons; impossible ones too)", len(world["unfinished"])]]
          if world else []),
        ["impossible", s["impossible"]],
        *([["handed back to the dispatcher (its robot cut off; served again)",
            s.get("returned", 0)]] if world else []),
        *([["horizon (time units)", _r(world["horizon"], 1)]] if world else []),
        ["makespan (time units)", _r(span, 1)],
        ["throughput (orders per hour)", _r(len(lat) / hours, 1) if hours > 0 else ""],
        ["order latency mean (time units)", _r(np.mean(lat), 1) if lat else ""],
        ["order latency p50 (time units)", _r(percentile(lat, 50), 1)],
        ["order latency p95 (time units)", _r(percentile(lat, 95), 1)],
        ["recomputations", s["recomputations"]],
        ["slowest recomputation (ms)", _r(float(s["max_recompute_seconds"]) * 1000, 1)],
        ["smallest separation (cells)", _r(s["min_separation"], 4)],
        ["collisions", s["collisions"]],
        ["deadlocks", s["deadlocks"]],
    ]
    busy = {r: sum(d for _, d in spans) for r, spans in _move_spans(run).items()}
    util = [[r, _r(busy.get(r, 0.0), 1), _r(busy.get(r, 0.0) / span, 4)] for r in run.robots]
    recs = [[_r(r["time"]), r["cause"], r["robots"], len(r.get("affected") or ()),
             " ".join(map(str, r.get("affected") or ())), r["states"], r["rounds"],
             _r(r["seconds"] * 1000), r["outcome"][:60]]
            for r in s.get("recomputation_log", [])]
    faults = [["box", b.get("cell"), _r(b.get("fell")), _r(b.get("detected")),
               b.get("by") if b.get("by") is not None else "", "", "", ""]
              for b in s.get("boxes", [])]
    faults += [["failure", f.get("cell"), _r(f.get("time")), "", "", f.get("rescuer", ""),
                f.get("replacement", ""), ""] for f in s.get("failures", [])]
    faults += [["impossible order", o["goal"], _r(o["dispatched"]), "", "", "", "",
                o["note"][:60]] for o in run.orders if o["status"] == "impossible"]
    orders = [[o.get("order", ""), o["robot"], o["item"], o["goal"], _r(o.get("arrival")),
               _r(o["dispatched"]), _r(o["picked"]), _r(o["delivered"]), o["status"]]
              for o in run.orders]
    unfinished = [[u.get("order") if u.get("order") is not None else "", _r(u.get("arrival")),
                   str(u.get("reason", ""))[:80]] for u in (world or {}).get("unfinished", [])]
    return {
        "headline": (["measure", "value"], headline),
        "utilisation": (["robot", "moving (time units)", "share of makespan (fraction)"], util),
        "recomputations": (["time (time units)", "cause", "robots", "affected",
                            "affected robots", "states", "rounds", "compute (ms)", "outcome"],
                           recs),
        "faults": (["kind", "cell", "time (time units)", "detected (time units)", "found by",
                    "rescuer", "replacement", "note"], faults),
        "orders": (["order", "robot", "item", "goal", "arrival (time units)",
                    "dispatched (time units)", "picked (time units)", "delivered (time units)",
                    "status"], orders),
        "unfinished": (["order", "arrival (time units)", "reason"], unfinished),
        "latency": (["robot", "latency (time units)"], [[r, _r(x)] for r, x in latencies]),
    }


def _baselines(run: RunData, time_limit: float = 10.0) -> tuple[list[str], list[list[Any]]]:
    """Makespan against baselines, for a run of one batch of tasks with no timed events: each
    baseline plan executed under the same dynamics and the run's policy, in time units."""
    header = ["method", "status", "steps", "makespan (time units)", "vs this run (ratio)"]
    path = run.summary.get("scenario_path")
    if not path or not Path(path).is_file():
        return header, []
    from fleet.config.io import load_scenario
    from fleet.models.batch import build_models
    from fleet.physical.dynamics import PointMass
    from fleet.physical.executor import execute
    from fleet.supervision.baselines import lower_bound, optimal_makespan, prioritized_plan

    sc = load_scenario(path)
    if len(sc.batches) != 1 or sc.events or sc.world is not None:
        return header, []
    models = build_models(sc.layout, sc.tasks())
    pm = PointMass(sc.dynamics.gain, sc.dynamics.stop_distance)
    span = float(run.summary["makespan"])
    rows: list[list[Any]] = [["this run", run.summary["policy"], "", _r(span, 1), 1.0]]
    for b in (optimal_makespan(models, time_limit=time_limit), prioritized_plan(models)):
        if not b.steps:
            rows.append([b.name, b.status, "", "", ""])
            continue
        ex = execute(b.supervisor(models), sc.layout, pm, policy=run.summary["policy"])
        rows.append([b.name, b.status, b.makespan, _r(ex.end_time, 1),
                     _r(ex.end_time / span) if span else ""])
    rows.append(["lower bound (longest trip)", "bound", lower_bound(models), "", ""])
    return header, rows


def _save(fig: Any, path: Path) -> Path:
    """Lay out, write (PNG, 110 dpi) and close a figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plots(run: RunData, out: Path, lat: list[float]) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files: dict[str, Path] = {}
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.hist(lat, bins=_bin_edges(lat, min(20, max(1, len(lat)))), color="#1f77b4")
    ax.set_xlabel("order latency (time units)")
    ax.set_ylabel("orders")
    files["latency"] = _save(fig, out / "latency.png")
    rows = run.summary.get("layout", {}).get("map")
    if rows:
        h, w = len(rows), len(rows[0])
        heat = np.zeros((h, w))
        dt = float(run.times[1] - run.times[0]) if len(run.times) > 1 else 1.0
        xy = run.positions.reshape(-1, 2)
        ok = ~np.isnan(xy[:, 0])
        cx = np.rint(xy[ok, 0]).astype(int)
        cy = np.rint(xy[ok, 1]).astype(int)
        inside = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h)
        np.add.at(heat, (cy[inside], cx[inside]), dt)
        shelf = np.array([[ch != "." for ch in r] for r in rows])
        fig, ax = plt.subplots(figsize=figure_size(h, w, 0.45))
        im = ax.imshow(np.ma.masked_where(shelf & (heat == 0), heat), cmap="magma_r")
        ax.imshow(np.ma.masked_where(~shelf, shelf), cmap="Greys", alpha=0.35)
        fig.colorbar(im, ax=ax, label="robot time in cell")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title("where the robots spent their time")
        files["heatmap"] = _save(fig, out / "occupancy.png")
    gantt = _gantt(run, plt)
    if gantt is not None:
        files["timeline"] = _save(gantt, out / "timeline.png")
    recs = run.summary.get("recomputation_log", [])
    if recs:
        fig, ax = plt.subplots(figsize=(5, 3))
        ax.scatter([r["robots"] for r in recs], [r["seconds"] * 1000 for r in recs])
        ax.set_xlabel("robots in the recomputation")
        ax.set_ylabel("compute time (ms)")
        files["recompute"] = _save(fig, out / "recomputation.png")
    return files


GANTT_MAX_ROBOTS = 200
"""The per-robot timeline is drawn for at most this many robots (the first ones by number)."""


def _gantt(run: RunData, plt: Any) -> Any:
    """Per robot, a bar for each order (dispatch to delivery, light) and each move (command to
    report, dark); failures marked. ``None`` without moves."""
    moves = _move_spans(run)
    robots = sorted(moves)[:GANTT_MAX_ROBOTS]
    if not robots:
        return None
    y = {r: k for k, r in enumerate(robots)}
    fig, ax = plt.subplots(figsize=(7, max(2.0, min(12.0, 0.18 * len(robots) + 1))))
    for o in run.orders:
        r = int(o["robot"])
        d, e = _num(o["dispatched"]), _num(o["delivered"])
        if r in y and d is not None:
            end = e if e is not None else float(run.summary.get("makespan") or d)
            ax.broken_barh([(d, max(end - d, 0.0))], (y[r] - 0.4, 0.8), color="#c6dbef")
    for r in robots:
        ax.broken_barh(moves[r], (y[r] - 0.25, 0.5), color="#08519c")
    for f in run.summary.get("failures", []):
        r = int(f.get("robot", -1))
        if r in y:
            ax.plot([float(f.get("time", 0.0))], [y[r]], "x", color="#d62728", ms=7, mew=2)
    ax.set_yticks(range(len(robots)), [str(r) for r in robots],
                  fontsize=6 if len(robots) > 30 else 8)
    ax.set_xlabel("time (time units)")
    ax.set_ylabel("robot")
    ax.set_title("per robot: orders (light), moves (dark), failures (x)", fontsize=9)
    ax.invert_yaxis()
    return fig


def write_report(
    folder: str | Path, formats: tuple[str, ...] = ("md",),
    time_unit_seconds: float | None = None,
) -> list[Path]:
    """Write ``report.md`` / ``report.html``, the plots and the CSV tables into the run folder."""
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise FleetError(f"--format {','.join(formats)}: choose from {', '.join(FORMATS)}")
    if time_unit_seconds is not None and not time_unit_seconds > 0:
        raise FleetError(f"--time-unit {time_unit_seconds} must be positive")
    if (Path(folder) / "runs.sqlite").is_file():
        from analysis.batch_report import batch_report

        return batch_report(Path(folder), formats, time_unit_seconds)
    run = load_run(folder)
    world = run.summary.get("world")
    if time_unit_seconds is None:  # (a world's own unit; a scenario's time units as seconds)
        given = world.get("time_unit_seconds") if isinstance(world, dict) else None
        time_unit_seconds = float(given) if isinstance(given, (int, float)) and given > 0 else 1.0
    out = run.folder / "report"
    out.mkdir(exist_ok=True)
    latencies = _latencies(run)
    tables = _tables(run, time_unit_seconds, latencies)
    tables["baselines"] = _baselines(run)
    written: list[Path] = []
    for name, (header, rows) in tables.items():
        p = out / f"{name}.csv"
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(rows)
        written.append(p)
    plots = _plots(run, out, [x for _, x in latencies])
    written += plots.values()
    s = run.summary
    title = f"Run report: {s['scenario']} ({s['policy']} policy, seed {s['seed']})"
    basis = ("Order latency runs from an order's arrival to its delivery, and throughput is "
             "over the world's horizon (as in the run's own totals)." if isinstance(world, dict)
             else "Order latency runs from an order's dispatch to its delivery, and throughput "
             "is over the makespan.")
    sections = [("Headline", "headline"), ("Makespan against baselines", "baselines"),
                ("Faults", "faults"), ("Recomputations", "recomputations"),
                ("Robot utilisation", "utilisation"), ("Orders", "orders"),
                *([("Unfinished orders", "unfinished")] if isinstance(world, dict) else [])]
    if "md" in formats:
        md = [f"# {title}", "",
              f"One time unit = {time_unit_seconds:g} s. {basis} Source: `{run.folder}`.", ""]
        for head, key in sections:
            md += [f"## {head}", "", markdown_table(*tables[key]) if tables[key][1] else "none", ""]
            if key == "headline":
                md += [f"![latency]({plots['latency'].name})", ""]
                if "heatmap" in plots:
                    md += [f"![occupancy]({plots['heatmap'].name})", ""]
            if key == "recomputations" and "recompute" in plots:
                md += [f"![recomputation]({plots['recompute'].name})", ""]
            if key == "utilisation" and "timeline" in plots:
                md += [f"![timeline]({plots['timeline'].name})", ""]
        p = out / "report.md"
        p.write_text("\n".join(md) + "\n")
        written.append(p)
    if "html" in formats:
        def img(path: Path) -> str:
            data = base64.b64encode(path.read_bytes()).decode()
            return f'<img alt="{path.stem}" src="data:image/png;base64,{data}">'

        def table(header: list[str], rows: list[list[Any]]) -> str:
            if not rows:
                return "<p>none</p>"
            th = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
            trs = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>"
                          for r in rows)
            return f"<table><tr>{th}</tr>{trs}</table>"

        body = [f"<h1>{html.escape(title)}</h1>",
                f"<p>One time unit = {time_unit_seconds:g} s. {html.escape(basis)}</p>"]
        for head, key in sections:
            body.append(f"<h2>{head}</h2>" + table(*tables[key]))
            if key == "headline":
                body += [img(plots["latency"])] + ([img(plots["heatmap"])] if "heatmap" in plots else [])
            if key == "recomputations" and "recompute" in plots:
                body.append(img(plots["recompute"]))
            if key == "utilisation" and "timeline" in plots:
                body.append(img(plots["timeline"]))
        style = "body{font-family:sans-serif;max-width:60em}td,th{border:1px solid #ccc;padding:2px 6px}"
        p = out / "report.html"
        p.write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
                     f"</title><style>{style}</style></head><body>{''.join(body)}</body></html>\n")
        written.append(p)
    return written


def _bin_edges(values: list[float], n: int) -> list[float]:
    """``n`` equal histogram bins over ``values``, shared by every series; one unit-wide bin
    when the values (nearly) coincide, where numpy cannot make ``n`` finite bins."""
    if not values:
        return [0.0, 1.0]
    lo, hi = min(values), max(values)
    if hi - lo < 1e-6 * max(1.0, abs(hi)):
        return [lo - 0.5, hi + 0.5]
    return [lo + (hi - lo) * k / n for k in range(n + 1)]
