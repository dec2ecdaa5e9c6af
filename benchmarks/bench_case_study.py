"""iSupCon on the case-study layout: the case study itself, random instances, faithful vs default.

    python benchmarks/bench_case_study.py [--seeds 200]
"""

from __future__ import annotations

import argparse
import statistics

from _common import ROOT, machine, timed

from analysis.tables import markdown_table, percentile
from fleet.config.io import load_scenario
from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.models import build_models
from fleet.models.tasks import random_tasks
from fleet.supervision.isupcon import isupcon, lower_bound
from fleet.supervision.verify import verify_supervisor


def run(models, **kw):
    try:
        sup, dt = timed(lambda: isupcon(models, **kw))
        return "solved", sup, dt
    except NoSupervisorError as exc:
        return ("infeasible" if getattr(exc, "proven", True) else "gave up"), None, 0.0
    except BudgetExceededError:
        return "budget", None, 0.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--faithful-seeds", type=int, default=50)
    ap.add_argument("--faithful-budget", type=int, default=20_000)
    args = ap.parse_args()
    print(f"machine: {machine()}\n")

    sc = load_scenario(ROOT / "scenarios" / "case_study.yaml")
    models = build_models(sc.layout, sc.tasks())
    times = []
    for _ in range(20):
        sup, dt = timed(lambda: isupcon(models))
        times.append(dt)
    rep = verify_supervisor(sup, layout=sc.layout)
    print("## Case study (30 robots from the waiting area, default mode)\n")
    print(markdown_table(
        ["robots", "states", "rounds", "lower bound", "compute (median of 20)", "verified"],
        [[30, sup.num_states, sup.makespan_rounds, lower_bound(models),
          f"{statistics.median(times) * 1000:.2f} ms", rep.ok]],
    ))

    print(f"\n## Random tasks on the case-study layout ({args.seeds} seeds each, default mode)\n")
    rows = []
    layout = sc.layout
    for n in (10, 20, 30, 50):
        verdicts: dict[str, int] = {}
        ts, ratios, per_event = [], [], []
        for seed in range(args.seeds):
            ms = build_models(layout, random_tasks(layout, n, seed))
            v, s, dt = run(ms, seed=seed)
            verdicts[v] = verdicts.get(v, 0) + 1
            if s is not None:
                ts.append(dt)
                ratios.append(s.makespan_rounds / lower_bound(ms))
                per_event.append(s.stats.expanded / len(s.plan))
                if seed % 20 == 0:
                    assert verify_supervisor(s, layout=layout).ok
        rows.append([
            n, verdicts.get("solved", 0), verdicts.get("infeasible", 0), verdicts.get("budget", 0),
            f"{percentile(ts, 50) * 1000:.2f}", f"{percentile(ts, 99) * 1000:.2f}",
            f"{statistics.median(ratios):.2f}", f"{max(ratios):.2f}",
            f"{statistics.mean(per_event):.2f}",
        ])
    print(markdown_table(
        ["robots", "solved", "infeasible", "out of budget", "p50 ms", "p99 ms",
         "rounds/LB median", "rounds/LB max", "expanded per plan event"], rows))

    print(f"\n## Faithful Algorithm 1 beside the default mode ({args.faithful_seeds} seeds, "
          f"faithful budget {args.faithful_budget} states)\n")
    rows = []
    for n in (3, 5, 10, 30):
        for label, kw in (("default", {}),
                          ("faithful, D global (as printed)", {"mode": "faithful", "d_scope": "global"}),
                          ("faithful, D per activation", {"mode": "faithful", "d_scope": "local"})):
            verdicts = {}
            ts, ratios = [], []
            for seed in range(args.faithful_seeds):
                ms = build_models(layout, random_tasks(layout, n, seed))
                kw2 = dict(kw, max_states=args.faithful_budget) if "mode" in kw else {}
                (v, s, _), dt = timed(lambda ms=ms, kw2=kw2: run(ms, **kw2))
                verdicts[v] = verdicts.get(v, 0) + 1
                ts.append(dt)
                if s is not None:
                    ratios.append(s.makespan_rounds / lower_bound(ms))
            rows.append([
                n, label, verdicts.get("solved", 0), verdicts.get("gave up", 0),
                verdicts.get("budget", 0), f"{statistics.mean(ts) * 1000:.1f}",
                f"{statistics.median(ratios):.2f}" if ratios else "-",
            ])
    print(markdown_table(
        ["robots", "mode", "solved", "gave up", "out of budget", "mean ms", "rounds/LB median"],
        rows))


if __name__ == "__main__":
    main()
