"""Peak memory of ``fleet run`` with a large fleet, trajectory check included.

Writes a scenario with the first N agents of a MovingAI ``.scen`` on its map (robots enter from
off the grid) into a temporary folder, runs ``fleet run SCENARIO --no-animation`` on it in a
child process and reports the child's peak resident set (``ru_maxrss``), its wall time and what
the run printed (deliveries, collisions, deadlocks).

    python benchmarks/bench_memory.py [--sizes 200,500,1000] [--scen random-1]
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import MOVINGAI, ROOT, movingai_args

from analysis.tables import markdown_table

MAP = "warehouse-10-20-10-2-1"
_WRAPPER = (
    "import resource, subprocess, sys\n"
    "rc = subprocess.run(sys.argv[1:]).returncode\n"
    "print(f'maxrss_kb={resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}', "
    "file=sys.stderr)\n"
    "sys.exit(rc)\n"
)


def _scenario(folder: Path, n: int, scen: str) -> Path:
    maps = folder / "maps"
    maps.mkdir()
    shutil.copy(MOVINGAI / f"{MAP}.map", maps)
    shutil.copy(MOVINGAI / f"{MAP}-{scen}.scen", maps)
    path = folder / f"fleet{n}.yaml"
    path.write_text(
        f"name: movingai-{n}\n"
        f"layout:\n  movingai: maps/{MAP}.map\n"
        f"batches:\n  - at: 0.0\n"
        f"    movingai_scen: {{file: maps/{MAP}-{scen}.scen, count: {n}}}\n"
    )
    return path


def _totals(out: str) -> dict[str, int | None]:
    """Deliveries, collisions and deadlocks from ``fleet run``'s totals (``None``: not printed)."""
    got: dict[str, int | None] = dict.fromkeys(("deliveries", "collisions", "deadlocks"))
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0] in got:
            got[parts[0]] = int(parts[1])
    return got


def main() -> None:
    args = movingai_args("200,500,1000")
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            path = _scenario(folder, n, args.scen)
            t0 = time.perf_counter()
            # A fresh intermediate process whose only child is the run: its children's
            # ru_maxrss is that run's peak alone.
            proc = subprocess.run(
                [sys.executable, "-c", _WRAPPER, sys.executable, str(ROOT / "cli.py"), "run",
                 str(path), "--no-animation", "--out", str(folder / "out")],
                capture_output=True, text=True, cwd=ROOT,
            )
            wall = time.perf_counter() - t0
        if proc.returncode != 0:
            print(proc.stdout[-2000:], proc.stderr[-2000:], sep="\n")
        peak_mb = int(proc.stderr.rsplit("maxrss_kb=", 1)[-1]) / 1024
        t = _totals(proc.stdout)
        rows.append([n, proc.returncode, round(wall, 1), round(peak_mb), t["deliveries"],
                     t["collisions"], t["deadlocks"]])
        print(rows[-1], flush=True)
    print()
    print(markdown_table(["robots", "exit code", "wall (s)", "peak resident set (MB)",
                          "deliveries", "collisions", "deadlocks"], rows))


if __name__ == "__main__":
    main()
