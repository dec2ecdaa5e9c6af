"""``fleet montecarlo``, ``fleet capacity`` and ``fleet compare``: batches of seeded runs of a
stochastic world, parameter sweeps against targets, and batches side by side.

The commands' arguments are added to the main parser by :func:`add_commands` (:mod:`cli`).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from cli import MAX_JOBS, MAX_RUNS, _clip, _out_arg, _scenario_path, _write_file, _write_whole
from fleet.config.inputs import shorten
from fleet.config.outputs import check_new_file, check_new_folder, safe_name
from fleet.errors import FleetError, OutputError, ScenarioError

__all__ = ["add_commands"]


def add_commands(sub: Any, within: Any) -> None:
    """Add ``montecarlo``, ``capacity`` and ``compare`` to the subcommands ``sub``
    (``within``: the numeric argument type of :mod:`cli`)."""
    mc = sub.add_parser("montecarlo", help="seeded runs of a stochastic world, in parallel")
    _batch_arguments(mc)
    mc.set_defaults(func=_cmd_montecarlo)
    cap = sub.add_parser("capacity", help="sweep a parameter (e.g. world.fleet): the smallest "
                         "value meeting throughput and latency targets, and the knee")
    _batch_arguments(cap)
    cap.add_argument("--throughput", type=within(1e-9, 1e9), metavar="PER_HOUR",
                     help="target orders per hour (met: the 95%% lower bound reaches it)")
    cap.add_argument("--latency", type=within(1e-9, 1e12), metavar="TIME_UNITS",
                     help="target latency percentile (met: the 95%% upper bound stays within)")
    cap.add_argument("--percentile", choices=("p50", "p95"), default="p95",
                     help="latency percentile of --latency (default p95)")
    cap.set_defaults(func=_cmd_capacity)
    cmp_ = sub.add_parser("compare", help="batches side by side: paired differences with 95%% "
                          "CIs (pairs: same seed and sweep value)")
    cmp_.add_argument("batches", nargs="+", metavar="DIR",
                      help="fleet montecarlo folders; each after the first is compared with it")
    cmp_.add_argument("--csv", metavar="FILE",
                      help="also write the table (numbers only; replaced if present)")
    cmp_.set_defaults(func=_cmd_compare)


def _cmd_capacity(args: argparse.Namespace) -> int:
    import csv
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.capacity import capacity_points, knee, no_knee_reason, smallest_meeting
    from analysis.tables import markdown_table
    from fleet.operations.montecarlo import parse_assignment

    if not args.sweep and not args.resume:
        raise FleetError("fleet capacity needs --sweep KEY=V1,V2,... (e.g. world.fleet=5,10,15,20)")
    for text in args.sweep or []:  # (numbers only: checked before any run)
        _, vals = parse_assignment(text, "--sweep")
        for v in vals.split(","):
            try:
                ok = math.isfinite(float(v))
            except ValueError:
                ok = False
            if not ok:
                raise FleetError(f"--sweep {shorten(text, 60)}: capacity needs numbers, got "
                                 f"{shorten(v, 40)}")
    if (args.runs or 10) < 2:
        print("fleet capacity: one run per value gives no confidence bound; no target can be met")
    if args.out is None and args.scenario is not None:
        args.out = f"fleet-capacity-{safe_name(Path(args.scenario).stem)}-" \
                   f"{time.strftime('%Y%m%d-%H%M%S')}"
    code = _cmd_montecarlo(args)
    out = Path(args.out)
    pct = f"latency_{args.percentile}"
    key, points = capacity_points(out, pct, args.latency)
    if not points:
        raise FleetError(f"{out}: no run delivered anything to plan capacity from")
    k = knee(points)
    best = smallest_meeting(points, args.throughput, args.latency)
    header = [key, "runs", "throughput (/h)", "95% lower (/h)", "95% upper (/h)",
              f"latency {args.percentile} (time units)", "95% upper (time units)", "meets"]

    def meets(p: Any) -> bool:
        return smallest_meeting([p], args.throughput, args.latency) is not None

    rows = [[p.value, p.runs, round(p.throughput, 3), round(p.throughput_low, 3),
             round(p.throughput_high, 3), round(p.latency, 3), round(p.latency_high, 3),
             meets(p)] for p in points]
    print(f"\nfleet capacity: {key} against throughput"
          + (f" (target {args.throughput:g}/h)" if args.throughput else "")
          + (f" and latency {args.percentile} (target {args.latency:g})" if args.latency else ""))
    print(markdown_table(header, [[f"{r[0]:g}", *r[1:7], "yes" if r[7] else "no"] for r in rows]))
    if k is not None:
        print(f"knee of the throughput curve: {key} = {k.value:g} ({k.throughput:.1f}/h, "
              f"{k.throughput / points[-1].throughput:.0%} of the throughput at "
              f"{points[-1].value:g})")
    else:
        print(f"knee of the throughput curve: none ({no_knee_reason(points)})")
    if args.throughput is not None or args.latency is not None:
        if best is None:
            print(f"no value tried meets the targets with 95% confidence (tried {key} = "
                  f"{', '.join(f'{p.value:g}' for p in points)})")
        else:
            print(f"smallest {key} meeting the targets with 95% confidence: {best.value:g}")
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header + ["knee"])
    w.writerows(r + [k is not None and r[0] == k.value] for r in rows)
    _write_file(str(out / "capacity.csv"), buf.getvalue(), "--out")
    fig, ax = plt.subplots(figsize=(5, 3))
    xs = [p.value for p in points]
    ax.plot(xs, [p.throughput for p in points], "o-", label="mean")
    ax.fill_between(xs, [p.throughput_low for p in points], [p.throughput_high for p in points],
                    alpha=0.25, label="95% bounds")
    if k is not None:
        ax.axvline(k.value, color="grey", linestyle="--", label=f"knee {k.value:g}")
    if args.throughput is not None:
        ax.axhline(args.throughput, color="red", linewidth=0.8, label="target")
    ax.set_xlabel(key)
    ax.set_ylabel("orders per hour")
    ax.legend(fontsize=7)
    fig.tight_layout()
    try:
        _write_whole(out / "capacity.png", lambda p: fig.savefig(p, dpi=120), "--out")
    finally:
        plt.close(fig)
    print(f"fleet capacity: {out / 'capacity.csv'}, {out / 'capacity.png'}")
    return code


def _cmd_compare(args: argparse.Namespace) -> int:
    import csv
    import io

    from analysis.compare import COMPARE_METRICS, compare_batches
    from analysis.tables import markdown_table

    if args.csv is not None:  # (checked before the work)
        if not _out_arg(args.csv, "--csv"):
            raise FleetError("--csv needs a file name")
        check_new_file(Path(args.csv), "--csv")
    folders = [Path(f) for f in args.batches]
    unpaired: dict[str, int] = {}
    key, rows = compare_batches(folders, unpaired)
    label = dict(COMPARE_METRICS)

    def num(x: float, digits: int = 2) -> str:
        return "-" if math.isnan(x) else f"{x:.{digits}f}"

    print(f"fleet compare: against {folders[0]} (pairs: same {key} and seed)")
    for other in dict.fromkeys(c.other for c in rows):
        left = unpaired.get(other, 0)
        print(f"\n{other}" + (f" ({left} run(s) of the two batches without a partner, left "
                               "out)" if left else "") + "\n")
        print(markdown_table(
            [key, "metric", "pairs", "first", "this", "difference", "± 95%", "p", "significant"],
            [[c.sweep, label[c.metric], c.pairs, num(c.base_mean), num(c.other_mean),
              num(c.difference), num(c.ci95), num(c.p_value, 3),
              "-" if math.isnan(c.p_value) else "yes" if c.significant else "no"]
             for c in rows if c.other == other]))
    if args.csv:
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["batch", key, "metric", "pairs", "first mean", "this mean",
                    "difference (this - first)", "difference 95% CI half-width", "p value",
                    "significant"])
        w.writerows([c.other, c.sweep, c.metric, c.pairs, *(
            "" if math.isnan(x) else round(x, 6) for x in (
                c.base_mean, c.other_mean, c.difference, c.ci95, c.p_value)),
            "" if math.isnan(c.p_value) else c.significant] for c in rows)
        print(f"\nfleet compare: {_write_file(args.csv, buf.getvalue(), '--csv')}")
    return 0


def _cmd_montecarlo(args: argparse.Namespace) -> int:
    from analysis.store import RunStore

    # Every store opened here is closed on the way out, error or not (it holds the batch's lock).
    with contextlib.ExitStack() as stack:
        stored, store = None, None
        if args.resume:
            if not _out_arg(args.out, "--out"):
                raise FleetError("--resume needs --out FOLDER: the batch to complete")
            out = Path(args.out)
            if not (out / "runs.sqlite").is_file():
                raise FleetError(f"--resume: {out} holds no batch to resume (runs.sqlite missing)")
            store = RunStore(out, existing=True)
            stack.callback(store.close)
            store.totals()  # (damaged totals refused before any run)
            stored = store.meta("config")
            if not (isinstance(stored, dict)
                    and {"scenario", "data", "seed", "sweep"} <= stored.keys()
                    and isinstance(stored["data"], dict) and stored["data"]):
                raise FleetError(f"--resume: {out} holds no batch configuration fleet can read")
        return _montecarlo(args, stored, store, stack)


def _montecarlo(
    args: argparse.Namespace, stored: dict | None, store: Any, stack: contextlib.ExitStack,
) -> int:
    """:func:`_cmd_montecarlo` once a resumed batch's store is open (``store``, its
    configuration ``stored``) or none is; a new store is closed by ``stack``."""
    import json
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    from analysis.store import RunStore, sweep_order
    from analysis.tables import markdown_table
    from fleet.operations.montecarlo import run_job, summarise

    runs = args.runs if args.runs is not None else int((stored or {}).get("runs", 10))
    seed = args.seed if args.seed is not None else int((stored or {}).get("seed", 0))
    if not 1 <= runs <= MAX_RUNS:
        raise FleetError(f"--runs {shorten(runs)} must be between 1 and {MAX_RUNS:,}")
    if not 1 <= args.jobs <= MAX_JOBS:
        raise FleetError(f"--jobs {shorten(args.jobs)} must be between 1 and {MAX_JOBS}")
    if not -(2**63) <= seed <= 2**63 - 1 - runs:
        raise FleetError(f"--seed {shorten(str(seed))} must be a 64-bit integer (the seeds of the runs "
                         "are stored as SQLite integers)")
    if args.scenario is None:
        # The batch's own configuration, as it was started (--set and --sweep included).
        if stored is None:
            raise FleetError("montecarlo: give a scenario file (or --resume --out FOLDER to "
                             "complete a batch)")
        if args.set or args.sweep:
            raise FleetError("--set and --sweep need the scenario file: a batch resumed from "
                             "its folder keeps its own")
        path = Path(str(stored["scenario"]))
        base = str(stored.get("base") or path.parent.resolve())
        variants: dict[str, dict] = stored["data"]
        sweep_key, values = stored["sweep"], list(variants)
    else:
        path = _scenario_path(args)
        base = str(path.parent.resolve())
        sweep_key, values, variants = _variants(args, path)
    config = {"scenario": str(path), "data": variants, "seed": seed, "sweep": sweep_key}
    if stored is not None and {k: stored[k] for k in config} != json.loads(json.dumps(config)):
        raise FleetError(f"--resume: {args.out} was started with another scenario, seed or "
                         "overrides")
    out = Path(args.out) if _out_arg(args.out, "--out") else Path(
        f"fleet-mc-{safe_name(path.stem)}-{time.strftime('%Y%m%d-%H%M%S')}")
    if not args.resume:
        if out.is_dir():
            raise FleetError(f"--out {out}: the folder already exists (use --resume to complete it)")
        check_new_folder(out)
    client = None
    if args.dask:  # connect first: an unreachable scheduler leaves no folder behind
        try:
            from distributed import Client
        except ImportError as exc:
            raise FleetError("--dask needs dask.distributed: pip install 'fleet[dask]'") from exc
        try:
            client = Client(args.dask, timeout="10s")
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise FleetError(f"--dask {args.dask}: cannot reach the scheduler ({exc})") from exc
    if store is None:
        # The folder appears complete (its store and configuration written) or not at all, so
        # that a batch killed at once can be started afresh or resumed (from the folder alone).
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            part = Path(tempfile.mkdtemp(prefix=f".{out.name}.part-", dir=out.parent))
        except OSError as exc:
            raise OutputError(f"--out {out}: cannot create the folder ({exc.strerror})") from exc
        try:
            new = RunStore(part)
            new.set_meta("config", {**config, "runs": runs, "base": base})
            new.close()
            part.rename(out)
        except OSError as exc:  # made or made impossible since the check
            shutil.rmtree(part, ignore_errors=True)
            raise OutputError(f"--out {out}: cannot create the folder ({exc.strerror})") from exc
        store = RunStore(out, existing=True)
        stack.callback(store.close)
    done = store.done()
    jobs = [
        {"data": variants[v], "base": base, "source": str(path), "sweep": v, "seed": seed + i}
        for v in values for i in range(runs) if (v, seed + i) not in done
    ]
    print(f"fleet montecarlo: {path} -> {out}: {len(values)} value(s) x {runs} runs, "
          f"{len(jobs)} to do, {args.jobs} process(es)")
    bad = 0
    with tqdm(total=len(jobs), unit="run", disable=not jobs) as bar:
        if client is not None:
            from distributed import as_completed as dask_completed

            try:
                for fut in dask_completed([client.submit(run_job, job, pure=False) for job in jobs]):
                    rec = fut.result()
                    store.add(rec)
                    bad += _bad(rec)
                    bar.update()
            finally:
                client.close()
        elif args.jobs == 1:
            for job in jobs:
                rec = run_job(job)
                store.add(rec)
                bad += _bad(rec)
                bar.update()
        else:
            pool = ProcessPoolExecutor(max_workers=min(args.jobs, len(jobs)))
            try:
                futures = [pool.submit(run_job, job) for job in jobs]
                for fut in as_completed(futures):
                    rec = fut.result()
                    store.add(rec)
                    bad += _bad(rec)
                    bar.update()
            except BaseException:
                # Interrupted (Ctrl-C, SIGTERM) or a run failed: the runs in flight are dropped
                # (each stored run is one transaction, so none is half-stored) and the workers
                # stop now rather than finish their runs. (The executor has no public way to
                # stop its workers; _processes is its table of them.)
                workers = list(getattr(pool, "_processes", {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for w in workers:
                    w.kill()
                raise
            pool.shutdown()
    totals = store.totals()
    rows: list[list[object]] = []
    numeric: list[list[object]] = []
    for v in sweep_order(values):  # (a numeric sweep by value, as in the report and tables)
        sm = summarise(totals.get(v, []))
        rows.append([v, sm["runs"], _pm(sm["throughput_per_hour"], sm["throughput_ci95"]),
                     _pm(sm["latency_mean"], sm["latency_ci95"]), _num(sm["latency_p95"]),
                     "-" if math.isnan(sm["utilisation"]) else f"{sm['utilisation']:.0%}",
                     _num(sm["unfinished_mean"]),
                     _num(sm["recompute_max_s"] * 1000) + " ms",
                     sm["collisions"], sm["deadlocks"]])
        # The file holds numbers only (empty where nothing was delivered), units in headers.
        numeric.append([v, sm["runs"]] + [
            "" if x is None or (isinstance(x, float) and math.isnan(x)) else round(x, 6)
            for x in (sm["throughput_per_hour"], sm["throughput_ci95"], sm["latency_mean"],
                      sm["latency_ci95"], sm["latency_p95"], sm["utilisation"],
                      sm["unfinished_mean"], sm["recompute_max_s"] * 1000)
        ] + [sm["collisions"], sm["deadlocks"]])
    header = [sweep_key or "scenario", "runs", "throughput/h (95% CI)",
              "latency mean (time units, 95% CI)", "latency p95 (time units)", "utilisation",
              "unfinished (mean per run)", "slowest recompute", "collisions", "deadlocks"]
    print(markdown_table(header, rows))
    tmp = out / "summary.csv.part"
    import csv

    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([sweep_key or "scenario", "runs", "throughput (/h)",
                     "throughput 95% CI half-width (/h)", "latency mean (time units)",
                     "latency 95% CI half-width (time units)", "latency p95 (time units)",
                     "utilisation (fraction)", "unfinished (mean per run)",
                     "slowest recompute (ms)", "collisions", "deadlocks"])
        w.writerows(numeric)
    tmp.replace(out / "summary.csv")
    from analysis.parquet import export_batch

    tables = export_batch(out)
    print(f"tables: {len(tables)} Parquet files in {out / 'tables'} "
          "(pandas.read_parquet; the README's fleet montecarlo section)")
    return 1 if bad else 0


def _variants(args: argparse.Namespace, path: Path) -> tuple[str | None, list[str], dict[str, dict]]:
    """The scenario data of each sweep value (``--set`` applied), each one checked."""
    from fleet.config.io import load_scenario_data, yaml_value
    from fleet.config.scenario import scenario_from_dict
    from fleet.operations.montecarlo import apply_override, parse_assignment
    from fleet.operations.world import world_from_dict

    def check(d: dict, source: str) -> None:
        sc = scenario_from_dict(d, source=source, base=path.parent)
        if sc.world is None:
            raise FleetError(f"{source}: no 'world' section: fleet montecarlo needs a stochastic "
                             "world")
        world_from_dict(dict(sc.world), source)

    def blamed(d: dict, given: dict, options: list[str]) -> None:
        """Check ``d``, made from the file's ``given`` data by ``options``: an error the file
        alone has too (the same message) names the file; any other names the options as well,
        for a value they set or left invalid."""
        try:
            check(d, str(path))
        except FleetError as exc:
            if not options:
                raise
            try:
                check(given, str(path))
            except FleetError as own:
                if str(own) == str(exc):
                    raise
            msg, head = str(exc), f"{path}: "
            raise ScenarioError(f"{path} with {' '.join(options)}: "
                                f"{msg[len(head):] if msg.startswith(head) else msg}") from None

    data = load_scenario_data(path)
    if not isinstance(data, dict):
        raise FleetError(f"{path}: top level: expected a mapping")
    given = data
    for text in args.set or []:
        key, value = parse_assignment(text)
        data = apply_override(data, key, yaml_value(value))
    sweep_key, values = None, ["-"]
    if args.sweep:
        if len(args.sweep) > 1:
            raise FleetError(f"--sweep given {len(args.sweep)} times: a batch sweeps one key "
                             f"(got {', '.join(_clip(v) for v in args.sweep[:3])})")
        sweep_key, raw = parse_assignment(args.sweep[0], "--sweep")
        values = [v.strip() for v in raw.split(",") if v.strip()]
        if not values:
            raise FleetError(f"--sweep {_clip(args.sweep[0])}: no values")
        seen: dict[str, str] = {}
        for v in values:
            parsed = repr(yaml_value(v))
            if parsed in seen:
                raise FleetError(f"--sweep {_clip(sweep_key)}: the values {_clip(seen[parsed])} "
                                 f"and {_clip(v)} are the same (each value is one variant)")
            seen[parsed] = v
    variants: dict[str, dict] = {}
    for v in values:
        d = apply_override(data, sweep_key, yaml_value(v)) if sweep_key else data
        # (--set and --sweep together: a --set value need not be valid alone, as before)
        blamed(d, given, [f"--set {_clip(t)}" for t in args.set or []]
               + ([f"--sweep {_clip(sweep_key)}={_clip(v)}"] if sweep_key else []))
        variants[v] = d
    return sweep_key, values, variants


def _num(x: float) -> str:
    """A number for the console, or "-" where there is none (nothing delivered)."""
    return "-" if math.isnan(x) else f"{x:.1f}"


def _pm(x: float, ci: float) -> str:
    """``x ± ci`` for the console; "-" where there is no value, no interval from one run."""
    if math.isnan(x):
        return "-"
    return f"{x:.1f}" if math.isnan(ci) else f"{x:.1f} ± {ci:.1f}"


def _bad(rec: dict) -> int:
    t = rec["totals"]
    return int(bool(t["collisions"] or t["cell_order_violations"] or t["deadlocks"]
                    or t.get("rejected_plans") or not rec["accounted"]))


def _batch_arguments(mc: argparse.ArgumentParser) -> None:
    """The arguments of a Monte Carlo batch (``fleet montecarlo``, ``fleet capacity``)."""
    mc.add_argument("scenario", nargs="?",
                    help="scenario YAML with a 'world' section (with --resume: optional, the "
                         "batch's own by default)")
    mc.add_argument("--runs", type=int, default=None,
                    help="runs per sweep value (default: 10, or the resumed batch's)")
    mc.add_argument("--seed", type=int, default=None,
                    help="seed of the first run (default: 0, or the resumed batch's)")
    mc.add_argument("--jobs", type=int, default=1, help="worker processes")
    mc.add_argument("--out", help="output folder (new, or existing with --resume; default: a new "
                    "folder named after the command, the scenario and the time)")
    mc.add_argument("--resume", action="store_true", help="complete an interrupted batch")
    mc.add_argument("--dask", metavar="ADDRESS",
                    help="run on a Dask distributed scheduler (e.g. tcp://127.0.0.1:8786)")
    mc.add_argument("--set", action="append", metavar="KEY=VALUE",
                    help="override a scenario value, e.g. world.horizon=600")
    mc.add_argument("--sweep", action="append", metavar="KEY=V1,V2,...",
                    help="one row per value (one key per batch)")
