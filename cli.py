"""fleet: supervisory control and simulation of warehouse robot fleets.

Exit codes: 0 success; 1 a safety or completeness failure (no supervisor exists, verification
failed, a run with a collision, deadlock or order not accounted for); 2 bad input (one-line
message, no traceback); 3 no verdict (a search budget ran out, a search gave up); 130 / 143
interrupted (Ctrl-C / SIGTERM). Each command's help lists its options and defaults; the README
gives each command's exit codes.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from fleet.config.inputs import shorten
from fleet.config.io import SCENARIO_DIR, builtin_scenario, load_scenario
from fleet.config.outputs import check_new_file, check_new_folder, safe_name
from fleet.errors import BudgetExceededError, FleetError, NoSupervisorError, OutputError
from fleet.models.automaton import GridPaths, build_models
from fleet.supervision.clearance import MAX_STATES
from fleet.supervision.isupcon import MODES, RETIME_WORK, SEARCHES, isupcon, lower_bound
from fleet.supervision.yielding import grid_sidings

__all__ = ["main"]


def _one_line(text: str) -> str:
    """``text`` with every character that is not printable (line breaks, control characters
    a bad argument or file name may hold) written as an escape, so a message stays one line."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


class _Defaults(argparse.HelpFormatter):
    """Help that states each option's default (where it has one worth stating)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (any(k in text for k in ("%(default)", "(default", "; default"))
                or action.default is None or action.default is False
                or action.default == argparse.SUPPRESS
                or not action.option_strings):
            return text
        return f"{text} (default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", _Defaults)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # one line, exit 2
        self.exit(2, f"fleet: error: {_one_line(message)} (see 'fleet --help')\n")


def _within(low: float, high: float, cast: type = float) -> Callable[[str], Any]:
    """An argparse type: a finite number (``cast`` int: a whole one) from ``low`` to ``high``.

    Bad values become argparse's one-line usage error (exit 2), before any work starts."""

    def parse(text: str) -> Any:
        kind = "a whole number" if cast is int else "a finite number"
        try:
            value = cast(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(f"expected {kind}, got {shorten(text)}") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f"expected {kind} from {low:g} to {high:g}, got "
                                             f"{shorten(text)}")
        return value

    return parse


_SPEEDS = _within(0.01, 100.0)
"""Robot speed factors: slower ones make runs (and their trajectories) endless."""
def _clip(value: object, n: int = 40) -> str:
    """A command-line text in a message, cut to ``n`` characters, unquoted (``shorten`` quotes
    strings: a --sweep value reads better as given)."""
    text = str(value)
    return text if len(text) <= n else text[:n] + "..."


MAX_RUNS = 100_000
"""Runs per sweep value of one Monte Carlo batch."""
MAX_JOBS = 1024
"""Worker processes of ``fleet montecarlo`` (no more are started than there are runs to do)."""


def _planned_scenario(path: Path, sc: Any = None) -> Any:
    """The scenario at ``path`` (``sc``, if loaded already) for a command that plans its
    batches (supervise, run, baseline); a world-only scenario (no batches) is refused in one
    line, naming the commands that run it."""
    sc = sc if sc is not None else load_scenario(path)
    if not sc.batches and sc.world is None:
        raise FleetError(f"{path}: no batches of tasks and no world section: nothing to run")
    if not sc.batches:
        raise FleetError(f"{path}: no batches of tasks to plan (a stochastic world only); run it "
                         f"with 'fleet run {path}' (one run) or 'fleet montecarlo {path}'")
    return sc


def _table(rows: Sequence[tuple[str, object]]) -> str:
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k.ljust(width)}  {v}" for k, v in rows)


def _scenario_path(args: argparse.Namespace) -> Path:
    """The scenario argument, or the built-in case study when none is given; a bare name that
    is no file here (``large_warehouse``) names a shipped scenario (``fleet scenarios``)."""
    if args.scenario is None:
        return builtin_scenario("case_study")
    if not args.scenario.strip():
        raise FleetError("the scenario path is empty (leave it out for the built-in case study)")
    p = Path(args.scenario)
    if p.name == args.scenario and not p.suffix and not p.exists() and p.name.isidentifier():
        shipped = SCENARIO_DIR / f"{p.name}.yaml"
        if shipped.is_file():
            return shipped
    return p


def _out_arg(value: str | None, option: str) -> str | None:
    """An output path option; an empty one is refused (an unset variable in a script)."""
    if value is not None and not value.strip():
        raise FleetError(f"{option}: the path is empty (leave the option out for the default)")
    return value


def _cmd_supervise(args: argparse.Namespace) -> int:
    path = _scenario_path(args)
    _out_arg(args.export, "--export")
    if args.export and Path(args.export).suffix not in (".gen", ".dot", ".gv"):
        raise FleetError(f"--export {args.export}: unknown format (use a .gen or .dot file)")
    if args.export:
        check_new_file(Path(args.export), "--export")
    if args.search == "pibt" and args.no_back_off:
        raise FleetError("--search pibt lets robots back off: it cannot go with --no-back-off")
    sc = _planned_scenario(path)
    tasks = sc.tasks(args.batches)
    # The events that hold at t = 0 are applied: boxes on the grid then are obstacles (also
    # those fleet run leaves to a robot to find: the supervisor computed here knows the grid
    # as it is), cleared boxes are not; a failure then is refused (fleet run simulates it).
    # Later events are the controller's (fleet run).
    at_start = [(k, ev) for k, ev in enumerate(sc.events) if ev.at <= 0]
    failed = [(k, ev) for k, ev in at_start if ev.kind == "failure"]
    if failed:
        k, ev = failed[0]
        raise FleetError(f"{path}: events[{k}]: robot {ev.target} fails at t = 0; fleet supervise "
                         "plans the fleet as it starts (fleet run simulates failures)")
    blocked = {ev.target for _, ev in at_start if ev.kind == "box"}
    blocked -= {ev.target for _, ev in at_start if ev.kind == "clear"}
    found_later = sorted({ev.target for _, ev in at_start
                          if ev.kind == "box" and ev.detect != "immediate"} & blocked)
    t0 = time.perf_counter()
    paths = GridPaths(sc.layout, blocked)
    models = build_models(sc.layout, tasks, blocked=blocked, paths=paths)
    t_build = time.perf_counter() - t0
    rows: list[tuple[str, object]] = [
        ("scenario", f"{sc.name} ({path})"),
        ("robots", len(models)),
        ("mode", f"default ({args.search})" if args.mode == "default"
         else f"faithful (D {args.d_scope})"),
        ("seed", "none (deterministic in robot order)" if args.seed is None else args.seed),
        ("model building", f"{t_build * 1000:.1f} ms"),
    ]
    if blocked:
        rows.insert(2, ("boxes at t=0", ", ".join(str(c) for c in sorted(blocked)) + (
            f" (known here from the start; fleet run leaves {', '.join(map(str, found_later))} "
            "to a robot to find)" if found_later else "")))
    code = 0
    sup = None
    t1 = time.perf_counter()
    try:
        sup = isupcon(
            models,
            mode=args.mode,
            seed=args.seed,
            max_states=args.max_states,
            time_limit=args.time_limit,
            d_scope=args.d_scope,
            search=args.search,
            retime=args.retime,
            # Robots on the grid may back off to let others pass, as in fleet run.
            # (--monolithic compares with the supervisor of the paper's automata: none back off)
            sidings=None if args.no_back_off or args.monolithic else grid_sidings(
                sc.layout, paths),
        )
        outcome = "supervisor found"
        backed = sum(m is not m0 for m, m0 in zip(sup.models, models, strict=True))
        if backed:
            outcome += f" ({backed} robots back off to let others pass)"
    except NoSupervisorError as exc:
        if getattr(exc, "proven", True):
            outcome, code = f"no supervisor: {exc}", 1
        else:  # Algorithm 1 as printed gave up: that proves nothing
            outcome, code = f"gave up (no verdict): {exc}", 3
    except BudgetExceededError as exc:
        outcome = f"budget exhausted (no verdict): {exc}"
        code = 3
    t_search = time.perf_counter() - t1
    rows.append(("compute time", f"{t_search * 1000:.1f} ms"))
    if sup is not None:
        rows += [
            ("states", sup.num_states),
            ("transitions", sup.num_transitions),
            ("rounds (makespan)", sup.makespan_rounds),
            ("lower bound", lower_bound(models)),
            ("states expanded", sup.stats.expanded),
        ]
        if sup.stats.retimed_from:
            rows.append(("re-timed by CP-SAT", f"from {sup.stats.retimed_from} rounds"))
        elif args.mode == "default":
            rows.append(("re-timing", _no_retime(args, sup, len(models))))
    rows.append(("outcome", outcome))
    if sup is not None and args.verify:
        from fleet.supervision.verify import verify_supervisor

        rep = verify_supervisor(sup, layout=sc.layout, blocked=blocked)
        rows.append(("verified", "yes" if rep.ok else "NO: " + "; ".join(rep.problems[:3])))
        if not rep.ok:
            code = 1
    if args.monolithic:
        from fleet.supervision.monolithic import included_in, monolithic_supervisor

        if len(models) > 5:
            raise FleetError(
                f"--monolithic with {len(models)} robots: the synchronous product is exponential; "
                "use at most 5 robots (e.g. --batches with a small scenario)"
            )
        mono = monolithic_supervisor(models)
        rows += [
            ("monolithic states", mono.states),
            ("monolithic time", f"{mono.seconds * 1000:.1f} ms"),
            ("monolithic plant", f"{mono.plant_states} states"),
        ]
        if sup is not None:
            rows.append(("included in monolithic", "yes" if included_in(sup, mono) else "NO"))
    if sup is not None and args.export:
        try:
            sup.export(args.export)
        except OSError as exc:  # read-only since the check, disk full, ...
            raise OutputError(f"--export {args.export}: cannot write ({exc.strerror})") from exc
        rows.append(("exported", args.export))
    print("fleet supervise")
    print(_table(rows))
    return code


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
                   dt: float = 0.1, series: Any = ()) -> None:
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
                   series=day_series(wr))
    unsafe = t["collisions"] + t["cell_order_violations"] + t["rejected_plans"]
    if unsafe or not wr.accounted():
        return 1
    if t["deadlocks"] and t["gave_up"]:
        print(f"  {t['deadlocks']} robots hold with no plan: a search gave up (no verdict)")
        return 3
    return 1 if t["deadlocks"] else 0


def _cmd_baseline(args: argparse.Namespace) -> int:
    from fleet.physical.dynamics import PointMass
    from fleet.physical.executor import execute
    from fleet.supervision.baselines import (
        optimal_makespan,
        prioritized_plan,
        schedule_paths,
    )
    from fleet.supervision.retime import plan_paths
    from fleet.supervision.verify import verify_supervisor

    path = _scenario_path(args)
    sc = _planned_scenario(path)
    tasks = sc.tasks(args.batches)
    models = build_models(sc.layout, tasks)
    pm = PointMass(sc.dynamics.gain, sc.dynamics.stop_distance)
    lb = lower_bound(models)
    print(f"fleet baseline: {sc.name} ({path}), {len(models)} robots, time limit {args.time_limit:g} s")
    rows: list[tuple[str, str, int | None, str, float | None, str]] = []

    def time_units(sup: object) -> float | None:
        ex = execute(sup, sc.layout, pm, policy="rounds")  # type: ignore[arg-type]
        return ex.end_time

    t0 = time.perf_counter()
    sup = isupcon(models)
    rows.append(("iSupCon default", "found", sup.makespan_rounds,
                 f"{(time.perf_counter() - t0) * 1000:.1f} ms", time_units(sup), ""))
    try:
        t0 = time.perf_counter()
        faithful = isupcon(models, mode="faithful", max_states=args.max_states)
        rows.append(("iSupCon faithful", "found", faithful.makespan_rounds,
                     f"{(time.perf_counter() - t0) * 1000:.1f} ms", time_units(faithful), ""))
    except (NoSupervisorError, BudgetExceededError) as exc:
        # Faithful Algorithm 1 giving up proves nothing (exc.proven false): no verdict.
        status = ("out of budget" if isinstance(exc, BudgetExceededError)
                  else "no supervisor" if getattr(exc, "proven", True) else "gave up")
        rows.append(("iSupCon faithful", status, None, "-", None, ""))
    opt = optimal_makespan(models, time_limit=args.time_limit, hint=sup.round_events(),
                           horizon=sup.makespan_rounds)
    ps = schedule_paths(models, plan_paths(models, sup.plan), time_limit=args.time_limit,
                        hint_steps=sup.round_events())
    pp = prioritized_plan(models)
    for b in (opt, ps, pp):
        extra = ""
        if b.status == "feasible" and b.bound is not None and b.name != "prioritized planning":
            extra = f"bound {b.bound}"
        tu = None
        if b.steps:
            bsup = b.supervisor(models)
            if not verify_supervisor(bsup, layout=sc.layout).ok:
                extra = "PLAN FAILED VERIFICATION"
            tu = time_units(bsup)
        rows.append((b.name, b.status, b.makespan, f"{b.seconds:.2f} s", tu, extra))
    rows.append(("lower bound (longest trip)", "bound", lb, "-", None, ""))
    ref = opt.makespan if opt.status == "optimal" else None
    # The optimum's plan executed under the same policy and dynamics as the others: ratios in
    # time units beside those in rounds (a round-optimal plan need not be the fastest in time).
    ref_time = next((tu for name, _, _, _, tu, _ in rows if name == opt.name), None) if ref else None
    print(f"\n  {'method':28} {'status':13} {'rounds':>6} {'vs LB':>6} {'vs opt':>6} "
          f"{'time units':>10} {'vs opt':>6}  {'compute':>9}")
    for name, status, span, secs, tu, extra in rows:
        vs_lb = f"{span / lb:.2f}" if span and lb else "-"
        vs_opt = f"{span / ref:.2f}" if span and ref else "-"
        tus = f"{tu:.1f}" if tu is not None else "-"
        tu_opt = f"{tu / ref_time:.2f}" if tu is not None and ref_time else "-"
        print(f"  {name:28} {status:13} {span if span is not None else '-':>6} {vs_lb:>6} "
              f"{vs_opt:>6} {tus:>10} {tu_opt:>6}  {secs:>9} {extra}")
    print("  (rounds policy; time units: each plan executed under the scenario's dynamics; "
          "vs opt: against the CP-SAT optimum's plan)")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from analysis.report import write_report

    formats = tuple(f.strip() for f in args.format.split(",") if f.strip())
    files = write_report(args.results, formats, args.time_unit)
    print(f"fleet report: {len(files)} files in {Path(args.results) / 'report'}"
          + (f" and {Path(args.results) / 'tables'}" if any(
              f.parent.name == "tables" for f in files) else ""))
    for f in files:
        if f.suffix in (".md", ".html"):
            print(f"  {f}")
    return 0


def _cmd_schema(args: argparse.Namespace) -> int:
    import json

    from fleet.config.schema import json_schema

    text = json.dumps(json_schema(), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
        return 0
    print(f"fleet schema: {_write_file(args.out, text, '--out')}")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    from analysis.show import numbered_map, write_map_png

    path = _scenario_path(args)
    sc = load_scenario(path)
    tasks = [t for b in sc.batches for t in b.tasks]
    out = None
    if not args.no_png:  # (the PNG's path checked before anything is printed)
        png = args.png if args.png is not None else f"fleet-show-{safe_name(path.stem)}.png"
        if not _out_arg(png, "--png"):
            raise FleetError("--png needs a file name")
        out = Path(png)
        check_new_file(out, "--png")
    print(numbered_map(sc.layout, tasks, sc.name))
    if out is None:
        return 0
    _write_whole(out, lambda p: write_map_png(sc.layout, p, tasks, sc.name), "--png")
    print(f"fleet show: {out}")
    return 0


def _write_file(name: str, text: str, what: str) -> Path:
    """Write ``text`` to the file ``name`` (option ``what``), replaced whole."""
    _out_arg(name, what)
    out = Path(name)
    check_new_file(out, what)
    return _write_whole(out, lambda p: p.write_text(text, encoding="utf-8", newline=""), what)


def _write_whole(out: Path, write: Callable[[Path], object], what: str) -> Path:
    """``write(path)`` to a name beside ``out`` (same suffix), renamed over ``out``: never half
    a file; an error is one line naming ``what``."""
    tmp = out.with_name(f".{out.name}.part{out.suffix}")
    try:
        write(tmp)
        tmp.replace(out)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OutputError(f"{what} {shorten(str(out), 100)}: cannot write ({exc.strerror})") from exc
    return out


def _no_retime(args: argparse.Namespace, sup: Any, robots: int) -> str:
    """Why ``fleet supervise`` did not re-time the plan (``--retime``)."""
    from fleet.supervision.isupcon import RETIME_ROBOTS

    if args.retime == 0:
        return "off (--retime 0)"
    if robots > RETIME_ROBOTS:
        return f"not tried ({robots} robots, more than {RETIME_ROBOTS})"
    if sup.stats.method in ("pibt", "spacetime-yielding"):
        return f"not tried (a plan of {sup.stats.method}, robots backing off)"
    if sup.makespan_rounds <= lower_bound(sup.models, sup.initial):
        return "not needed (the plan meets the lower bound)"
    return "no shorter timing of the paths found (or the time limit came first)"


def _cmd_scenarios(args: argparse.Namespace) -> int:
    import textwrap

    from analysis.tables import markdown_table

    rows = []
    for path in sorted(SCENARIO_DIR.glob("*.yaml")):
        sc = load_scenario(path)
        commands = (["supervise", "run", "baseline"] if sc.batches else
                    ["run"] if sc.world is not None else []) + (
            ["montecarlo"] if sc.world is not None else [])
        fleet_size = sc.world.get("fleet") if sc.world is not None else None
        rows.append([path.stem, sum(len(b.tasks) for b in sc.batches),
                     "" if fleet_size is None else fleet_size, ", ".join(commands),
                     textwrap.shorten(sc.description, 90, placeholder=" ...")])
    print(f"Scenarios shipped in {SCENARIO_DIR} (give a command the path, or the name alone):\n")
    print(markdown_table(["scenario", "robots (tasks)", "world fleet", "commands", "description"],
                         rows))
    return 0


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fleet", description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    import fleet

    p.add_argument("--version", action="version", version=f"fleet {fleet.__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    s = sub.add_parser("supervise", help="compute (and verify) a supervisor for a scenario")
    s.add_argument("scenario", nargs="?", help="scenario YAML (default: the built-in case study)")
    s.add_argument("--mode", choices=MODES, default="default",
                   help="iSupCon mode: the default mode or faithful Algorithm 1")
    s.add_argument("--d-scope", choices=("global", "local"), default="global",
                   help="faithful mode: D as one variable (as printed) or per activation")
    s.add_argument("--search", choices=SEARCHES, default="auto",
                   help="default mode: space-time planning, the clearance search, PIBT, or auto "
                        "(space-time, PIBT first when most robots start on the grid; with <= 100 "
                        "robots the better of space-time and clearance)")
    s.add_argument("--retime", type=_within(0.0, 3600.0), default=RETIME_WORK, metavar="WORK",
                   help="default mode, <= 25 robots: CP-SAT's deterministic time for re-timing "
                        f"the plan's paths (0: off; default {RETIME_WORK})")
    s.add_argument("--no-back-off", action="store_true",
                   help="robots keep to their automata (never back off to let others pass): "
                        "'no supervisor' is then a proof for these automata")
    s.add_argument("--seed", type=int, default=None, help="tie-breaking seed")
    s.add_argument("--batches", type=_within(1, 10**9, int), default=None,
                   help="use only the first N batches")
    s.add_argument("--max-states", type=int, default=MAX_STATES, help="search budget (states)")
    s.add_argument("--time-limit", type=float, default=None, help="search budget (seconds)")
    s.add_argument("--verify", action="store_true", help="check with the independent verifier")
    s.add_argument("--export", metavar="FILE", help="write the supervisor (.gen or .dot)")
    s.add_argument("--monolithic", action="store_true",
                   help="also compute the libFAUDES monolithic supervisor (<= 5 robots)")
    s.set_defaults(func=_cmd_supervise)
    r = sub.add_parser("run", help="run a scenario end to end (default: the paper's case study)")
    r.add_argument("scenario", nargs="?", help="scenario YAML (default: the built-in case study)")
    r.add_argument("--policy", choices=("rounds", "dependency"), default=None,
                   help="execution policy (default rounds; a world-only scenario: its world's)")
    r.add_argument("--mode", choices=MODES, default=None,
                   help="iSupCon mode (default 'default'; a world-only scenario: its world's)")
    r.add_argument("--seed", type=int, default=0, help="seed of speed factors and delays")
    r.add_argument("--speed-min", type=_SPEEDS, default=None, help="robot speed factors from ...")
    r.add_argument("--speed-max", type=_SPEEDS, default=None, help="... to (uniform per robot)")
    r.add_argument("--delay", type=_within(0.0, 100.0), default=0.0,
                   help="mean random delay before each move (0 to 100 time units)")
    r.add_argument("--out", help="output folder (new; default fleet-run-NAME-TIMESTAMP)")
    r.add_argument("--no-animation", action="store_true", help="skip the GIF")
    r.set_defaults(func=_cmd_run)
    b = sub.add_parser("baseline", help="iSupCon's makespan against OR-Tools and other baselines")
    b.add_argument("scenario", nargs="?", help="scenario YAML (default: the built-in case study)")
    b.add_argument("--batches", type=_within(1, 10**9, int), default=1,
                   help="use the first N batches (default 1)")
    b.add_argument("--time-limit", type=_within(0.001, 86_400.0), default=10.0,
                   help="CP-SAT time limit (seconds)")
    b.add_argument("--max-states", type=int, default=200_000, help="faithful mode's budget")
    b.set_defaults(func=_cmd_baseline)
    rp = sub.add_parser("report", help="the planner's report of a `fleet run` output folder")
    rp.add_argument("results", help="output folder of fleet run")
    rp.add_argument("--format", default="md", help="md, html or md,html")
    rp.add_argument("--time-unit", type=_within(1e-6, 86_400.0), default=None,
                    help="seconds per time unit (default: a batch's own world.time_unit_seconds, "
                         "else 1)")
    rp.set_defaults(func=_cmd_report)
    from cli_batch import add_commands as add_batch_commands

    add_batch_commands(sub, _within)
    sh = sub.add_parser("show", help="print a scenario's numbered map (cells, shelves, starts, "
                        "goals, items) and write it as a PNG")
    sh.add_argument("scenario", nargs="?", help="scenario YAML (default: the built-in case study)")
    sh.add_argument("--png", metavar="FILE",
                    help="the PNG to write (default fleet-show-NAME.png here; replaced if present)")
    sh.add_argument("--no-png", action="store_true", help="print the map only")
    sh.set_defaults(func=_cmd_show)
    sc_ = sub.add_parser("scenarios", help="list the shipped scenarios and the commands they suit")
    sc_.set_defaults(func=_cmd_scenarios)
    sch = sub.add_parser("schema", help="print the JSON Schema of scenario files (for editors)")
    sch.add_argument("--out", metavar="FILE", help="write it to FILE instead (replaced if present)")
    sch.set_defaults(func=_cmd_schema)
    from cli_service import add_commands

    add_commands(sub, _within)
    return p


class _Tolerant:
    """Standard output that keeps the command running when its reader goes away (``fleet run
    ... | head``): once a write fails with a broken pipe, further output is dropped, so the run
    still finishes and writes its files."""

    def __init__(self, stream: Any) -> None:
        self._stream, self._broken = stream, False

    def write(self, text: str) -> int:
        if not self._broken:
            try:
                return int(self._stream.write(text))
            except BrokenPipeError:
                self._broken = True
        return len(text)

    def flush(self) -> None:
        if not self._broken:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._broken = True

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fleet`` console script."""
    saved = sys.stdout
    if not isinstance(saved, _Tolerant):
        sys.stdout = _Tolerant(saved)
    try:
        return _main(argv)
    finally:
        if sys.stdout is not saved and isinstance(sys.stdout, _Tolerant):
            broken = sys.stdout._broken
            sys.stdout = saved
            if broken:  # the reader is gone: nothing more to flush at exit
                with contextlib.suppress(OSError):
                    saved.close()


def _main(argv: Sequence[str] | None) -> int:
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error (one line, 2) or --help (0): returned like any code
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    if not getattr(args, "func", None):
        parser.print_help()
        print("fleet: error: give a command: supervise, run, baseline, report or montecarlo",
              file=sys.stderr)
        return 2
    main_thread = threading.current_thread() is threading.main_thread()
    before = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        with long_run_gc():
            return int(args.func(args))
    except FleetError as exc:
        print(f"fleet: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fleet: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print("fleet: terminated", file=sys.stderr)
        return 143
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, before)


LONG_RUN_GC = (500_000, 20, 100)
"""Garbage-collector thresholds while a command runs (Python's are 700, 10, 10). 500,000 young
objects per collection rather than 50,000: 1,000-robot worlds ran a few per cent faster at the
same peak memory, side by side (``benchmarks/bench_scale.py --gc-young`` compares)."""


@contextlib.contextmanager
def long_run_gc(thresholds: tuple[int, int, int] | None = None) -> Any:
    """Collect garbage less often while a command runs (``thresholds``, default
    :data:`LONG_RUN_GC`), then restore the thresholds.

    A simulation keeps its records (every move, the log) and each robot's automaton alive for
    the whole run, and allocates short-lived tuples by the million; with Python's thresholds
    the collector walked the long-lived objects again and again (about a fifth of a
    1,000-robot run, BENCHMARKS.md). Young cycles are still collected, less often.
    """
    saved = gc.get_threshold()
    gc.set_threshold(*(thresholds or LONG_RUN_GC))
    try:
        yield
    finally:
        gc.set_threshold(*saved)


class _Terminated(Exception):
    """SIGTERM, raised in the main thread so that work in progress is dropped cleanly."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise _Terminated


if __name__ == "__main__":
    sys.exit(main())
