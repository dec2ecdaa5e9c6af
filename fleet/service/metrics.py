"""The service's metrics in the Prometheus text format (``GET /metrics``), by prometheus_client.

Counters and gauges of orders, deliveries, the queue and the robots; histograms of the
recomputation times, of an engine cycle, of its journal commit, and of the command latency
(from a robot's report arriving to the next command it is given, when that report enables one
at once).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
from prometheus_client import CollectorRegistry, Gauge, Histogram, generate_latest

__all__ = ["KEEP", "Metrics"]

KEEP = 200_000
"""Command latencies kept for the percentiles of ``/api/state``."""

_SECONDS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)


class Metrics:
    """One registry per service (so that tests may run several)."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.orders = Gauge("fleet_orders", "Orders by status", ["status"], registry=r)
        self.robots = Gauge("fleet_robots", "Robots by state", ["state"], registry=r)
        self.queue = Gauge("fleet_queue_length", "Orders waiting for a robot", registry=r)
        self.recompute = Histogram("fleet_recompute_seconds", "Wall-clock time of each "
                                   "recomputation of the supervisor", buckets=_SECONDS,
                                   registry=r)
        self.cycle_time = Histogram("fleet_cycle_seconds", "Wall-clock time of an engine "
                                    "cycle", buckets=_SECONDS, registry=r)
        self.recomputing_time = Histogram(
            "fleet_recomputing_cycle_seconds", "Wall-clock time of an engine cycle that "
            "recomputed the supervisor (what a report arriving meanwhile waits for)",
            buckets=_SECONDS, registry=r)
        self.commit_time = Histogram(
            "fleet_journal_commit_seconds", "Wall-clock time of a cycle's journal commit "
            "(its serialisation included; with --sync full it waits for the disk)",
            buckets=_SECONDS, registry=r)
        self.command_latency = Histogram(
            "fleet_command_latency_seconds", "From a robot's report to its next command",
            buckets=_SECONDS, registry=r)
        self.latencies: deque[float] = deque(maxlen=KEEP)
        self.plain: deque[float] = deque(maxlen=KEEP)
        self.recomputes: deque[float] = deque(maxlen=KEEP)
        self.recomputing: deque[float] = deque(maxlen=KEEP)
        self.commits: deque[float] = deque(maxlen=KEEP)

    def latency(self, seconds: float, recomputed: bool) -> None:
        """A command issued ``seconds`` after the report that enabled it arrived
        (``recomputed``: the report waited for a recomputation of the supervisor)."""
        self.command_latency.observe(seconds)
        self.latencies.append(seconds)
        if not recomputed:
            self.plain.append(seconds)

    def latency_ms(self) -> dict[str, float | int | None]:
        """Median and 99th percentile of the last :data:`KEEP` command latencies (ms), and of
        those of reports that waited for no recomputation (``plain_p50``, ``plain_p99``): a
        report taken while the supervisor is recomputed waits for the new plan."""
        out = _quantiles_ms(self.latencies)
        plain = _quantiles_ms(self.plain)
        out.update({"plain_p50": plain["p50"], "plain_p99": plain["p99"], "plain_n": plain["n"]})
        return out

    def recompute_ms(self) -> dict[str, float | int | None]:
        """The same of the recomputation times, with the longest."""
        return _quantiles_ms(self.recomputes, longest=True)

    def recomputing_ms(self) -> dict[str, float | int | None]:
        """The same of the cycles that recomputed (the search, the verifier and the plan's
        walk around it), with the longest."""
        return _quantiles_ms(self.recomputing, longest=True)

    def commit_ms(self) -> dict[str, float | int | None]:
        """The same of the cycles' journal commits, with the longest."""
        return _quantiles_ms(self.commits, longest=True)

    def commit(self, seconds: float) -> None:
        self.commit_time.observe(seconds)
        self.commits.append(seconds)

    def cycle(self, seconds: float, recomputations: Sequence[float]) -> None:
        self.cycle_time.observe(seconds)
        if recomputations:
            self.recomputing_time.observe(seconds)
            self.recomputing.append(seconds)
        for s in recomputations:
            self.recompute.observe(s)
            self.recomputes.append(s)

    def publish(self, view: dict[str, Any]) -> None:
        for status, n in view["orders"].items():
            self.orders.labels(status).set(n)
        self.queue.set(view["orders"].get("queued", 0) + view["orders"].get("held", 0))
        self.robots.labels("moving").set(view["moving"])
        self.robots.labels("idle").set(view["idle"])

    def text(self) -> bytes:
        return generate_latest(self.registry)


def _quantiles_ms(values: deque[float], longest: bool = False
                  ) -> dict[str, float | int | None]:
    """Median, 99th percentile, count (and with ``longest`` the maximum) of ``values`` in ms."""
    a = np.fromiter(values, dtype=float) * 1000
    out: dict[str, float | int | None] = {
        "p50": float(np.percentile(a, 50)) if len(a) else None,
        "p99": float(np.percentile(a, 99)) if len(a) else None, "n": len(a)}
    if longest:
        out["max"] = float(a.max()) if len(a) else None
    return out
