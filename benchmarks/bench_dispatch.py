"""Where a large fleet's wall time goes: the controller's steps, timed over a window of a world run.

The world of ``scenarios/large_warehouse.yaml`` with ``--fleet`` robots (10 orders per robot-hour)
runs untimed up to ``--start`` simulated seconds, then every call of the steps below is timed
until ``--until`` (the run stops there; no trajectory check). Steps nest (a dispatch includes
its recomputation, which includes the plan check), so the column does not add up; the garbage
collector's time is measured by its callbacks. The collector runs with the thresholds of the
``fleet`` commands (``cli.long_run_gc``).

    python benchmarks/bench_dispatch.py [--fleet 1000] [--start 1000] [--until 1100] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import gc
import time
from typing import Any

from _common import ROOT, machine

import fleet.operations.control.controller as controller
import fleet.operations.control.incremental as incremental
import fleet.operations.control.reconfigure as reconfigure
import fleet.physical.plan_run as plan_run
import fleet.supervision.reservations as reservations
import fleet.supervision.spacetime as spacetime
from analysis.tables import markdown_table
from cli import long_run_gc
from fleet.config.io import load_scenario
from fleet.operations.world import simulate, world_from_dict

STEPS = [
    (controller.Controller, "dispatch", "dispatch: orders in, a new plan"),
    (reconfigure, "_recompute", "recomputation"),
    (reconfigure, "model_for", "automata (kept or built)"),
    (incremental, "model_for", "automata (kept or built)"),
    (incremental, "yielding_plan", "space-time planning of the new robots"),
    (reconfigure, "verify_supervisor", "plan check (verifier)"),
    (controller, "schedule", "schedule (dependency policy)"),
    (controller.Controller, "_cut", "cut at a change"),
    (plan_run.PlanRun, "rest", "the rest of the plan (at a cut)"),
    (reservations.Reservations, "reserve_kept", "kept robots' reservations"),
    (spacetime, "insert_moves", "new robots' moves inserted into the plan"),
    (spacetime, "plan_robot", "one robot's space-time search"),
    (plan_run.PlanRun, "__init__", "plan run set-up"),
    (controller.Controller, "advance", "execution (advance)"),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fleet", type=int, default=1000)
    ap.add_argument("--start", type=float, default=1000.0, help="simulated s before timing")
    ap.add_argument("--until", type=float, default=1100.0, help="simulated s to stop at")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print(f"world: large_warehouse.yaml, {args.fleet} robots, timed from {args.start:g} s to "
          f"{args.until:g} s, seed {args.seed}\n", flush=True)
    sc = load_scenario(ROOT / "scenarios" / "large_warehouse.yaml")
    cfg = dataclasses.replace(world_from_dict(dict(sc.world or {})), fleet=args.fleet,
                              horizon=args.until, arrival_rate=10.0 * args.fleet)
    total: collections.Counter[str] = collections.Counter()
    calls: collections.Counter[str] = collections.Counter()
    on = [False]

    def timed(owner: Any, name: str, label: str) -> None:
        real = getattr(owner, name)

        def call(*a: Any, **kw: Any) -> Any:
            if not on[0]:
                return real(*a, **kw)
            t = time.perf_counter()
            try:
                return real(*a, **kw)
            finally:
                total[label] += time.perf_counter() - t
                calls[label] += 1

        setattr(owner, name, call)

    for owner, name, label in STEPS:
        timed(owner, name, label)
    real_recompute = controller.Controller._recompute
    wall = [0.0]

    def recompute(self: Any, change: reconfigure.Change) -> Any:
        if not on[0] and change.time >= args.start:
            on[0], wall[0] = True, time.perf_counter()
        return real_recompute(self, change)

    controller.Controller._recompute = recompute  # type: ignore[method-assign]
    started: dict[str, float] = {}

    def collector(phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            started["t"] = time.perf_counter()
        elif on[0] and "t" in started:
            label = f"garbage collector, generation {info['generation']}"
            total[label] += time.perf_counter() - started["t"]
            calls[label] += 1

    gc.callbacks.append(collector)
    real_result = controller.Controller.result

    def result(self: Any, name: str, *, check: bool = True) -> Any:
        if on[0]:
            wall[0] = time.perf_counter() - wall[0]
        on[0] = False
        return real_result(self, name, check=False)

    controller.Controller.result = result  # type: ignore[method-assign]
    try:
        with long_run_gc():
            simulate(sc, cfg, seed=args.seed, check=False)
    finally:
        gc.callbacks.remove(collector)
    window = args.until - args.start
    print(f"wall time of the timed window: {wall[0]:.1f} s for {window:g} simulated s\n")
    rows = [[label, calls[label], round(total[label], 2),
             round(1000 * total[label] / max(calls[label], 1), 1)]
            for label in sorted(total, key=lambda k: -total[k])]
    print(markdown_table(["step", "calls", "total (s)", "per call (ms)"], rows))


if __name__ == "__main__":
    main()
