"""The large warehouse at scale: fleet size against wall time, throughput, latency, recomputation.

The world of ``scenarios/large_warehouse.yaml`` (MovingAI warehouse-10-20-10-2-1, 161 x 63, boxes
and failures) with the fleet size varied and the arrival rate scaled with it (``--per-robot``
orders per robot-hour), one seeded run per size on one core. Wall time per simulated hour is
the run's wall time scaled by ``3600 / horizon``: with a horizon shorter than an hour it includes
the start-up transient (the whole fleet dispatched at once) at a larger share than a full hour.
The garbage collector runs with the thresholds of the ``fleet`` commands (``cli.long_run_gc``).

    python benchmarks/bench_scale.py [--sizes 50,100,200,500,1000] [--horizon 3600] [--seed 0]
        [--batching SECONDS] [--warmup 600] [--scenario large_warehouse.yaml] [--per-robot 10]
        [--changes] [--gc-young N]

Throughput is given over the whole run and over the steady part after ``--warmup`` seconds
(deliveries then, per hour, against the orders that arrived then): an hour that starts with an
empty fleet and ends with orders under way delivers less than arrives even when it keeps up.
The saturation fleet size is the smallest fleet whose steady throughput falls below 95 % of its
steady arrivals.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from _common import ROOT, machine

import cli
import fleet.operations.control.controller
from analysis.tables import markdown_table, percentile
from cli import long_run_gc
from fleet.config.io import load_scenario
from fleet.operations.world import simulate, world_from_dict

_CHECK = {"seconds": 0.0}
_check = fleet.operations.control.controller.check_trajectories


def _timed_check(*a, **kw):  # type: ignore[no-untyped-def]
    """The controller's trajectory check, timed (to report the simulation without it)."""
    t0 = time.perf_counter()
    try:
        return _check(*a, **kw)
    finally:
        _CHECK["seconds"] += time.perf_counter() - t0


fleet.operations.control.controller.check_trajectories = _timed_check  # type: ignore[assignment]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="large_warehouse.yaml", help="a file in scenarios/")
    ap.add_argument("--sizes", default="50,100,200,500,1000")
    ap.add_argument("--horizon", type=float, default=3600.0, help="simulated seconds per run")
    ap.add_argument("--per-robot", type=float, default=10.0, help="orders per robot-hour")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batching", type=float, default=None,
                    help="dispatch batching window in seconds (default: the scenario's)")
    ap.add_argument("--warmup", type=float, default=600.0, help="seconds before steady state")
    ap.add_argument("--changes", action="store_true",
                    help="also list every recomputation after a box, a clear or a failure")
    ap.add_argument("--gc-young", type=int, default=None,
                    help="young objects per collection (default: the fleet commands' "
                         f"{cli.LONG_RUN_GC[0]})")
    args = ap.parse_args()
    if args.gc_young is not None and args.gc_young < 1:
        ap.error("--gc-young must be at least 1")
    thresholds = cli.LONG_RUN_GC if args.gc_young is None else (
        args.gc_young, *cli.LONG_RUN_GC[1:])
    print(f"machine: {machine()}")
    sc = load_scenario(ROOT / "scenarios" / args.scenario)
    base = world_from_dict(dict(sc.world or {}))
    if args.batching is not None:
        base = dataclasses.replace(base, batching_window=args.batching)
    print(f"world: {args.scenario}, horizon {args.horizon:g} s, {args.per_robot:g} orders per "
          f"robot-hour, box_rate {base.box_rate:g}/h, failure_rate {base.failure_rate:g} per "
          f"robot-hour, dispatch batching window {base.batching_window:g} s, seed {args.seed}, "
          f"garbage-collector thresholds {thresholds}\n",
          flush=True)
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        cfg = dataclasses.replace(base, fleet=n, horizon=args.horizon,
                                  arrival_rate=args.per_robot * n)
        _CHECK["seconds"] = 0.0
        t0 = time.perf_counter()
        with long_run_gc(thresholds):  # as the fleet commands run
            res = simulate(sc, cfg, seed=args.seed)
        wall = time.perf_counter() - t0
        check = _CHECK["seconds"]
        t = res.totals()
        secs = [r.seconds for r in res.run.recomputations]
        span = args.horizon - args.warmup
        late = [o for o in res.run.orders.values() if o.delivered is not None
                and args.warmup <= o.delivered <= args.horizon]
        times = list(res.arrivals.values()) + [u["arrival"] for u in res.unfinished
                                               if u.get("order") is None]
        arrived = [a for a in times if args.warmup <= a <= args.horizon]
        steady = round(len(late) * 3600 / span) if span > 0 else None
        steady_in = round(len(arrived) * 3600 / span) if span > 0 else None

        def ms(p: float, secs: list[float] = secs) -> float | None:
            return round(percentile(secs, p) * 1000, 1) if secs else None

        rows.append([
            n, round(cfg.arrival_rate), round(wall, 1), round(wall * 3600 / args.horizon, 1),
            round((wall - check) * 3600 / args.horizon, 1), round(check * 3600 / args.horizon, 1),
            t["orders"], t["delivered"], round(t["throughput_per_hour"] or 0.0), steady_in, steady,
            None if t["latency_p50"] is None else round(t["latency_p50"], 1),
            None if t["latency_p95"] is None else round(t["latency_p95"], 1),
            len(secs), ms(50), ms(99), ms(100), t["collisions"], t["deadlocks"],
            t["rejected_plans"], t["unfinished"], res.accounted(),
        ])
        print(f"  {n} robots: {wall:.1f} s wall", flush=True)
        if args.changes:
            for r in res.run.recomputations:
                if r.cause.startswith(("box", "robot")):
                    print(f"    t={r.time:.1f} s, {r.cause}: {r.robots} robots, "
                          f"{r.seconds * 1000:.0f} ms, {r.outcome[:110]}", flush=True)
    print()
    _saturation(rows)
    print(markdown_table(
        ["robots", "arrivals (/h)", "wall (s)", "wall per simulated hour (s)",
         "of which simulation (s/h)", "of which trajectory check (s/h)", "orders",
         "delivered", "throughput (/h)", "arrivals after warm-up (/h)",
         "throughput after warm-up (/h)", "latency p50 (s)", "latency p95 (s)", "recomputations",
         "recompute p50 (ms)", "recompute p99 (ms)", "recompute max (ms)", "collisions",
         "deadlocks", "rejected plans", "unfinished", "all accounted"], rows))


def _saturation(rows: list[list]) -> None:
    """Print the saturation fleet size: the smallest fleet whose steady throughput falls below
    95 % of its steady arrivals (arrivals scale with the fleet, so below it the warehouse keeps
    up and from it on congestion or planning cannot)."""
    for row in rows:
        n, arrived, delivered = row[0], row[9], row[10]
        if arrived and delivered is not None and delivered < 0.95 * arrived:
            print(f"saturation fleet size: {n} robots (steady throughput {delivered}/h against "
                  f"{arrived}/h arriving, {delivered / arrived:.0%})\n")
            return
    sizes = [row[0] for row in rows if row[9]]
    if sizes:
        print(f"saturation fleet size: not reached up to {max(sizes)} robots (steady throughput "
              f"at least 95 % of arrivals at every size)\n")


if __name__ == "__main__":
    main()
