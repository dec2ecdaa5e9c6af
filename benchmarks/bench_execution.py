"""The case study end to end under both execution policies, with and without disturbances.

    python benchmarks/bench_execution.py [--seeds 20]

Disturbed runs: speed factors uniform in [0.5, 1.5] per robot and exponential delays (mean 0.5
time units) before each commanded move, drawn from the seed.
"""

from __future__ import annotations

import argparse
import statistics

from _common import ROOT, machine, timed

from analysis.tables import markdown_table
from fleet.config.io import load_scenario
from fleet.operations.run import run_scenario


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    print(f"machine: {machine()}\n")
    sc = load_scenario(ROOT / "scenarios" / "case_study.yaml")
    rows = []
    base = {}
    for disturbed in (False, True):
        for policy in ("rounds", "dependency"):
            spans, seps, recs, wall = [], [], [], []
            delivered = collisions = violations = deadlocks = 0
            seeds = range(args.seeds) if disturbed else range(1)
            for seed in seeds:
                kw = {"speed_range": (0.5, 1.5), "delay_mean": 0.5} if disturbed else {}
                res, dt = timed(lambda seed=seed, kw=kw, policy=policy: run_scenario(
                    sc, policy=policy, seed=seed, **kw))
                s = res.summary()
                spans.append(res.makespan)
                seps.append(s["min_separation"])
                recs.append(max(r.seconds for r in res.recomputations))
                wall.append(dt)
                delivered += s["deliveries"] == 30
                collisions += s["collisions"]
                violations += s["cell_order_violations"]
                deadlocks += s["deadlocks"]
            mean = statistics.mean(spans)
            base.setdefault(disturbed, mean)
            rows.append([
                "speed 0.5-1.5, delays 0.5" if disturbed else "nominal (F = I, d = 0.1)",
                policy, len(spans), f"{mean:.1f}", f"{mean / base[disturbed]:.2f}",
                f"{delivered}/{len(spans)}", collisions, violations, deadlocks,
                f"{min(seps):.3f}", f"{max(recs) * 1000:.1f} ms", f"{statistics.mean(wall):.2f} s",
            ])
    print(markdown_table(
        ["conditions", "policy", "runs", "makespan (mean, time units)", "vs rounds",
         "all 30 delivered", "collisions", "cell-order violations", "deadlocks",
         "smallest separation", "slowest recomputation", "simulation wall time"], rows))


if __name__ == "__main__":
    main()
