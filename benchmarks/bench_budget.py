"""Time limits that hold: ``isupcon(..., time_limit=T)`` against the wall time it really took.

Every search (``auto``, ``spacetime``, ``clearance``, ``pibt``) on the first 400 agents of
MovingAI ``warehouse-10-20-10-2-1-random-1.scen``, robots entering from off the grid and robots
on their start cells, with time limits from 0.1 ms to 2 s. The models and the sidings are built
before the clock starts (they are not part of the search). A limit holds when the call returns
(a supervisor, a proof that none exists, or ``BudgetExceededError``) within ``1.1 T + 10 ms``.

    python benchmarks/bench_budget.py [--robots 400] [--limits 0.0001,0.01,...]
"""

from __future__ import annotations

import argparse
import time

from _common import MOVINGAI, machine

from analysis.tables import markdown_table
from cli import long_run_gc
from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.models import build_models
from fleet.supervision.isupcon import isupcon
from fleet.supervision.yielding import grid_sidings

LIMITS = "0.0001,0.01,0.05,0.1,0.2,0.3,0.5,0.7,1,2"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", type=int, default=400)
    ap.add_argument("--limits", default=LIMITS, help="time limits in seconds, comma-separated")
    args = ap.parse_args()
    limits = [float(x) for x in args.limits.split(",")]
    print(f"machine: {machine()}\n")
    layout = read_map(MOVINGAI / "warehouse-10-20-10-2-1.map")
    ents = read_scen(MOVINGAI / "warehouse-10-20-10-2-1-random-1.scen")
    rows = []
    with long_run_gc():  # as the fleet commands run
        for on_grid in (False, True):
            models = build_models(layout, scen_tasks(layout, ents, args.robots, on_grid=on_grid))
            sidings = grid_sidings(layout)
            for search in ("auto", "spacetime", "clearance", "pibt"):
                worst = 0.0
                outcomes = {"supervisor": 0, "gave up": 0, "proof": 0}
                for limit in limits:
                    t0 = time.perf_counter()
                    try:
                        isupcon(models, time_limit=limit, search=search, sidings=sidings)
                        outcomes["supervisor"] += 1
                    except BudgetExceededError:
                        outcomes["gave up"] += 1
                    except NoSupervisorError:  # (the exhaustive core search's verdict)
                        outcomes["proof"] += 1
                    took = time.perf_counter() - t0
                    worst = max(worst, (took - limit) / (0.1 * limit + 0.01))
                rows.append(["on their start cells" if on_grid else "from off the grid", search,
                             len(limits), outcomes["supervisor"], outcomes["gave up"],
                             outcomes["proof"],
                             round(worst, 2), worst <= 1.0])
                print(f"  {rows[-1]}", flush=True)
    print()
    print(markdown_table(
        [f"robots ({args.robots})", "search", "limits tried", "supervisor found", "gave up",
         "no supervisor (shortest paths)",
         "worst overrun / allowed (10 % + 10 ms)", "every limit held"], rows))


if __name__ == "__main__":
    main()
