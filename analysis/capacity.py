"""Capacity planning from a swept batch: the smallest value that meets a target, and the knee.

``fleet capacity`` runs a Monte Carlo batch over a swept parameter (usually ``world.fleet``) and
reads it here. A value *meets* the targets when, with 95 % confidence, its mean throughput is at
least the target (the one-sided lower confidence bound, Student t over the runs) and its mean
latency percentile at most the target (the upper bound); the answer is the smallest such value
among those tried, or none (which says nothing about values not tried). With a latency
target T, a run's percentile is taken over the orders that arrived at least T before the
horizon, an order of those not delivered counting as later than any (it waited longer than T
for sure), so that whether the run meets T is known exactly and a fleet that leaves a queue
cannot meet the target by the orders it served; without one, over all orders, one not delivered
counted at its wait so far (a lower bound). One run per value gives no bound, and meets no
target.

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

from analysis.store import read_config, world_values
from fleet.errors import FleetError
from fleet.operations.stats import t_half_width

__all__ = ["KNEE_MIN_GAP", "CapacityPoint", "capacity_points", "knee", "no_knee_reason",
           "smallest_meeting"]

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
    """One-sided 95 % lower confidence bound of the mean (``-inf`` with one run: none exists)."""
    throughput_high: float
    """One-sided 95 % upper confidence bound."""
    latency: float
    """Mean over the runs of each run's latency percentile (time units; see
    :func:`capacity_points`)."""
    latency_high: float
    """One-sided 95 % upper confidence bound of that mean (``inf`` where a run's percentile
    falls among orders not delivered: then no latency target is met)."""


def _bounds(xs: list[float]) -> tuple[float, float, float]:
    """Mean and one-sided 95 % lower and upper confidence bounds (Student t); with one run no
    bound exists (-inf, inf), so no target can be met with confidence."""
    mean = statistics.fmean(xs)
    if math.isinf(mean):
        return mean, mean, mean
    if len(xs) < 2:
        return mean, -math.inf, math.inf
    half = float(t_half_width(statistics.stdev(xs), len(xs), sides=1))
    return mean, mean - half, mean + half


def _run_latency(orders: list[tuple[float, float | None]], horizon: float, q: float,
                 target: float | None) -> float:
    """A run's ``q``-th latency percentile. With a ``target`` T: over the orders that arrived at
    least T before the horizon, so that one not delivered has waited longer than T for sure
    (counted as ``inf``): whether the percentile is within T is then known exactly. Without:
    over all orders, one not delivered counted at its wait so far (a lower bound)."""
    if target is not None:
        lats = [math.inf if lat is None else lat for arr, lat in orders
                if arr <= horizon - target]
    else:
        lats = [max(0.0, horizon - arr) if lat is None else lat for arr, lat in orders]
    return _percentile(lats, q)


def capacity_points(
    folder: Path, percentile: str = "latency_p95", latency_target: float | None = None,
) -> tuple[str, list[CapacityPoint]]:
    """The swept key and one point per swept value (in numeric order) of the batch in
    ``folder``; ``percentile`` is the runs' latency total to use (``latency_p50`` or
    ``latency_p95``). Raises :class:`~fleet.errors.FleetError` if the batch has no numeric
    sweep."""
    db = sqlite3.connect(folder / "runs.sqlite")
    try:
        cfg = read_config(db)
        runs = db.execute("SELECT sweep, seed, totals FROM runs").fetchall()
        horizon = {sw: float(h) for sw, h in world_values(cfg, "horizon").items()
                   if isinstance(h, (int, float)) and math.isfinite(h)}
        # Each order's latency (arrival, latency or None if not delivered by the horizon).
        orders: dict[tuple[str, int], list[tuple[float, float | None]]] = {}
        for sw, seed, lat, arr in db.execute(
                "SELECT sweep, seed, CASE WHEN status = 'delivered' THEN "
                "delivered - COALESCE(arrival, dispatched) END, COALESCE(arrival, dispatched) "
                "FROM orders"):
            orders.setdefault((sw, seed), []).append(
                (float(arr), None if lat is None else float(lat)))
        for sw, seed, arr in db.execute(
                "SELECT sweep, seed, arrival FROM unfinished WHERE ord IS NULL"):
            orders.setdefault((sw, seed), []).append((float(arr or 0.0), None))
    except (sqlite3.DatabaseError, TypeError, ValueError) as exc:
        raise FleetError(f"{folder}: runs.sqlite is not a fleet montecarlo store ({exc})") from exc
    finally:
        db.close()
    key = cfg.get("sweep") if isinstance(cfg, dict) else None
    if not key:
        raise FleetError(f"{folder}: the batch has no --sweep to plan capacity over")
    q = {"latency_p50": 50.0, "latency_p95": 95.0}[percentile]
    by: dict[float, list[tuple[float, float]]] = {}
    for sw, seed, tot in runs:
        try:
            v = float(sw)
            t = json.loads(tot)
        except (TypeError, ValueError) as exc:
            raise FleetError(f"{folder}: sweep value {str(sw)[:40]!r} is not a number") from exc
        if not math.isfinite(v) or not isinstance(t, dict):
            raise FleetError(f"{folder}: sweep value {str(sw)[:40]!r} is not a finite number")
        thr = t.get("throughput_per_hour")
        if isinstance(thr, (int, float)):
            lat = _run_latency(orders.get((sw, seed), []), horizon.get(sw, math.inf), q,
                               latency_target)
            by.setdefault(v, []).append((float(thr), lat))
    points = []
    for v in sorted(by):
        m, lo, hi = _bounds([x for x, _ in by[v]])
        lm, _, lhi = _bounds([y for _, y in by[v]])
        points.append(CapacityPoint(int(v) if v.is_integer() else v, len(by[v]), m, lo, hi, lm,
                                    lhi))
    return str(key), points


def _percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (linear interpolation) of values that may be ``inf`` (orders not
    delivered): ``inf`` where it falls on or next to one; ``inf`` for no orders at all."""
    if not values:
        return math.inf
    xs = sorted(values)
    pos = (len(xs) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    if math.isinf(xs[hi]):
        return math.inf
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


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


def no_knee_reason(points: list[CapacityPoint]) -> str:
    """Why :func:`knee` found none."""
    if len(points) < 3:
        return f"{len(points)} value(s): a knee needs three"
    if not (points[-1].value > points[0].value and points[-1].throughput > points[0].throughput):
        return "the throughput does not rise over the values"
    return f"the curve bends less than {KNEE_MIN_GAP:.0%} of its range (nearly straight)"
