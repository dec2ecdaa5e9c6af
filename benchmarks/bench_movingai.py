"""iSupCon on MovingAI warehouse-10-20-10-2-1 (161 x 63), tasks from the .scen files.

Two variants: robots wait off the grid and enter at their start cell (every instance is
solvable), and robots start on their start cells (MAPF rules: some instances have no solution on
shortest paths). Times include model building. Off-grid entry compares the default search
(space-time) with the sequential-clearance search, beside LaCAM3's figures from
``../shared/benchmarks/peers/``. The garbage collector runs with the thresholds of the ``fleet``
commands (``cli.long_run_gc``), as ``fleet supervise`` computes these supervisors.

    python benchmarks/bench_movingai.py [--scens 3] [--sizes 100,200,500,1000]
"""

from __future__ import annotations

import argparse
import statistics
import time

from _common import MOVINGAI, machine, timed

from analysis.tables import markdown_table
from cli import long_run_gc
from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.models import build_models
from fleet.models.automaton import GridPaths
from fleet.supervision.budget import MAX_STATES
from fleet.supervision.isupcon import isupcon, lower_bound
from fleet.supervision.verify import verify_supervisor
from fleet.supervision.yielding import grid_sidings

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
    with long_run_gc():  # as the fleet commands run
        _main()


def _main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scens", type=int, default=3)
    ap.add_argument("--sizes", default="100,200,500,1000")
    ap.add_argument("--budget", type=int, default=MAX_STATES)
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"machine: {machine()}\n")
    layout = read_map(MOVINGAI / "warehouse-10-20-10-2-1.map")
    scens = [read_scen(MOVINGAI / f"warehouse-10-20-10-2-1-random-{k}.scen")
             for k in range(1, args.scens + 1)]

    peers = _lacam3()
    print(f"## Robots enter from off the grid (random-1..{args.scens}.scen)\n")
    print("fleet's default search (space-time), the sequential-clearance search and PIBT "
          "(robots pushed out of their cells back off) on the same models; LaCAM3's first-solution makespan on the same pairs under MAPF rules "
          f"({PEERS.name}).\n")
    rows = []
    for n in sizes:
        cols: dict[str, list[float]] = {k: [] for k in (
            "build", "st", "st_t", "cl", "cl_t", "pb", "pb_t", "lb", "lacam", "ratio", "pratio")}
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
            pb, t_pb = timed(lambda models=models: isupcon(
                models, max_states=args.budget, search="pibt",
                sidings=grid_sidings(layout)))
            ok = ok and verify_supervisor(pb, layout=layout).ok
            cols["pb"].append(pb.makespan_rounds)
            cols["pb_t"].append(t_build + t_pb)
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
                cols["pratio"].append(pb.makespan_rounds / lacam)
        med = statistics.median
        rows.append([
            n, f"{len(scens)}/{len(scens)}", round(med(cols["build"]), 2),
            int(med(cols["st"])), round(max(cols["st_t"]), 2),
            int(med(cols["cl"])), round(max(cols["cl_t"]), 2),
            int(med(cols["pb"])), round(max(cols["pb_t"]), 2), int(med(cols["lb"])),
            int(med(cols["lacam"])) if cols["lacam"] else None,
            round(max(cols["ratio"]), 2) if cols["ratio"] else None,
            round(max(cols["pratio"]), 2) if cols["pratio"] else None, ok,
        ])
    print(markdown_table(
        ["robots", "solved", "build median (s)", "space-time rounds (median)",
         "space-time total max (s)", "clearance rounds (median)", "clearance total max (s)",
         "PIBT rounds (median)", "PIBT total max (s)",
         "lower bound (median)", "LaCAM3 first makespan (median)",
         "space-time / LaCAM3 (worst instance)", "PIBT / LaCAM3 (worst instance)", "verified"],
        rows))

    print(f"\n## Robots start on their start cells (MAPF rules), budget {args.budget} states\n")
    print("isupcon's default search with sidings (robots may back off: PIBT first, as most "
          "robots stand on the grid), as the controller calls it; every plan replayed by the "
          "verifier. Times include building the models; LaCAM3's first-solution time on the "
          f"same pairs from {PEERS.name}.\n")
    times = _lacam3_ms()
    rows = []
    for n in sizes:
        for k, ents in enumerate(scens, start=1):
            (models, paths), t_build = timed(lambda ents=ents, n=n: _on_grid(layout, ents, n))
            t0 = time.perf_counter()
            try:
                sup = isupcon(models, max_states=args.budget, sidings=grid_sidings(layout, paths))
                outcome, method = "solved", sup.stats.method
                rounds: int | None = sup.makespan_rounds
                ok: bool | None = verify_supervisor(sup, layout=layout).ok
            except NoSupervisorError:
                outcome, method, rounds, ok = "no supervisor", "", None, None
            except BudgetExceededError:
                outcome, method, rounds, ok = "out of budget", "", None, None
            t_search = time.perf_counter() - t0
            total = t_build + t_search
            lac = times.get((f"random-{k}", n))
            rows.append([n, k, outcome, method, rounds, lower_bound(models), round(t_build, 2),
                         round(t_search, 2), round(total, 2),
                         round(lac / 1000, 2) if lac else None,
                         round(total / (lac / 1000), 2) if lac else None, ok])
    print(markdown_table(
        ["robots", "scen (random-k)", "outcome", "method", "rounds", "lower bound",
         "build (s)", "search (s)", "total (s)", "LaCAM3 first solution (s)",
         "total / LaCAM3", "verified"], rows))


def _lacam3_ms() -> dict[tuple[str, int], float]:
    """LaCAM3's first-solution time (median, ms) per (scen, agents), from the peers' CSV."""
    import csv

    if not PEERS.exists():
        return {}
    with PEERS.open() as f:
        return {(r["scen"], int(r["agents"])): float(r["first_solution_ms_median"])
                for r in csv.DictReader(f) if r["solved"] == "1"}


def _on_grid(layout, ents, n):  # type: ignore[no-untyped-def]
    """The models of the first ``n`` agents on their start cells, and the grid distances."""
    paths = GridPaths(layout)
    return build_models(layout, scen_tasks(layout, ents, n, on_grid=True), paths=paths), paths


if __name__ == "__main__":
    main()
