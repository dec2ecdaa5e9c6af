"""The paper's claims (Section 4) beside what the project measures for each, in one table.

Claims: each of the four computations of the case study takes under 1 s; the behaviour is
collision- and deadlock-free; time-efficient (as many robots per round as possible); the box on
54 is detected by a robot heading to 44 and only the models containing 54 are recomputed; and
for 30 robots the monolithic (synchronous product) supervisor cannot feasibly be computed.

    python benchmarks/bench_paper.py [--seeds 20] [--mono-max 4] [--mono-timeout 120]

The monolithic supervisor is computed by libFAUDES for 1..``--mono-max`` robots (each in its
own process, as in bench_monolithic.py); its plant product size for 30 robots is extrapolated
from the measured growth and labelled as such.
"""

from __future__ import annotations

import argparse
import math
import statistics

from _common import ROOT, machine, timed
from bench_monolithic import spawn

from analysis.tables import markdown_table
from fleet.config.io import load_scenario
from fleet.models import build_models
from fleet.operations.run import run_scenario
from fleet.physical.dynamics import PointMass
from fleet.physical.executor import schedule
from fleet.supervision.isupcon import isupcon, lower_bound
from fleet.supervision.supervisor import Supervisor


def _one_at_a_time(models: list) -> Supervisor:
    """The plan in which the robots go one after another, each along a shortest path of its
    automaton, one event per round (the paper's point of comparison)."""
    plan = []
    for m in models:
        q = m.initial
        while q != m.marked:
            e, q = min(m.succ[q], key=lambda et: (m.remaining[et[1]], et[0]))
            plan.append(e)
    return Supervisor.from_plan(models, [m.initial for m in models], plan, [1] * len(plan))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20, help="runs with speed factors and delays")
    ap.add_argument("--mono-max", type=int, default=4)
    ap.add_argument("--mono-timeout", type=float, default=120.0)
    args = ap.parse_args()
    print(f"machine: {machine()}\n", flush=True)
    sc = load_scenario(ROOT / "scenarios" / "case_study.yaml")
    rows: list[list[object]] = []

    # 1. The four computations, default and faithful mode.
    res = run_scenario(sc)
    s = res.summary()
    for mode, r in (("default", res), ("faithful", run_scenario(sc, mode="faithful", check=False))):
        secs = [rc.seconds for rc in r.recomputations]
        outs = sorted({rc.outcome.split(":")[0] for rc in r.recomputations})
        rows.append([
            "each of the 4 computations < 1 s", f"{mode} mode: {len(secs)} computations",
            f"max {max(secs) * 1000:.1f} ms", "; ".join(outs),
        ])

    # 2. Safety of the run (nominal), and over seeds with speed factors and delays.
    rows.append(["collision- and deadlock-free", "nominal run (rounds policy)",
                 f"{s['collisions']} collisions, {s['deadlocks']} deadlocks, "
                 f"{s['deliveries']} of {s['orders']} delivered",
                 f"smallest separation {s['min_separation']:.3f} cells"])
    seps, cols, dls = [], 0, 0
    for seed in range(args.seeds):
        r = run_scenario(sc, seed=seed, speed_range=(0.5, 1.5), delay_mean=0.5).summary()
        cols += int(r["collisions"] or 0)
        dls += int(r["deadlocks"])
        seps.append(float(r["min_separation"]))
    rows.append(["collision- and deadlock-free",
                 f"{args.seeds} seeds, speed factors 0.5-1.5, delays of mean 0.5",
                 f"{cols} collisions, {dls} deadlocks", f"smallest separation {min(seps):.3f} cells"])

    # 3. Time efficiency: all 30 robots from the waiting area at once.
    tasks = [t for b in sc.batches for t in b.tasks]
    models = build_models(sc.layout, tasks)
    sup, dt = timed(lambda: isupcon(models))
    serial = sum(m.trip_length() for m in models)
    # Both plans executed under the scenario's dynamics and the rounds policy, from t = 0.
    pm = PointMass(sc.dynamics.gain, sc.dynamics.stop_distance)
    t_ours, t_serial = (max(mv.report for mv in schedule(p, sc.layout, pm))
                        for p in (sup, _one_at_a_time(models)))
    rows.append(["time-efficient (many robots per round)",
                 "30 robots dispatched at once (offline)",
                 f"{sup.makespan_rounds} rounds against {serial} one robot at a time "
                 f"({serial / sup.makespan_rounds:.1f} x fewer); {t_ours:.1f} against "
                 f"{t_serial:.1f} time units ({t_serial / t_ours:.1f} x less)",
                 f"lower bound {lower_bound(models)} rounds; computed in {dt * 1000:.1f} ms; "
                 "time units: each plan executed (rounds policy, the scenario's dynamics)"])
    rows.append(["time-efficient (many robots per round)", "the run, in time units",
                 f"makespan {s['makespan']:.1f} time units", "rounds policy, F = I"])

    # 4. The box on 54: who found it, which robots were recomputed.
    box = next((b for b in res.boxes if b.get("detected") is not None), None)
    rc = next(r for r in res.recomputations if r.cause.startswith("box"))
    rows.append(["box on 54 found by the robot heading to 44",
                 f"detected at t = {box['detected']:.1f}" if box else "not detected",
                 f"by robot {box['by']} in cell {box['at_cell']}" if box else "-",
                 f"{len(rc.affected)} robots could still enter 54 (the record's affected "
                 f"robots): {', '.join(map(str, rc.affected))}; every automaton containing "
                 "54 was rebuilt"])

    # 5. The monolithic supervisor's growth.
    plant: dict[int, float] = {}
    for n in range(1, args.mono_max + 1):
        m = spawn("monolithic", n, 0, args.mono_timeout, 8.0)
        if "error" in m:
            rows.append(["monolithic supervisor infeasible at 30 robots", f"{n} robots (libFAUDES)",
                         m["error"], "measured"])
            break
        plant[n] = m["plant"]
        rows.append(["monolithic supervisor infeasible at 30 robots", f"{n} robots (libFAUDES)",
                     f"{m['plant']:,} plant product states, {m['seconds']:.2f} s",
                     f"{m['rss_mb']:.0f} MB peak; measured"])
    if len(plant) >= 2:
        ns = sorted(plant)
        growth = statistics.geometric_mean(plant[b] / plant[a] for a, b in zip(ns, ns[1:], strict=False))
        at30 = math.log10(plant[ns[-1]]) + (30 - ns[-1]) * math.log10(growth)
        rows.append(["monolithic supervisor infeasible at 30 robots", "30 robots",
                     f"about 10^{at30:.0f} plant product states",
                     f"extrapolated, not measured: x{growth:.0f} per robot "
                     f"(geometric mean of the measured steps)"])
    print(markdown_table(["paper's claim", "instance", "measured", "notes"], rows))


if __name__ == "__main__":
    main()
