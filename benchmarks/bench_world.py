"""The stochastic world: a whole day's wall time, throughput against load, peak-hour recomputes.

    python benchmarks/bench_world.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

from _common import ROOT, machine

from analysis.tables import markdown_table, percentile
from fleet.config.io import load_scenario
from fleet.operations.world import simulate, world_from_dict


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    print(f"machine: {machine()}\n")
    day = load_scenario(ROOT / "scenarios" / "baseline_day.yaml")
    cfg = world_from_dict(dict(day.world or {}))
    rows = []
    for check in (False, True):
        t0 = time.perf_counter()
        res = simulate(day, cfg, seed=0, check=check)
        wall = time.perf_counter() - t0
        isup = sum(r.seconds for r in res.run.recomputations)
        t = res.totals()
        rows.append(["yes" if check else "no", f"{wall:.1f} s", f"{isup:.2f} s ({isup / wall:.0%})",
                     t["orders"], t["delivered"], f"{t['throughput_per_hour']:.0f}",
                     t["recomputations"], t["boxes"], t["failures"], t["collisions"],
                     t["deadlocks"], res.accounted()])
    print("## The 8-hour baseline day (30 robots, 240 orders/h, boxes and failures), one core\n")
    print(markdown_table(["trajectory check", "wall time", "in iSupCon", "orders", "delivered",
                          "throughput/h", "recomputations", "boxes", "failures", "collisions",
                          "deadlocks", "all accounted"], rows))

    print(f"\n## Throughput against arrival rate (1 h, no faults, {args.seeds} seeds, mean)\n")
    rates = [240, 480, 960, 1440, 2160, 2880, 3600]
    rows = []
    for fleet in (10, 20, 30):
        row = [fleet]
        for rate in rates:
            c = dataclasses.replace(cfg, fleet=fleet, horizon=3600.0, arrival_rate=rate,
                                    box_rate=0.0, failure_rate=0.0)
            thr = [simulate(day, c, seed=s, check=False).totals()["throughput_per_hour"]
                   for s in range(args.seeds)]
            row.append(f"{statistics.fmean(thr):.0f}")
        rows.append(row)
    print(markdown_table(["robots"] + [f"{r}/h" for r in rates], rows))

    peak = load_scenario(ROOT / "scenarios" / "peak_hour.yaml")
    pcfg = world_from_dict(dict(peak.world or {}))
    secs = []
    for s in range(args.seeds):
        res = simulate(peak, pcfg, seed=s, check=False)
        secs += [r.seconds for r in res.run.recomputations]
    print(f"\n## Recomputations in the peak-hour scenario (4 h, {args.seeds} seeds)\n")
    print(markdown_table(["recomputations", "p50", "p95", "max"],
                         [[len(secs), f"{percentile(secs, 50) * 1000:.2f} ms",
                           f"{percentile(secs, 95) * 1000:.2f} ms", f"{max(secs) * 1000:.2f} ms"]]))


if __name__ == "__main__":
    main()
