"""Automata on a wide open floor: their size, the memory of their build, and the cap on states.

    python benchmarks/bench_open_floor.py [--side 500] [--robots 100,340,1000] [--against DIR]

A ``--side`` x ``--side`` MovingAI map (written to a temporary folder) that is open floor but
for rows of shelves every fourth row (ten cells of shelf, two of aisle), and for each fleet size
the first N of 2,000 random distinct free cells paired as start (on the grid) and goal, seed 0.
Every cell of every shortest path of a trip is a state of the robot's automaton, so a trip
across open floor has about as many as the rectangle between its ends. Each size runs in a fresh
process: ``build_models`` with the default cache of distance rows and the default cap on states
(``MAX_MODEL_STATES``), reporting the states built, the seconds, and the process's peak memory
(``ru_maxrss``), or the cap's one-line error. ``--against DIR``: the same runs of another
checkout (``git worktree add DIR REV``) after this one's.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from _common import ROOT, machine, revision


def write_map(path: Path, side: int) -> None:
    rows = []
    for r in range(side):
        if r % 4 == 2:
            rows.append("".join("." if c % 12 in (0, 1) else "@" for c in range(side)))
        else:
            rows.append("." * side)
    path.write_text(f"type octile\nheight {side}\nwidth {side}\nmap\n" + "\n".join(rows) + "\n")


def one(path: Path, robots: int, tree: Path) -> dict[str, object]:
    import resource
    import time

    import numpy as np

    sys.path.insert(0, str(tree))

    from fleet.config.movingai import read_map

    try:
        from fleet.errors import ModelSizeError
    except ImportError:  # (a checkout before the cap)
        ModelSizeError = RuntimeError  # noqa: N806
    from fleet.models import build_models
    from fleet.types import Task

    lay = read_map(path)
    free = [c for c in range(1, lay.size + 1) if lay.is_aisle(c)]
    cells = np.random.default_rng(0).choice(free, 2000, replace=False).tolist()
    tasks = [Task(k + 1, cells[k], cells[1000 + k], position=cells[k]) for k in range(robots)]
    t = time.perf_counter()
    try:
        models = build_models(lay, tasks)
        outcome, states = "built", sum(m.num_states for m in models)
    except ModelSizeError as e:  # (a checkout without the cap builds them all)
        outcome, states = f"refused: more than {e.limit:,} states (robot {e.robot})", e.states
    seconds = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"robots": robots, "outcome": outcome, "states": states,
            "seconds": round(seconds, 2), "peak memory (MiB)": round(peak)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--side", type=int, default=500)
    ap.add_argument("--robots", default="100,340,1000")
    ap.add_argument("--against", type=Path, help="another checkout, run after this one")
    ap.add_argument("--one", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one is not None:
        print(json.dumps(one(Path(args.one[0]), int(args.one[1]), Path(args.one[2]))))
        return
    from analysis.tables import markdown_table

    print(f"machine: {machine()}\n", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"open{args.side}.map"
        write_map(path, args.side)
        for tree in [ROOT] + ([args.against.resolve()] if args.against else []):
            for n in (int(x) for x in args.robots.split(",")):
                out = subprocess.run(
                    [sys.executable, __file__, "--one", str(path), str(n), str(tree)],
                    check=True, capture_output=True, text=True, cwd=ROOT)
                rows.append([revision(tree),
                             *json.loads(out.stdout.strip().splitlines()[-1]).values()])
                print(f"  {revision(tree)}: {n} robots done", file=sys.stderr, flush=True)
    print(f"## {args.side} x {args.side} open floor, robots on their start cells\n")
    print(markdown_table(["code", "robots", "outcome", "states", "build (s)",
                          "peak memory (MiB)"], rows))


if __name__ == "__main__":
    main()
