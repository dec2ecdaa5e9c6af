"""iSupCon's makespan against OR-Tools CP-SAT and prioritized planning on the case-study layout.

    python benchmarks/bench_baselines.py [--sizes 5,10,15] [--instances 20] [--time-limit 20]
                                         [--before TREE]

Batches of robots from the waiting area with seeded random tasks (robot count n, instance k:
``random_tasks(layout, n, 1000 * n + k)``). All makespans in steps (rounds) under the same step
rule; each plan is checked by the independent verifier. With ``--before`` the default mode of
another checkout of fleet (a git worktree of an older commit) plans the same instances in a
subprocess, for the ratio of today's default to that one's.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

from _common import ROOT, machine

from analysis.tables import markdown_table
from fleet.config.io import load_scenario
from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.models import build_models
from fleet.models.tasks import random_tasks
from fleet.supervision.baselines import optimal_makespan, prioritized_plan, schedule_paths
from fleet.supervision.isupcon import isupcon, lower_bound
from fleet.supervision.retime import plan_paths
from fleet.supervision.verify import verify_supervisor

# Run in the other checkout: its public API (fleet.isupcon, fleet.build_models,
# fleet.random_tasks) has not changed; the scenario loader has moved.
_BEFORE = """
import json, sys
try:
    from fleet.config.io import load_scenario
except ImportError:
    from fleet.io import load_scenario
from fleet import build_models, isupcon, random_tasks
sizes, instances, path = json.loads(sys.argv[1])
layout = load_scenario(path).layout
out = {}
for n in sizes:
    out[n] = [isupcon(build_models(layout, random_tasks(layout, n, 1000 * n + k)))
              .makespan_rounds for k in range(instances)]
print(json.dumps(out))
"""


def _before(tree: str, sizes: list[int], instances: int) -> dict[int, list[int]]:
    """The default mode's rounds per instance in the checkout ``tree``."""
    arg = json.dumps([sizes, instances, str(ROOT / "scenarios" / "case_study.yaml")])
    env = dict(os.environ, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, "-c", _BEFORE, arg], cwd=tree, env=env, check=True,
                         capture_output=True, text=True).stdout
    return {int(n): v for n, v in json.loads(out).items()}


def _med(xs: list[float]) -> float | str:
    return round(statistics.median(xs), 3) if xs else "-"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="5,10,15", help="comma-separated robot counts")
    ap.add_argument("--instances", type=int, default=20)
    ap.add_argument("--time-limit", type=float, default=20.0, help="CP-SAT, per solve (s)")
    ap.add_argument("--before", metavar="TREE", help="another checkout's default mode beside")
    args = ap.parse_args()
    sizes = [int(x) for x in args.sizes.split(",")]
    print(f"machine: {machine()}\n", flush=True)
    before = _before(args.before, sizes, args.instances) if args.before else {}
    if args.before:
        head = subprocess.run(["git", "-C", args.before, "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True).stdout.strip()
        print(f"before: {args.before} (commit {head})\n", flush=True)
    layout = load_scenario(ROOT / "scenarios" / "case_study.yaml").layout
    rows = []
    for n in sizes:
        r: dict[str, list[float]] = {k: [] for k in (
            "default", "longest", "faithful", "paths", "pp", "lb", "before_opt")}
        all_lb, all_before_lb, vs_before, secs, t_opt = [], [], [], [], []
        proven = faithful_found = 0
        for seed in range(args.instances):
            models = build_models(layout, random_tasks(layout, n, 1000 * n + seed))
            t0 = time.perf_counter()
            sup = isupcon(models)
            secs.append(time.perf_counter() - t0)
            assert verify_supervisor(sup, layout=layout).ok
            lb = lower_bound(models)
            all_lb.append(sup.makespan_rounds / lb)
            if before:
                b = before[n][seed]
                all_before_lb.append(b / lb)
                vs_before.append(sup.makespan_rounds / b)
            opt = optimal_makespan(models, time_limit=args.time_limit,
                                   hint=sup.round_events(), horizon=sup.makespan_rounds)
            assert opt.status not in ("optimal", "feasible") or verify_supervisor(
                opt.supervisor(models), layout=layout).ok
            if opt.status != "optimal":
                continue
            proven += 1
            t_opt.append(opt.seconds)
            o = opt.makespan
            assert o is not None
            single = isupcon(models, entry="longest")
            ps = schedule_paths(models, plan_paths(models, sup.plan),
                                time_limit=args.time_limit, hint_steps=sup.round_events())
            pp = prioritized_plan(models)
            for res in (ps, pp):
                if res.makespan is not None:
                    assert verify_supervisor(res.supervisor(models), layout=layout).ok, res.name
            r["default"].append(sup.makespan_rounds / o)
            r["longest"].append(single.makespan_rounds / o)
            r["paths"].append(ps.makespan / o if ps.makespan else math.nan)
            r["pp"].append(pp.makespan / o if pp.makespan else math.nan)
            r["lb"].append(lb / o)
            if before:
                r["before_opt"].append(before[n][seed] / o)
            try:
                f = isupcon(models, mode="faithful", max_states=20_000)
                r["faithful"].append(f.makespan_rounds / o)
                faithful_found += 1
            except (NoSupervisorError, BudgetExceededError):
                pass
        rows.append([
            n, args.instances, proven, _med(t_opt), _med(r["lb"]), _med(r["default"]),
            round(max(r["default"]), 3) if r["default"] else "-", _med(r["before_opt"]),
            _med(all_lb), _med(all_before_lb),
            round(max(vs_before), 3) if vs_before else "-", _med(vs_before),
            _med(r["longest"]), _med(r["paths"]), _med(r["pp"]), _med(r["faithful"]),
            faithful_found, round(statistics.median(secs), 3), round(max(secs), 3),
        ])
        print(f"{n} robots done", file=sys.stderr, flush=True)
    print(markdown_table(
        ["robots", "instances", "optimum proven", "CP-SAT time, median (s)", "LB / opt",
         "default / opt, median", "default / opt, max", "before / opt, median",
         "default / LB, median (all)", "before / LB, median (all)",
         "default / before, max (all)", "default / before, median (all)",
         "one entry rule / opt", "iSupCon paths, best timing / opt", "prioritized planning / opt",
         "faithful / opt", "faithful solved", "default time, median (s)",
         "default time, max (s)"], rows))


if __name__ == "__main__":
    main()
