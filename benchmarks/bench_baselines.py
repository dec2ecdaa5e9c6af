"""iSupCon's makespan against OR-Tools CP-SAT and prioritized planning on the case-study layout.

    python benchmarks/bench_baselines.py [--instances 20] [--time-limit 20]

Batches of 5, 10 and 15 robots from the waiting area with seeded random tasks. All makespans in
steps (rounds) under the same step rule; each plan is checked by the independent verifier.
"""

from __future__ import annotations

import argparse
import statistics

from _common import ROOT, machine

from analysis.tables import markdown_table
from fleet.config.io import load_scenario
from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.models.automaton import build_models
from fleet.models.tasks import random_tasks
from fleet.supervision.baselines import (
    optimal_makespan,
    plan_paths,
    prioritized_plan,
    schedule_paths,
)
from fleet.supervision.isupcon import isupcon, lower_bound
from fleet.supervision.verify import verify_supervisor


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--instances", type=int, default=20)
    ap.add_argument("--time-limit", type=float, default=20.0)
    args = ap.parse_args()
    print(f"machine: {machine()}\n")
    layout = load_scenario(ROOT / "scenarios" / "case_study.yaml").layout
    rows = []
    for n in (5, 10, 15):
        r = {k: [] for k in ("default", "longest", "faithful", "paths", "pp", "lb")}
        proven = 0
        t_opt = []
        faithful_found = 0
        for seed in range(args.instances):
            models = build_models(layout, random_tasks(layout, n, 1000 * n + seed))
            sup = isupcon(models)
            single = isupcon(models, entry="longest")
            opt = optimal_makespan(models, time_limit=args.time_limit,
                                   hint=sup.round_events(), horizon=sup.makespan_rounds)
            ps = schedule_paths(models, plan_paths(models, sup.plan),
                                time_limit=args.time_limit, hint_steps=sup.round_events())
            pp = prioritized_plan(models)
            for b in (opt, ps, pp):
                assert verify_supervisor(b.supervisor(models), layout=layout).ok, b.name
            if opt.status != "optimal":
                continue
            proven += 1
            t_opt.append(opt.seconds)
            o = opt.makespan
            r["default"].append(sup.makespan_rounds / o)
            r["longest"].append(single.makespan_rounds / o)
            r["paths"].append(ps.makespan / o)
            r["pp"].append(pp.makespan / o if pp.makespan else float("nan"))
            r["lb"].append(lower_bound(models) / o)
            try:
                f = isupcon(models, mode="faithful", max_states=20_000)
                r["faithful"].append(f.makespan_rounds / o)
                faithful_found += 1
            except (NoSupervisorError, BudgetExceededError):
                pass

        def med(key: str, r: dict = r) -> str:
            return f"{statistics.median(r[key]):.3f}" if r[key] else "-"

        rows.append([
            n, f"{proven}/{args.instances}", f"{statistics.median(t_opt):.2f} s",
            med("lb"), med("default"), f"{max(r['default']):.2f}", med("longest"), med("paths"),
            med("pp"), f"{med('faithful')} ({faithful_found})",
        ])
    print(markdown_table(
        ["robots", "optimum proven", "CP-SAT time (median)", "LB / opt", "iSupCon default / opt",
         "default max", "one entry rule / opt", "iSupCon paths, best timing / opt",
         "prioritized planning / opt", "faithful / opt (solved)"], rows))


if __name__ == "__main__":
    main()
