"""Helpers shared by the benchmark scripts: machine description and timing."""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
MOVINGAI = ROOT.parent / "shared" / "benchmarks" / "movingai"
T = TypeVar("T")


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"


def movingai_args(sizes: str) -> argparse.Namespace:
    """``--sizes`` (comma-separated fleet sizes) and ``--scen`` (MovingAI scenario suffix), and
    print the machine: the start of the scripts that run first-N-agents instances."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default=sizes)
    ap.add_argument("--scen", default="random-1", help="MovingAI scenario suffix")
    args = ap.parse_args()
    print(f"machine: {machine()}\n", flush=True)
    return args


def timed(fn: Callable[[], T]) -> tuple[T, float]:
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def revision(tree: Path) -> str:
    """The short commit of checkout ``tree`` (its folder's name if git cannot tell)."""
    try:
        return subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"],
                              check=True, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return tree.name


def side_by_side_args(ap: argparse.ArgumentParser, runs: int) -> None:
    """Add ``--runs``, ``--against DIR`` (another checkout) and the children's hidden ``--one``
    to ``ap``: the options of the scripts that run :func:`alternate`."""
    ap.add_argument("--runs", type=int, default=runs)
    ap.add_argument("--against", type=Path, help="another checkout to run side by side")
    ap.add_argument("--one", type=Path, help=argparse.SUPPRESS)  # (a child: one run of a tree)


def alternate(script: str, trees: list[Path], runs: int, args: list[str]) -> dict[Path, list[Any]]:
    """Run ``script --one TREE ARGS`` for each of ``trees``, ``runs`` times, alternating the
    order run by run, each in a fresh process; the JSON each child printed last, per tree."""
    got: dict[Path, list[Any]] = {t: [] for t in trees}
    for k in range(runs):
        for tree in trees if k % 2 == 0 else trees[::-1]:
            out = subprocess.run([sys.executable, script, "--one", str(tree), *args],
                                 check=True, capture_output=True, text=True, cwd=tree)
            got[tree].append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(f"  run {k + 1} of {runs}: {tree}", flush=True)
    return got
