"""Capacity planning from a swept batch: the smallest value that meets a target, and the knee.

``fleet capacity`` runs a Monte Carlo batch over a swept parameter (usually ``world.fleet``) and
reads it here. A value *meets* the targets when, with 95 % confidence, its mean throughput is at
least the target (the one-sided lower confidence bound, Student t over the runs) and its mean
latency percentile at most the target (the upper bound); the answer is the smallest such value
among those tried, or none (which says nothing about values not tried).

The *knee* of the throughput curve is where adding more stops paying: on the curve scaled to the
unit square (values and mean throughputs, min to max), the point farthest above the straight
line from the first point to the last (the Kneedle rule for a rising, flattening curve), if it
lies at least :data:`KNEE_MIN_GAP` above it. Beyond it each step adds little; it is reported
with the share of the final throughput it reaches.
"""

from __future__ import annotations

import json
import math
import sqlite3
import statistics
from dataclasses import dataclass
from pathlib import Path

from fleet.errors import FleetError

__all__ = ["KNEE_MIN_GAP", "CapacityPoint", "capacity_points", "knee", "smallest_meeting"]

KNEE_MIN_GAP = 0.05
"""A knee must lie this far above the chord on the unit-scaled curve (5 % of its range): a
curve that bends less is reported as having none."""


@dataclass(frozen=True)
class CapacityPoint:
    """One swept value's runs."""

    value: float
    runs: int
    throughput: float
    """Mean orders per hour over the runs."""
    throughput_low: float
    """One-sided 95 % lower confidence bound of the mean (the mean itself with one run)."""
    throughput_high: float
    """One-sided 95 % upper confidence bound."""
    latency: float
    """Mean over the runs of each run's latency percentile (time units)."""
    latency_high: float
    """One-sided 95 % upper confidence bound of that mean."""


def _bounds(xs: list[float]) -> tuple[float, float, float]:
    """Mean and one-sided 95 % lower and upper confidence bounds (Student t)."""
    from scipy.stats import t

    mean = statistics.fmean(xs)
    if len(xs) < 2:
        return mean, mean, mean
    half = float(t.ppf(0.95, len(xs) - 1)) * statistics.stdev(xs) / math.sqrt(len(xs))
    return mean, mean - half, mean + half


def capacity_points(folder: Path, percentile: str = "latency_p95") -> tuple[str, list[CapacityPoint]]:
    """The swept key and one point per swept value (in numeric order) of the batch in
    ``folder``; ``percentile`` is the runs' latency total to use (``latency_p50`` or
    ``latency_p95``). Raises :class:`~fleet.errors.FleetError` if the batch has no numeric
    sweep."""
    db = sqlite3.connect(folder / "runs.sqlite")
    try:
        row = db.execute("SELECT value FROM meta WHERE key = 'config'").fetchone()
        cfg = json.loads(row[0]) if row else {}
        runs = db.execute("SELECT sweep, totals FROM runs").fetchall()
    except (sqlite3.DatabaseError, TypeError, ValueError) as exc:
        raise FleetError(f"{folder}: runs.sqlite is not a fleet montecarlo store ({exc})") from exc
    finally:
        db.close()
    key = cfg.get("sweep") if isinstance(cfg, dict) else None
    if not key:
        raise FleetError(f"{folder}: the batch has no --sweep to plan capacity over")
    by: dict[float, list[dict[str, object]]] = {}
    for sw, tot in runs:
        try:
            v = float(sw)
            t = json.loads(tot)
        except (TypeError, ValueError) as exc:
            raise FleetError(f"{folder}: sweep value {str(sw)[:40]!r} is not a number") from exc
        if not math.isfinite(v) or not isinstance(t, dict):
            raise FleetError(f"{folder}: sweep value {str(sw)[:40]!r} is not a finite number")
        by.setdefault(v, []).append(t)
    points = []
    for v in sorted(by):
        thr = [float(t["throughput_per_hour"]) for t in by[v]  # type: ignore[arg-type]
               if isinstance(t.get("throughput_per_hour"), (int, float))]
        lat = [float(t[percentile]) for t in by[v]  # type: ignore[arg-type]
               if isinstance(t.get(percentile), (int, float))]
        if not thr:
            continue
        m, lo, hi = _bounds(thr)
        lm, _, lhi = _bounds(lat) if lat else (math.inf, math.inf, math.inf)
        points.append(CapacityPoint(v, len(by[v]), m, lo, hi, lm, lhi))
    return str(key), points


def smallest_meeting(points: list[CapacityPoint], throughput: float | None,
                     latency: float | None) -> CapacityPoint | None:
    """The first point (smallest value) whose lower throughput bound reaches ``throughput``
    and whose upper latency bound stays within ``latency`` (either target may be ``None``)."""
    for p in points:
        if throughput is not None and p.throughput_low < throughput:
            continue
        if latency is not None and not p.latency_high <= latency:
            continue
        return p
    return None


def knee(points: list[CapacityPoint]) -> CapacityPoint | None:
    """The knee of the mean-throughput curve (module docstring); ``None`` with fewer than three
    points or a curve that does not rise.

    >>> pts = [CapacityPoint(x, 1, y, y, y, 0, 0) for x, y in
    ...        [(5, 500), (10, 1000), (15, 1400), (20, 1700), (25, 1750), (30, 1760)]]
    >>> knee(pts).value
    20
    """
    if len(points) < 3:
        return None
    x0, x1 = points[0].value, points[-1].value
    y0, y1 = points[0].throughput, points[-1].throughput
    if not (x1 > x0 and y1 > y0):
        return None
    gap = [((p.throughput - y0) / (y1 - y0)) - ((p.value - x0) / (x1 - x0)) for p in points]
    k = max(range(len(points)), key=lambda i: (gap[i], -i))
    return points[k] if gap[k] >= KNEE_MIN_GAP else None
