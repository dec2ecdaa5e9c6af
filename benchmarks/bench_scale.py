"""The large warehouse at scale: fleet size against wall time, throughput, latency, recomputation.

The world of ``scenarios/large_warehouse.yaml`` (MovingAI warehouse-10-20-10-2-1, 161 x 63, boxes
and failures) with the fleet size varied and the arrival rate scaled with it (``--per-robot``
orders per robot-hour), one seeded run per size on one core. Wall time per simulated hour is
the run's wall time scaled by ``3600 / horizon``: with a horizon shorter than an hour it includes
the start-up transient (the whole fleet dispatched at once) at a larger share than a full hour.

    python benchmarks/bench_scale.py [--sizes 50,100,200,500,1000] [--horizon 3600] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from _common import ROOT, machine

from analysis.tables import markdown_table, percentile
from fleet.io import load_scenario
from fleet.world import simulate, world_from_dict


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="50,100,200,500,1000")
    ap.add_argument("--horizon", type=float, default=3600.0, help="simulated seconds per run")
    ap.add_argument("--per-robot", type=float, default=10.0, help="orders per robot-hour")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    sc = load_scenario(ROOT / "scenarios" / "large_warehouse.yaml")
    base = world_from_dict(dict(sc.world or {}))
    print(f"world: large_warehouse.yaml, horizon {args.horizon:g} s, {args.per_robot:g} orders per "
          f"robot-hour, box_rate {base.box_rate:g}/h, failure_rate {base.failure_rate:g} per "
          f"robot-hour, seed {args.seed}\n", flush=True)
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        cfg = dataclasses.replace(base, fleet=n, horizon=args.horizon,
                                  arrival_rate=args.per_robot * n)
        t0 = time.perf_counter()
        res = simulate(sc, cfg, seed=args.seed)
        wall = time.perf_counter() - t0
        t = res.totals()
        secs = [r.seconds for r in res.run.recomputations]

        def ms(p: float, secs: list[float] = secs) -> float | None:
            return round(percentile(secs, p) * 1000, 1) if secs else None

        rows.append([
            n, round(cfg.arrival_rate), round(wall, 1), round(wall * 3600 / args.horizon, 1),
            t["orders"], t["delivered"], round(t["throughput_per_hour"] or 0.0),
            None if t["latency_p50"] is None else round(t["latency_p50"], 1),
            None if t["latency_p95"] is None else round(t["latency_p95"], 1),
            len(secs), ms(50), ms(99), ms(100), t["collisions"], t["deadlocks"],
            t["rejected_plans"], t["unfinished"], res.accounted(),
        ])
        print(f"  {n} robots: {wall:.1f} s wall", flush=True)
    print()
    print(markdown_table(
        ["robots", "arrivals (/h)", "wall (s)", "wall per simulated hour (s)", "orders",
         "delivered", "throughput (/h)", "latency p50 (s)", "latency p95 (s)", "recomputations",
         "recompute p50 (ms)", "recompute p99 (ms)", "recompute max (ms)", "collisions",
         "deadlocks", "rejected plans", "unfinished", "all accounted"], rows))


if __name__ == "__main__":
    main()
