"""Detour escalation on MovingAI warehouse-10-20-10-2-1 with robots on their start cells.

Robots start on their start cells (MAPF rules), where shortest paths often cannot get robots past
each other; the robots of each uncertified core get detours +4, then +8 events
(:func:`fleet.supervision.detours.supervise_with_detours`, as the controller escalates). Every supervisor is
checked by the independent verifier, the same linear replay the controller runs before executing
a plan: the table gives its time beside the search's.

    python benchmarks/bench_detours.py [--scens 1,2,3] [--sizes 100,200,500]
"""

from __future__ import annotations

import argparse

from _common import MOVINGAI, machine, timed

from analysis.tables import markdown_table
from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.supervision.detours import supervise_with_detours
from fleet.supervision.verify import verify_supervisor


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scens", default="1,2,3")
    ap.add_argument("--sizes", default="100,200,500")
    args = ap.parse_args()
    print(f"machine: {machine()}\n")
    layout = read_map(MOVINGAI / "warehouse-10-20-10-2-1.map")
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        for k in args.scens.split(","):
            scen = f"warehouse-10-20-10-2-1-random-{k}.scen"
            tasks = scen_tasks(layout, read_scen(MOVINGAI / scen), n, on_grid=True)
            try:
                res, t_search = timed(lambda tasks=tasks: supervise_with_detours(layout, tasks))
            except NoSupervisorError as exc:
                rows.append([n, k, "no supervisor (detours up to 8)", None, None, len(exc.robots),
                             None, None, None, None])
                continue
            except BudgetExceededError:
                rows.append([n, k, "out of budget", None, None, None, None, None, None, None])
                continue
            rep, t_check = timed(lambda res=res: verify_supervisor(res.supervisor, layout=layout))
            rows.append([
                n, k, "verified" if rep.ok else f"REJECTED: {rep.problems[0]}",
                len(res.attempts) + 1, len(res.slack), None, res.supervisor.makespan_rounds,
                round(t_search, 2), round(t_check * 1000, 1), round(100 * t_check / t_search, 2),
            ])
            print(f"  {n} robots, random-{k}: {rows[-1][2]} in {t_search:.1f} s", flush=True)
    print()
    print(markdown_table(
        ["robots", "scen (random-k)", "outcome", "attempts", "robots with detours",
         "robots named by the verdict", "rounds",
         "search incl. models (s)", "check (ms)", "check / search (%)"], rows))


if __name__ == "__main__":
    main()
