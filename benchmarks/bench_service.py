"""The scheduling service under load: 200 robot clients and 2,000 orders/h on the large map.

    python benchmarks/bench_service.py [--horizon 600] [--time-scale 2] [--sync full,normal]

For each journal durability, a ``fleet serve large_warehouse`` process on a free loopback port
and, in this process, 200 robot clients with the world's orders, boxes and breakdowns
(``fleet robots``' code) running until every order is finished. Reported: the service's
command latency (a robot's report arriving to its next command, when the report enables one at
once), the recomputation times and those of the cycles that recomputed (the search with the
verifier and the plan's walk: what a report arriving meanwhile waits for), the clients' report
round trip (journaled before the answer),
the orders sent against those the journal accounts for (delivered, impossible, unfinished),
and the processor time of the service and of the clients per second of the run (in cores: both
share the machine, so their sum near its core count means the run measures a saturated machine).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import httpx
from _common import ROOT, machine

from analysis.tables import markdown_table, percentile
from fleet.config.io import load_scenario
from fleet.operations.world import world_from_dict
from fleet.physical.dynamics import PointMass
from fleet.service.clients import run_clients
from fleet.service.feed import world_feed
from fleet.service.local import LOCAL_TOKEN as TOKEN
from fleet.service.local import journal_trajectories, start, stop


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--horizon", type=float, default=600.0, help="orders up to (time units)")
    ap.add_argument("--time-scale", type=float, default=2.0)
    ap.add_argument("--robots", type=int, default=200)
    ap.add_argument("--sync", default="full,normal")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"machine: {machine()}\n")
    sc = load_scenario(ROOT / "scenarios" / "large_warehouse.yaml")
    cfg = dataclasses.replace(world_from_dict(dict(sc.world or {})), fleet=args.robots)
    feed = world_feed(sc, cfg, args.seed, args.horizon)
    orders = sum(1 for f in feed if f.kind == "order")
    pm = PointMass(sc.dynamics.gain, sc.dynamics.stop_distance)
    rows = []
    for sync in args.sync.split(","):
        with tempfile.TemporaryDirectory() as tmp:
            journal = Path(tmp) / "bench.journal"
            before = os.times()
            srv = start(journal, "large_warehouse", "--fleet", str(args.robots), "--sync", sync,
                        scale=args.time_scale)
            try:
                t0, c0 = time.perf_counter(), time.process_time()
                st = run_clients(srv.url, TOKEN, args.robots, feed, seed=args.seed,
                                 failure_rate=cfg.failure_rate,
                                 time_unit_seconds=cfg.time_unit_seconds)
                wall = time.perf_counter() - t0
                clients_cpu = time.process_time() - c0
                state = httpx.get(f"{srv.url}/api/state", trust_env=False, timeout=30).json()
            finally:
                stop(srv)
            after = os.times()  # (the service is a child waited for: its processor time)
            service_cpu = (after.children_user - before.children_user
                           + after.children_system - before.children_system)
            got, traj = journal_trajectories(journal, pm, sc.layout.delivery, sc.layout.cols)
        kept = [d for k, d in got.parts.items() if k.startswith("order:")]
        o = state["orders"]
        lat, rec, com = state["command_latency_ms"], state["recompute_ms"], state["commit_ms"]
        cyc = state["recomputing_cycle_ms"]
        rt = sorted(st.report_ms)
        accounted = o["delivered"] + o["impossible"]
        rows.append([
            sync, args.time_scale, round(wall, 1), round(state["time"], 0), st.orders_sent,
            len(kept) + o["queued"] + o["held"], o["delivered"], o["impossible"],
            st.orders_sent - accounted, st.moves, st.failures,
            round(lat["p50"], 1), round(lat["p99"], 1), round(lat["plain_p50"], 1),
            round(lat["plain_p99"], 1),
            round(percentile(rt, 50), 1), round(percentile(rt, 99), 1),
            rec["n"], round(rec["p50"], 1), round(rec["p99"], 1), round(rec["max"], 1),
            round(cyc["p50"], 1), round(cyc["p99"], 1),
            round(com["p50"], 1), round(com["p99"], 1), round(com["max"], 1),
            traj.collisions, st.refusals, round(service_cpu / wall, 2),
            round(clients_cpu / wall, 2),
        ])
    print(f"## {args.robots} robot clients, {orders} orders ({cfg.arrival_rate:g}/h for "
          f"{args.horizon:g} s), boxes and breakdowns of the world, on loopback\n")
    print(markdown_table(
        ["journal sync", "time scale", "wall (s)", "service time (s)", "orders sent",
         "orders journaled", "delivered", "impossible", "lost or unfinished", "moves",
         "breakdowns", "command latency p50 (ms)", "command latency p99 (ms)",
         "same, reports that waited for no recomputation: p50 (ms)", "p99 (ms)",
         "report round trip p50 (ms)", "report round trip p99 (ms)", "recomputations",
         "recompute p50 (ms)", "recompute p99 (ms)", "recompute max (ms)",
         "recomputing cycle p50 (ms)", "recomputing cycle p99 (ms)",
         "journal commit p50 (ms)", "journal commit p99 (ms)", "journal commit max (ms)",
         "collisions (reported moves)", "4xx answers", "service CPU (cores)",
         "clients CPU (cores)"], rows))


if __name__ == "__main__":
    main()
