"""A day as time series: throughput, queue, what the robots do, and latency per interval.

:func:`day_series` cuts a world run's horizon into equal intervals and reads each off the run's
records (orders, moves, robots taken out of service); nothing is sampled during the run, so the
series cost nothing when unused and are the same for the same seed. Robot counts are time
averages over the interval (2.5 robots moving: on average two and a half were in motion).

Robots are the fleet's (numbers 1 to ``fleet``, as in the utilisation of the totals).

- *busy*: the robot has an order, from its dispatch to its delivery (an order still open at the
  horizon until then, or until its robot fails); an order found impossible is not counted;
- *moving*: a commanded move is under way; *waiting*: busy and not moving (held by the
  supervisor, or picking); *idle*: in service without an order; *out*: failed, out of service.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from fleet.operations.records import OrderStatus

if TYPE_CHECKING:
    from fleet.operations.world import WorldResult

__all__ = ["SERIES_COLUMNS", "SERIES_POINTS", "day_series"]

SERIES_POINTS = 60
"""Intervals per run by default (a day of 8 hours: 8-minute intervals)."""

SERIES_COLUMNS = (
    "interval", "t_start", "t_end", "arrivals", "deliveries", "throughput_per_hour", "queue",
    "in_progress", "robots_moving", "robots_waiting", "robots_busy", "robots_idle", "robots_out",
    "latency_mean",
)
"""The columns of :func:`day_series`, in order (times in the world's time units)."""


def _covered(edges: np.ndarray, spans: Sequence[tuple[float, float]]) -> np.ndarray:
    """Per interval between ``edges``, the total time the ``spans`` cover in it."""
    if not spans:
        return np.zeros(len(edges) - 1)
    a = np.array(spans, dtype=float)
    s, e = np.sort(a[:, 0]), np.sort(np.maximum(a[:, 1], a[:, 0]))
    # Time covered up to x: the sum over spans begun before x of (x - start), less that over
    # spans ended before x of (x - end); by prefix sums over the sorted starts and ends (memory
    # linear in the spans: a 1,000-robot hour has half a million moves).
    def up_to(xs: np.ndarray) -> np.ndarray:
        out = np.zeros(len(xs))
        for v, sign in ((s, 1.0), (e, -1.0)):
            k = np.searchsorted(v, xs, side="left")
            prefix = np.concatenate([[0.0], np.cumsum(v)])
            out += sign * (k * xs - prefix[k])
        return out

    return np.diff(up_to(edges))


def _intersect(a: list[tuple[float, float]], b: list[tuple[float, float]]
               ) -> list[tuple[float, float]]:
    """The intersections of two sorted lists of disjoint spans."""
    out, i, j = [], 0, 0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        if lo < hi:
            out.append((lo, hi))
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return out


def day_series(result: WorldResult, points: int = SERIES_POINTS) -> list[dict[str, Any]]:
    """The run's horizon in ``points`` equal intervals, one row per interval (columns
    :data:`SERIES_COLUMNS`; ``latency_mean`` is ``None`` where nothing was delivered).

    >>> from fleet.config.io import load_scenario
    >>> from fleet.operations.world import simulate, world_from_dict
    >>> sc = load_scenario("scenarios/peak_hour.yaml")
    >>> rows = day_series(simulate(sc, world_from_dict({**sc.world, "horizon": 300}), 0), 10)
    >>> len(rows), rows[0]["t_end"], sum(r["deliveries"] for r in rows) > 0
    (10, 30.0, True)
    """
    cfg, run = result.config, result.run
    horizon = float(cfg.horizon)
    if points < 1:
        raise ValueError(f"points {points} must be at least 1")
    edges = np.linspace(0.0, horizon, points + 1)
    dt = horizon / points
    hours = dt * cfg.time_unit_seconds / 3600.0
    # (a record handed back is served again as another record with the same arrival: one
    # order, counted once; its robot's trip off the grid is not an order's)
    orders = [o for o in run.orders.values() if o.status is not OrderStatus.RETURNED]
    arrival = result.arrivals
    arrived = [arrival.get(o.order, o.dispatched) for o in orders]
    arrived += [u["arrival"] for u in result.unfinished
                if u.get("order") is None and u.get("arrival") is not None]
    dispatch_of = {o.order: o.dispatched for o in orders}
    never = arrived[len(orders):]  # (still queued at the horizon)
    out_at = {r: float(t) for r, t in run.removed.items()}
    busy: dict[int, list[tuple[float, float]]] = {}
    for o in orders:
        if o.status is OrderStatus.DELIVERED and o.delivered is not None:
            end = o.delivered
        elif o.status in (OrderStatus.OPEN, OrderStatus.CARRIED):
            end = min(horizon, out_at.get(o.robot, horizon))
        else:
            continue
        busy.setdefault(o.robot, []).append((o.dispatched, min(end, horizon)))
    moving: dict[int, list[tuple[float, float]]] = {}
    for mv in run.moves:
        if mv.start < horizon and mv.robot <= cfg.fleet:  # (the fleet's robots 1..fleet)
            moving.setdefault(mv.robot, []).append((mv.start, min(mv.report, horizon)))
    for spans in (*busy.values(), *moving.values()):
        spans.sort()
    moving_busy = [s for r in busy for s in _intersect(busy[r], moving.get(r, []))]
    all_busy = [s for v in busy.values() for s in v]
    all_moving = [s for v in moving.values() for s in v]
    out_spans = [(t, horizon) for t in out_at.values() if t < horizon]
    c_busy = _covered(edges, all_busy) / dt
    c_moving = _covered(edges, all_moving) / dt
    c_waiting = c_busy - _covered(edges, moving_busy) / dt
    c_out = _covered(edges, out_spans) / dt
    ends = edges[1:]
    arr = np.array(arrived, dtype=float)
    disp = np.array([dispatch_of.get(o.order, horizon) for o in orders] + [np.inf] * len(never))
    delivered = [(o.delivered, o.delivered - a) for o, a in zip(orders, arrived[:len(orders)], strict=True)
                 if o.status is OrderStatus.DELIVERED and o.delivered is not None]
    deliv = np.array([d for d, _ in delivered], dtype=float)
    lat = np.array([x for _, x in delivered], dtype=float)
    bins = np.clip(np.searchsorted(edges, deliv, side="right") - 1, 0, points - 1)
    # Orders in progress at each interval's end: begun at or before it, not ended by then.
    begun = np.sort([s for s, _ in all_busy])
    ended = np.sort([e for _, e in all_busy])
    in_progress = (np.searchsorted(begun, ends, side="right")
                   - np.searchsorted(ended, ends, side="right")).tolist()
    rows = []
    for k in range(points):
        lo, hi = edges[k], edges[k + 1]
        last = k == points - 1
        n_arr = int(np.sum((arr >= lo) & ((arr <= hi) if last else (arr < hi))))
        mine = lat[bins == k]
        rows.append({
            "interval": k, "t_start": float(lo), "t_end": float(hi), "arrivals": n_arr,
            "deliveries": int(mine.size),
            "throughput_per_hour": float(mine.size / hours) if hours > 0 else None,
            "queue": int(np.sum((arr <= hi) & (disp > hi))), "in_progress": in_progress[k],
            "robots_moving": float(c_moving[k]), "robots_waiting": float(max(c_waiting[k], 0.0)),
            "robots_busy": float(c_busy[k]),
            "robots_idle": float(max(cfg.fleet - c_out[k] - c_busy[k], 0.0)),
            "robots_out": float(c_out[k]),
            "latency_mean": float(mine.mean()) if mine.size else None,
        })
    return rows
