"""``fleet run``: a scenario end to end (the paper's case study by default), or a world-only
scenario's seeded day, with its output folder.

The command's arguments are added to the main parser by :func:`add_commands` (:mod:`cli`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from cli import _SPEEDS, _out_arg, _planned_scenario, _scenario_path, _table, long_run_gc
from fleet.config.io import load_scenario
from fleet.config.outputs import check_new_folder, safe_name
from fleet.errors import FleetError, OutputError
from fleet.supervision.isupcon import MODES

__all__ = ["add_commands"]


def add_commands(sub: Any, within: Any) -> None:
    """Add ``run`` to the subcommands ``sub`` (``within``: the numeric argument type of
    :mod:`cli`)."""
    r = sub.add_parser("run", help="run a scenario end to end (default: the paper's case study)")
    r.add_argument("scenario", nargs="?", help="scenario YAML (default: the built-in case study)")
    r.add_argument("--policy", choices=("rounds", "dependency"), default=None,
                   help="execution policy (default rounds; a world-only scenario: its world's)")
    r.add_argument("--mode", choices=MODES, default=None,
                   help="iSupCon mode (default 'default'; a world-only scenario: its world's)")
    r.add_argument("--seed", type=int, default=0, help="seed of speed factors and delays")
    r.add_argument("--speed-min", type=_SPEEDS, default=None, help="robot speed factors from ...")
    r.add_argument("--speed-max", type=_SPEEDS, default=None, help="... to (uniform per robot)")
    r.add_argument("--delay", type=within(0.0, 100.0), default=0.0,
                   help="mean random delay before each move (0 to 100 time units)")
    r.add_argument("--out", help="output folder (new; default fleet-run-NAME-TIMESTAMP)")
    r.add_argument("--no-animation", action="store_true", help="skip the GIF")
    r.set_defaults(func=_cmd_run)


def _cmd_run(args: argparse.Namespace) -> int:
    from fleet.operations.run import run_scenario

    path = _scenario_path(args)
    sc = load_scenario(path)
    if not sc.batches and sc.world is not None:
        return _run_world(args, path, sc)
    sc = _planned_scenario(path, sc)
    if args.speed_min is not None or args.speed_max is not None:
        lo = args.speed_min if args.speed_min is not None else 1.0
        hi = args.speed_max if args.speed_max is not None else 1.0
        if not 0 < lo <= hi:
            raise FleetError(f"--speed-min {lo} / --speed-max {hi}: need 0 < min <= max")
        speed: tuple[float, float] | None = (lo, hi)
    else:
        speed = None
    out = _run_folder(args, sc)
    print(f"fleet run: {sc.name} ({path}), policy {args.policy or 'rounds'}, mode "
          f"{args.mode or 'default'}, seed {args.seed}")
    t0 = time.perf_counter()
    res = run_scenario(
        sc, policy=args.policy or "rounds", mode=args.mode or "default", seed=args.seed,
        speed_range=speed,
        delay_mean=args.delay, progress=lambda msg: print(f"  {msg}", flush=True),
    )
    print("\ncomputations")
    print(f"  {'time':>8}  {'robots':>6}  {'states':>6}  {'rounds':>6}  {'compute':>9}  cause / outcome")
    for r in res.recomputations:
        print(f"  {r.time:8.2f}  {r.robots:6d}  {r.states:6d}  {r.rounds:6d}  "
              f"{r.seconds * 1000:7.2f} ms  {r.cause}" + ("" if r.outcome == "ok" else f" [{r.outcome[:90]}]"))
    s = res.summary()
    print("\ntotals")
    print(_table([
        ("makespan", f"{res.makespan:.2f} time units"),
        ("deliveries", f"{s['deliveries']} of {s['orders']} orders"),
        ("impossible tasks", s["impossible"]),
        ("smallest separation", f"{s['min_separation']:.3f} cells"),
        *_safety_rows(s, t0),
    ]))
    _write_outputs(args, res, sc, out, path)
    tr = res.trajectory
    unsafe = len(res.rejected_plans) + (
        tr.collisions + tr.cell_order_violations if tr is not None else 0
    )
    if unsafe:
        return 1
    if res.deadlocks and s["gave_up"]:
        print(f"  {res.deadlocks} robots hold with no plan: a search gave up (no verdict)")
        return 3
    return 1 if res.deadlocks else 0


def _run_folder(args: argparse.Namespace, sc: Any) -> Path:
    """``--out``, or a new folder named after the scenario; checked before any work."""
    out = Path(args.out) if _out_arg(args.out, "--out") else Path(
        f"fleet-run-{safe_name(sc.name)}-{time.strftime('%Y%m%d-%H%M%S')}")
    check_new_folder(out)
    return out


def _safety_rows(s: dict[str, Any], t0: float) -> list[tuple[str, Any]]:
    """The safety record of a run's totals (``fleet run`` of batches and of a world), and the
    time since ``t0``."""
    return [("collisions", s["collisions"]),
            ("cell-order violations", s["cell_order_violations"]),
            ("deadlocks", s["deadlocks"]),
            ("rejected plans", s["rejected_plans"]),
            ("searches that gave up", s["gave_up"]),
            ("simulated in", f"{time.perf_counter() - t0:.2f} s")]


def _write_outputs(args: argparse.Namespace, res: Any, sc: Any, out: Path, path: Path,
                   dt: float = 0.1, series: Any = (), world: Any = None,
                   totals: Any = None) -> None:
    """The run folder (``world``: a world's :class:`~fleet.operations.world.WorldResult`,
    with its ``totals`` already computed)."""
    from analysis.run_outputs import ANIMATION_MAX_CELLS, write_run_outputs
    from fleet.physical.dynamics import PointMass

    animation = not args.no_animation
    if animation and sc.layout.size > ANIMATION_MAX_CELLS:
        print(f"\nno animation: the map has {sc.layout.size:,} cells (a GIF is drawn up to "
              f"{ANIMATION_MAX_CELLS:,}); layout.png shows the paths")
        animation = False
    print(f"\nwriting {out}/ ...", flush=True)
    try:  # written into a temporary folder, renamed at the end: nothing half-written is left
        files = write_run_outputs(
            res, sc.layout, PointMass(sc.dynamics.gain, sc.dynamics.stop_distance), out,
            animation=animation, scenario_path=path, dt=dt, series=series,
            world=None if world is None else world.record(totals),
            arrivals=None if world is None else world.arrivals,
        )
    except OSError as exc:
        raise OutputError(f"--out {out}: cannot write the outputs ({exc.strerror})") from exc
    print("  " + ", ".join(f.name for f in files))


def _run_world(args: argparse.Namespace, path: Path, sc: Any) -> int:
    """``fleet run`` of a world-only scenario: one seeded replication of its world, with the
    outputs of any run (``fleet montecarlo`` runs many)."""
    import dataclasses

    from fleet.operations.world import simulate, world_from_dict

    if args.speed_min is not None or args.speed_max is not None or args.delay:
        raise FleetError("--speed-min, --speed-max and --delay apply to a scenario's batches of "
                         f"tasks; {path} is a stochastic world only")
    cfg = world_from_dict(dict(sc.world), str(path))
    cfg = dataclasses.replace(cfg, policy=args.policy or cfg.policy, mode=args.mode or cfg.mode)
    out = _run_folder(args, sc)
    print(f"fleet run: {sc.name} ({path}), one run of its world: {cfg.fleet} robots, "
          f"{cfg.horizon:g} time units, policy {cfg.policy}, mode {cfg.mode}, seed {args.seed}")
    t0 = time.perf_counter()
    with long_run_gc():
        wr = simulate(sc, cfg, seed=args.seed, progress=lambda t: print(
            f"  t = {t:,.0f} of {cfg.horizon:,.0f} ({time.perf_counter() - t0:.0f} s)", flush=True))
    t = wr.totals()

    def num(x: float | None) -> str:
        return "-" if x is None else f"{x:.1f}"

    print("\ntotals")
    print(_table([
        ("orders arrived", t["generated"]),
        ("delivered", t["delivered"]),
        ("unfinished (with reasons)", t["unfinished"]),
        ("all orders accounted for", wr.accounted()),
        ("throughput", f"{num(t['throughput_per_hour'])} orders/h"),
        ("latency p50 / p95", f"{num(t['latency_p50'])} / {num(t['latency_p95'])} time units"),
        ("boxes, failures", f"{t['boxes']}, {t['failures']}"),
        ("recomputations", f"{t['recomputations']} (slowest "
                           f"{t['max_recompute_seconds'] * 1000:.1f} ms)"),
        *_safety_rows(t, t0),
    ]))
    # (a day of a large fleet: samples every 0.1 time units would not fit in memory)
    from fleet.operations.timeseries import day_series

    _write_outputs(args, wr.run, sc, out, path, dt=max(0.1, cfg.horizon / 4000),
                   series=day_series(wr), world=wr, totals=t)
    unsafe = t["collisions"] + t["cell_order_violations"] + t["rejected_plans"]
    if unsafe or not wr.accounted():
        return 1
    if t["deadlocks"] and t["gave_up"]:
        print(f"  {t['deadlocks']} robots hold with no plan: a search gave up (no verdict)")
        return 3
    return 1 if t["deadlocks"] else 0
