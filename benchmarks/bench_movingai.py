"""iSupCon on MovingAI warehouse-10-20-10-2-1 (161 x 63), tasks from the .scen files.

Two variants: robots wait off the grid and enter at their start cell (every instance is
solvable), and robots start on their start cells (MAPF rules: some instances have no solution on
shortest paths). Times include model building. Off-grid entry compares the default search
(space-time) with the sequential-clearance search, beside LaCAM3's figures from
``../shared/benchmarks/peers/``.

    python benchmarks/bench_movingai.py [--scens 3] [--sizes 100,200,500,1000]
"""

from __future__ import annotations

import argparse
import statistics
import time

from _common import MOVINGAI, machine, timed

from analysis.tables import markdown_table
from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.models.automaton import build_models
from fleet.supervision.isupcon import isupcon, lower_bound
from fleet.supervision.verify import verify_supervisor

PEERS = MOVINGAI.parent / "peers" / "lacam3-warehouse-10-20-10-2-1.csv"


def _lacam3() -> dict[tuple[str, int], int]:
    """LaCAM3's first-solution makespan per (scen, agents), from the peers' CSV."""
    import csv

    if not PEERS.exists():
        return {}
    with PEERS.open() as f:
        return {(r["scen"], int(r["agents"])): int(r["makespan"]) for r in csv.DictReader(f)
                if r["solved"] == "1"}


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

    peers = _lacam3()
    print(f"## Robots enter from off the grid (random-1..{args.scens}.scen)\n")
    print("fleet's default search (space-time) and the sequential-clearance search on the same "
          "models; LaCAM3's first-solution makespan on the same pairs under MAPF rules "
          f"({PEERS.name}).\n")
    rows = []
    for n in sizes:
        cols: dict[str, list[float]] = {k: [] for k in (
            "build", "st", "st_t", "cl", "cl_t", "lb", "lacam", "ratio")}
        ok = True
        for k, ents in enumerate(scens, start=1):
            models, t_build = timed(
                lambda ents=ents, n=n: build_models(layout, scen_tasks(layout, ents, n))
            )
            sup, t_st = timed(lambda models=models: isupcon(
                models, max_states=args.budget, search="spacetime"))
            ok = ok and verify_supervisor(sup, layout=layout).ok
            cl, t_cl = timed(lambda models=models: isupcon(
                models, max_states=args.budget, search="clearance"))
            ok = ok and verify_supervisor(cl, layout=layout).ok
            lacam = peers.get((f"random-{k}", n))
            cols["build"].append(t_build)
            cols["st"].append(sup.makespan_rounds)
            cols["st_t"].append(t_build + t_st)
            cols["cl"].append(cl.makespan_rounds)
            cols["cl_t"].append(t_build + t_cl)
            cols["lb"].append(lower_bound(models))
            if lacam is not None:
                cols["lacam"].append(lacam)
                cols["ratio"].append(sup.makespan_rounds / lacam)
        med = statistics.median
        rows.append([
            n, f"{len(scens)}/{len(scens)}", round(med(cols["build"]), 2),
            int(med(cols["st"])), round(max(cols["st_t"]), 2),
            int(med(cols["cl"])), round(max(cols["cl_t"]), 2), int(med(cols["lb"])),
            int(med(cols["lacam"])) if cols["lacam"] else None,
            round(max(cols["ratio"]), 2) if cols["ratio"] else None, ok,
        ])
    print(markdown_table(
        ["robots", "solved", "build median (s)", "space-time rounds (median)",
         "space-time total max (s)", "clearance rounds (median)", "clearance total max (s)",
         "lower bound (median)", "LaCAM3 first makespan (median)",
         "space-time / LaCAM3 (worst instance)", "verified"], rows))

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
