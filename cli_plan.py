"""``fleet supervise`` and ``fleet baseline``: a scenario's supervisor (computed, verified,
exported) and its makespan against OR-Tools and other baselines.

The commands' arguments are added to the main parser by :func:`add_commands` (:mod:`cli`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from cli import _out_arg, _planned_scenario, _scenario_path, _table
from fleet.config.outputs import check_new_file
from fleet.errors import BudgetExceededError, FleetError, NoSupervisorError, OutputError
from fleet.models.automaton import GridPaths
from fleet.models.batch import build_models
from fleet.supervision.budget import MAX_STATES
from fleet.supervision.isupcon import MODES, RETIME_WORK, SEARCHES, isupcon, lower_bound
from fleet.supervision.yielding import grid_sidings

__all__ = ["add_commands"]


def add_commands(sub: Any, within: Any) -> None:
    """Add ``supervise`` and ``baseline`` to the subcommands ``sub`` (``within``: the numeric
    argument type of :mod:`cli`)."""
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
    s.add_argument("--retime", type=within(0.0, 3600.0), default=RETIME_WORK, metavar="WORK",
                   help="default mode, <= 25 robots: CP-SAT's deterministic time for re-timing "
                        f"the plan's paths (0: off; default {RETIME_WORK})")
    s.add_argument("--no-back-off", action="store_true",
                   help="robots keep to their automata (never back off to let others pass): "
                        "'no supervisor' is then a proof for these automata")
    s.add_argument("--seed", type=int, default=None, help="tie-breaking seed")
    s.add_argument("--batches", type=within(1, 10**9, int), default=None,
                   help="use only the first N batches")
    s.add_argument("--max-states", type=within(0, 10**12, int), default=MAX_STATES,
                   help="search budget (states)")
    s.add_argument("--time-limit", type=within(0.0, 1e9), default=None,
                   help="search budget (seconds)")
    s.add_argument("--verify", action="store_true", help="check with the independent verifier")
    s.add_argument("--export", metavar="FILE", help="write the supervisor (.gen or .dot)")
    s.add_argument("--monolithic", action="store_true",
                   help="also compute the libFAUDES monolithic supervisor (<= 5 robots)")
    s.set_defaults(func=_cmd_supervise)
    b = sub.add_parser("baseline", help="iSupCon's makespan against OR-Tools and other baselines")
    b.add_argument("scenario", nargs="?", help="scenario YAML (default: the built-in case study)")
    b.add_argument("--batches", type=within(1, 10**9, int), default=1,
                   help="use the first N batches (default 1)")
    b.add_argument("--time-limit", type=within(0.001, 86_400.0), default=10.0,
                   help="CP-SAT time limit (seconds)")
    b.add_argument("--max-states", type=within(0, 10**12, int), default=200_000,
                   help="faithful mode's budget (states)")
    b.set_defaults(func=_cmd_baseline)


def _batches(args: argparse.Namespace, sc: Any, path: Path) -> int | None:
    """``--batches``, checked against the scenario's number of batches."""
    if args.batches is not None and args.batches > len(sc.batches):
        have = len(sc.batches)
        raise FleetError(f"--batches {args.batches}: {path} has {have} "
                         f"{'batch' if have == 1 else 'batches'} of tasks")
    return args.batches


def _cmd_supervise(args: argparse.Namespace) -> int:
    path = _scenario_path(args)
    _out_arg(args.export, "--export")
    if args.export:
        check_new_file(Path(args.export), "--export")  # (a folder, an existing file: first)
        if Path(args.export).suffix not in (".gen", ".dot", ".gv"):
            raise FleetError(f"--export {args.export}: unknown format (use a .gen or .dot file)")
    if args.search == "pibt" and args.no_back_off:
        raise FleetError("--search pibt lets robots back off: it cannot go with --no-back-off")
    sc = _planned_scenario(path)
    tasks = sc.tasks(_batches(args, sc, path))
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
    tasks = sc.tasks(_batches(args, sc, path))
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
    print(f"\n  {'method':28} {'status':13} {'rounds':>6} {'/LB':>6} {'/opt':>6} "
          f"{'time units':>10} {'/opt':>6}  {'compute':>9}")
    for name, status, span, secs, tu, extra in rows:
        vs_lb = f"{span / lb:.2f}" if span and lb else "-"
        vs_opt = f"{span / ref:.2f}" if span and ref else "-"
        tus = f"{tu:.1f}" if tu is not None else "-"
        tu_opt = f"{tu / ref_time:.2f}" if tu is not None and ref_time else "-"
        print(f"  {name:28} {status:13} {span if span is not None else '-':>6} {vs_lb:>6} "
              f"{vs_opt:>6} {tus:>10} {tu_opt:>6}  {secs:>9} {extra}")
    print("  (rounds policy; /LB, /opt: the rounds against the lower bound and the CP-SAT "
          "optimum's;\n   time units: each plan executed under the scenario's dynamics, /opt: "
          "against the optimum's plan executed so)")
    return 0
