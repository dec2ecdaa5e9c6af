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
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from fleet.config.inputs import shorten
from fleet.config.io import SCENARIO_DIR, builtin_scenario, load_scenario
from fleet.config.outputs import check_new_file, safe_name
from fleet.errors import FleetError, OutputError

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
    from cli_plan import add_commands as add_plan_commands
    from cli_run import add_commands as add_run_commands

    add_run_commands(sub, _within)
    add_plan_commands(sub, _within)
    rp = sub.add_parser("report", help="the planner's report of a `fleet run` output folder")
    rp.add_argument("results", help="output folder of fleet run")
    rp.add_argument("--format", default="md", help="md, html or md,html")
    rp.add_argument("--time-unit", type=_within(1e-6, 86_400.0), default=None,
                    help="seconds per time unit (default: the world's own world.time_unit_seconds, "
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
