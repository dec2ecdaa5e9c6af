"""Capacity of the case-study layout: throughput against fleet size, its knee (fleet capacity).

    python benchmarks/bench_capacity.py [--runs 5] [--sizes 5,10,15,20,25,30,40]
                                        [--rate 3600] [--horizon 1800] [--jobs 2]

``baseline_day`` (the 7 x 10 case-study layout) with orders arriving faster than any fleet
serves them (``--rate`` per hour), no boxes or failures, the fleet swept; one ``fleet capacity``
batch in a temporary folder. Prints its table, the knee and the smallest fleet meeting 1,500
orders/h with 95 % confidence.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from _common import machine

from cli import main as fleet


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--sizes", default="5,10,15,20,25,30,40")
    ap.add_argument("--rate", type=float, default=3600.0, help="orders per hour")
    ap.add_argument("--horizon", type=float, default=1800.0, help="simulated seconds per run")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    print(f"machine: {machine()}\n", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        code = fleet(["capacity", "baseline_day", "--runs", str(args.runs), "--jobs",
                      str(args.jobs), "--sweep", f"world.fleet={args.sizes}",
                      "--set", f"world.horizon={args.horizon:g}",
                      "--set", f"world.arrival_rate={args.rate:g}",
                      "--set", "world.box_rate=0", "--set", "world.failure_rate=0",
                      "--throughput", "1500", "--out", str(Path(tmp) / "cap")])
        print(f"\nexit {code}, {time.perf_counter() - t0:.0f} s wall")


if __name__ == "__main__":
    main()
