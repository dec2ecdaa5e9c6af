"""Monte Carlo batches of the stochastic world: jobs, overrides, one run's records, aggregates.

Plain data in and out, so runs can go to a process pool: a job is ``(scenario data, base folder,
sweep value, seed)``, and :func:`run_job` returns the run's records as dictionaries.
:func:`summarise` turns the per-run totals into means with 95 % confidence intervals (Student t).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from copy import deepcopy
from pathlib import Path
from typing import Any

from fleet.config.inputs import shorten
from fleet.config.scenario import scenario_from_dict
from fleet.errors import ScenarioError
from fleet.operations.records import OrderStatus
from fleet.operations.stats import mean_ci
from fleet.operations.timeseries import day_series

__all__ = ["apply_override", "parse_assignment", "run_job", "summarise", "mean_ci"]


def parse_assignment(text: str, what: str = "--set") -> tuple[str, str]:
    """Split ``key=value``; the key is a dotted path into the scenario (``world.horizon``)."""
    if "=" not in text:
        raise ScenarioError(f"{what} {shorten(text)}: expected key=value")
    key, value = text.split("=", 1)
    if not key or any(not part for part in key.split(".")):
        raise ScenarioError(f"{what} {shorten(text)}: bad key {shorten(key)}")
    return key, value


def apply_override(data: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A copy of ``data`` with the dotted ``key`` set to ``value``; the path must exist."""
    out = deepcopy(data)
    node: Any = out
    parts = key.split(".")
    for k, part in enumerate(parts[:-1]):
        if not isinstance(node, dict) or part not in node:
            raise ScenarioError(f"--set {key}: {shorten('.'.join(parts[: k + 1]))} is not in the scenario")
        node = node[part]
    if not isinstance(node, dict):
        raise ScenarioError(f"--set {key}: {shorten('.'.join(parts[:-1]))} is not a section")
    if parts[-1] not in node and not (parts[0] == "world"):
        raise ScenarioError(f"--set {key}: {shorten(key)} is not in the scenario")
    node[parts[-1]] = value
    return out


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Simulate one ``(sweep value, seed)`` and return its records (runs in a worker process)."""
    from fleet.operations.world import simulate, world_from_dict

    data, base, source = job["data"], Path(job["base"]), job["source"]
    sc = scenario_from_dict(data, source=source, base=base)
    cfg = world_from_dict(dict(sc.world or {}), source)
    res = simulate(sc, cfg, job["seed"], check=True)
    arrivals = res.arrivals
    totals = res.totals()
    served: dict[int, int] = {}
    for o in res.run.orders.values():
        served[o.robot] = served.get(o.robot, 0) + (o.status is OrderStatus.DELIVERED)
    return {
        "sweep": job["sweep"],
        "seed": job["seed"],
        "totals": totals,
        "robots": [{"robot": r, "utilisation": u, "delivered": served.get(r, 0)}
                   for r, u in sorted(res.utilisation.items())],
        "orders": [
            {"order": o.order, "robot": o.robot, "item": o.item,
             "arrival": arrivals.get(o.order), "dispatched": o.dispatched, "picked": o.picked,
             "delivered": o.delivered, "status": o.status.value, "note": o.note}
            for o in res.run.orders.values()
        ],
        "unfinished": res.unfinished,
        "recomputations": [
            {"time": r.time, "cause": r.cause, "robots": r.robots, "states": r.states,
             "rounds": r.rounds, "seconds": r.seconds, "outcome": r.outcome}
            for r in res.run.recomputations
        ],
        "boxes": res.run.boxes,
        "failures": res.run.failures,
        "series": day_series(res),
        "accounted": res.accounted(),
    }


def summarise(totals: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate per-run totals of one sweep value."""
    def col(k: str) -> list[float]:
        return [t[k] for t in totals if t.get(k) is not None]

    thr, thr_ci = mean_ci(col("throughput_per_hour"))
    lat, lat_ci = mean_ci(col("latency_mean"))
    p95, p95_ci = mean_ci(col("latency_p95"))
    return {
        "runs": len(totals),
        "throughput_per_hour": thr, "throughput_ci95": thr_ci,
        "latency_mean": lat, "latency_ci95": lat_ci,
        "latency_p95": p95, "latency_p95_ci95": p95_ci,
        "unfinished_mean": statistics.fmean(col("unfinished")) if totals else math.nan,
        "utilisation": statistics.fmean(col("utilisation_mean")) if col("utilisation_mean") else math.nan,
        "recompute_max_s": max(col("max_recompute_seconds"), default=math.nan),
        "collisions": sum(col("collisions")),
        "deadlocks": sum(col("deadlocks")),
        "rejected_plans": sum(col("rejected_plans")),
        "min_separation": min(col("min_separation"), default=math.nan),
    }
