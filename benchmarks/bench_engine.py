"""The scheduling service's engine alone: how long a report waits while a plan is recomputed.

    python benchmarks/bench_engine.py [--horizon 600] [--robots 200] [--runs 3]
                                      [--against DIR]

The large map's world (orders, boxes) to ``--horizon`` fed to :class:`fleet.service.LiveFleet`
with simulated robots answering its commands (the tests' driver, ``tests/service_sim.py``: no
HTTP, no journal), under the garbage collector thresholds ``fleet serve`` runs with. Reported
per run: the engine cycles that recomputed the plan (a report arriving meanwhile waits for the
whole cycle, not only for the search), their median, 90th percentile and longest time, the
recomputation itself, the other cycles, and the moves, deliveries and collisions of the run.
``--against DIR``: also run the engine of another checkout (``git worktree add DIR REV``),
alternating run by run in fresh processes on the same inputs, with the ratio of the medians.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from _common import ROOT, alternate, machine, revision, side_by_side_args


def one(tree: Path, horizon: float, robots: int, seed: int) -> dict[str, float]:
    """One run of ``tree``'s engine (in this process: ``tree`` first on the path)."""
    import gc

    sys.path.insert(0, str(tree))
    from analysis.tables import percentile
    from fleet.config.io import load_scenario
    from fleet.operations.world import world_from_dict
    from fleet.service.engine import LiveFleet
    from fleet.service.feed import world_feed
    from fleet.service.messages import Cycle, EventRequest, OrderRequest, Report
    from tests.service_sim import drive

    gc.set_threshold(500_000, 20, 100)  # (cli.LONG_RUN_GC, as fleet serve runs)
    sc = load_scenario(tree / "scenarios" / "large_warehouse.yaml")
    cfg = dataclasses.replace(world_from_dict(dict(sc.world or {})), fleet=robots)
    inputs: list[tuple[float, OrderRequest | EventRequest]] = []
    for f in world_feed(sc, cfg, seed, horizon):
        b = f.body
        inputs.append((f.at, OrderRequest(len(inputs) + 1, b.get("item"), b.get("start"),
                                          b.get("goal"), f.at) if f.kind == "order"
                       else EventRequest(b["kind"], int(b["cell"]))))
    recomputing: list[float] = []
    plain: list[float] = []
    searches: list[float] = []
    step = LiveFleet.step

    def timed_step(self: LiveFleet, inputs: Sequence[OrderRequest | EventRequest | Report],
                   now: float, cause: str | None = None) -> Cycle:
        t = time.perf_counter()
        out = step(self, inputs, now, cause)
        (recomputing if out.recomputations else plain).append(time.perf_counter() - t)
        searches.extend(out.seconds)
        return out

    LiveFleet.step = timed_step  # type: ignore[method-assign]  # (timed, in this child only)
    eng = LiveFleet(sc, robots, seed=seed, window=cfg.batching_window)
    d = drive(sc, robots, inputs, engine=eng)
    delivered = sum(o.delivered is not None for o in eng.state.orders.values())

    def q(v: list[float], p: float) -> float:
        return round(percentile(v, p) * 1000, 2)

    return {"recomputing cycles": len(recomputing),
            "recomputing cycle p50 (ms)": q(recomputing, 50),
            "recomputing cycle p90 (ms)": q(recomputing, 90),
            "recomputing cycle max (ms)": q(recomputing, 100),
            "recomputation p50 (ms)": q(searches, 50),
            "other cycles": len(plain), "other cycle p99 (ms)": q(plain, 99),
            "moves": len(d.moves), "delivered": delivered,
            "collisions": d.trajectory.collisions}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--horizon", type=float, default=600.0, help="orders up to (time units)")
    ap.add_argument("--robots", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    side_by_side_args(ap, runs=3)
    args = ap.parse_args()
    if args.one is not None:
        print(json.dumps(one(args.one, args.horizon, args.robots, args.seed)))
        return
    from analysis.tables import markdown_table

    print(f"machine: {machine()}\n", flush=True)
    trees = [ROOT] + ([args.against.resolve()] if args.against else [])
    if args.against is not None and not (args.against / "fleet" / "service").is_dir():
        sys.exit(f"bench_engine: error: {args.against} is not a checkout with fleet/service")
    got = alternate(__file__, trees, args.runs, ["--horizon", str(args.horizon), "--robots",
                                                 str(args.robots), "--seed", str(args.seed)])
    head = list(got[ROOT][0])
    rows = [[revision(t), k + 1, *r.values()] for t in trees for k, r in enumerate(got[t])]
    print(f"\n## the engine alone: large map, {args.robots} robots, the world's orders and "
          f"boxes to {args.horizon:g} s, seed {args.seed}\n")
    print(markdown_table(["code", "run", *head], rows))
    if args.against is not None:
        key = "recomputing cycle p50 (ms)"
        mine = statistics.median(r[key] for r in got[ROOT])
        base = statistics.median(r[key] for r in got[trees[1]])
        print(f"\nrecomputing cycle, median of the runs' medians: {mine:.1f} ms against "
              f"{base:.1f} ms ({mine / base:.2f} x)")


if __name__ == "__main__":
    main()
