"""Helpers shared by the benchmark scripts: machine description and timing."""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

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
