"""iSupCon on MovingAI warehouse-10-20-10-2-1 (161 x 63), tasks from the .scen files.

Two variants: robots wait off the grid and enter at their start cell (every instance is
solvable), and robots start on their start cells (MAPF rules: some instances have no solution on
shortest paths). Times include model building.

    python benchmarks/bench_movingai.py [--scens 3] [--sizes 100,200,500,1000]
"""

from __future__ import annotations

import argparse
import statistics
import time

from _common import MOVINGAI, machine, timed

from analysis.tables import markdown_table
from fleet.automaton import build_models
from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.isupcon import isupcon, lower_bound
from fleet.movingai import read_map, read_scen, scen_tasks
from fleet.verify import verify_supervisor


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scens", type=int, default=3)
    ap.add_argument("--sizes", default="100,200,500,1000")
    ap.add_argument("--budget", type=int, default=2_000_000)
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"machine: {machine()}\n")
    layout = read_map(MOVINGAI / "warehouse-10-20-10-2-1.map")
    scens = [read_scen(MOVINGAI / f"warehouse-10-20-10-2-1-random-{k}.scen")
             for k in range(1, args.scens + 1)]

    print(f"## Robots enter from off the grid (random-1..{args.scens}.scen)\n")
    rows = []
    for n in sizes:
        tb, ts, rounds, lbs, seq, ok = [], [], [], [], [], True
        for ents in scens:
            models, t_build = timed(
                lambda ents=ents, n=n: build_models(layout, scen_tasks(layout, ents, n))
            )
            sup, t_search = timed(lambda models=models: isupcon(models, max_states=args.budget))
            ok = ok and verify_supervisor(sup, layout=layout).ok
            tb.append(t_build)
            ts.append(t_search)
            rounds.append(sup.makespan_rounds)
            lbs.append(lower_bound(models))
            seq.append(sum(m.trip_length() for m in models))
        rows.append([
            n, f"{len(scens)}/{len(scens)}", f"{statistics.median(tb):.2f} s",
            f"{statistics.median(ts):.2f} s", f"{max(a + b for a, b in zip(tb, ts, strict=True)):.2f} s",
            int(statistics.median(rounds)), int(statistics.median(lbs)),
            f"{statistics.median(r / lb for r, lb in zip(rounds, lbs, strict=True)):.2f}",
            int(statistics.median(seq)), ok,
        ])
    print(markdown_table(
        ["robots", "solved", "build (median)", "search (median)", "total (max)", "rounds",
         "lower bound", "rounds/LB", "one-at-a-time events", "verified"], rows))

    print(f"\n## Robots start on their start cells (MAPF rules), budget {args.budget} states\n")
    rows = []
    for n in sizes:
        verdict = {"solved": [], "infeasible": [], "budget": []}
        named = []
        for ents in scens:
            models = build_models(layout, scen_tasks(layout, ents, n, on_grid=True))
            t0 = time.perf_counter()
            try:
                isupcon(models, max_states=args.budget)
                kind = "solved"
            except NoSupervisorError as exc:
                kind = "infeasible"
                named.append(len(exc.robots))
            except BudgetExceededError:
                kind = "budget"
            verdict[kind].append(time.perf_counter() - t0)

        def cell(k: str, verdict: dict = verdict) -> str:
            ts = verdict[k]
            return f"{len(ts)} ({max(ts):.2f} s)" if ts else "0"

        rows.append([n, len(scens)] + [cell(k) for k in ("solved", "infeasible", "budget")])
    print(markdown_table(
        ["robots", "instances", "solved (slowest)", "proven infeasible (slowest)",
         "out of budget (slowest)"], rows))


if __name__ == "__main__":
    main()
