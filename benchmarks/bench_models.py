"""Building many robots' automata at once (``build_models``) on the MovingAI warehouse.

    python benchmarks/bench_models.py [--robots 1000] [--runs 5] [--against DIR]

The first ``--robots`` agents of ``warehouse-10-20-10-2-1-random-{1,2,3}.scen`` (robots enter
from off the grid), under the garbage collector thresholds of the ``fleet`` commands. Reported
per run (a fresh process), the median over the three instances of: the whole build, distance
rows included ("cold"); the build again with the distance rows already cached in the
:class:`GridPaths` it is given ("rows cached", the automata alone); the memory the automata
keep (tracemalloc, in a build of its own); the states and transitions built, and a digest of
the automata (the same digest from two checkouts: the same automata, state for state). Where
the cold build's time goes: the distance rows of the robots' goals alone ("distance rows",
computed into a fresh :class:`GridPaths`), and the collector's first pass over the objects of
a build ("collector's first pass": a build with the collector off, then ``gc.collect(0)``; in
a build with it on, ``build_models`` pauses it and the pass comes as it resumes).
``--against DIR``: also run another checkout (``git worktree add DIR REV``), alternating run by
run, with the ratio of the medians.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

from _common import MOVINGAI, ROOT, alternate, machine, revision, side_by_side_args


def one(tree: Path, robots: int) -> dict[str, float | str]:
    """One run of ``tree``'s model building (in this process: ``tree`` first on the path)."""
    import gc

    sys.path.insert(0, str(tree))
    from fleet.config.movingai import read_map, read_scen, scen_tasks
    from fleet.models import build_models
    from fleet.models.automaton import GridPaths

    gc.set_threshold(500_000, 20, 100)  # (cli.LONG_RUN_GC, as the fleet commands run)
    layout = read_map(MOVINGAI / "warehouse-10-20-10-2-1.map")
    cold, warm, kept, rows, first_pass = [], [], [], [], []
    states = transitions = 0
    digest = hashlib.sha256()
    for k in (1, 2, 3):
        tasks = scen_tasks(layout, read_scen(MOVINGAI / f"warehouse-10-20-10-2-1-random-{k}.scen"),
                           robots)
        t = time.perf_counter()
        models = build_models(layout, tasks)
        cold.append(time.perf_counter() - t)
        for m in models:
            states += m.num_states
            transitions += sum(len(out) for out in m.succ)
            digest.update(repr((m.robot, m.cells, m.phases, m.succ, m.remaining, m.initial,
                                m.marked)).encode())
        del models
        paths = GridPaths(layout)
        t = time.perf_counter()
        paths.prefetch(sorted({task.goal for task in tasks}))
        rows.append(time.perf_counter() - t)
        build_models(layout, tasks, paths=paths)  # (any other rows: the items' access cells)
        t = time.perf_counter()
        build_models(layout, tasks, paths=paths)
        warm.append(time.perf_counter() - t)
        gc.disable()  # (build_models leaves the collector as it found it: off)
        models = build_models(layout, tasks, paths=paths)
        t = time.perf_counter()
        gc.collect(0)
        first_pass.append(time.perf_counter() - t)
        gc.enable()
        del models
        tracemalloc.start()
        models = build_models(layout, tasks, paths=paths)
        kept.append(tracemalloc.get_traced_memory()[0] / 2**20)
        tracemalloc.stop()
        del models
    return {"build, cold (s)": round(statistics.median(cold), 3),
            "build, rows cached (s)": round(statistics.median(warm), 3),
            "distance rows (s)": round(statistics.median(rows), 3),
            "collector's first pass (s)": round(statistics.median(first_pass), 3),
            "automata kept (MiB)": round(statistics.median(kept), 1),
            "states": states, "transitions": transitions,
            "digest": digest.hexdigest()[:12]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robots", type=int, default=1000)
    side_by_side_args(ap, runs=5)
    args = ap.parse_args()
    if args.one is not None:
        print(json.dumps(one(args.one, args.robots)))
        return
    from analysis.tables import markdown_table

    print(f"machine: {machine()}\n", flush=True)
    trees = [ROOT] + ([args.against.resolve()] if args.against else [])
    if args.against is not None and not (args.against / "fleet" / "models").is_dir():
        sys.exit(f"bench_models: error: {args.against} is not a checkout with fleet/models")
    got = alternate(__file__, trees, args.runs, ["--robots", str(args.robots)])
    head = list(got[ROOT][0])
    rows = [[revision(t), k + 1, *r.values()] for t in trees for k, r in enumerate(got[t])]
    print(f"\n## {args.robots} automata, random-1..3 (median of the three instances per run)\n")
    print(markdown_table(["code", "run", *head], rows))
    for key in ("build, cold (s)", "build, rows cached (s)", "distance rows (s)",
                "collector's first pass (s)", "automata kept (MiB)"):
        mine = statistics.median(float(r[key]) for r in got[ROOT])
        line = f"\n{key}, median of the runs: {mine:g}"
        if args.against is not None:
            base = statistics.median(float(r[key]) for r in got[trees[1]])
            line += f" against {base:g} ({mine / base:.2f} x)"
        print(line)


if __name__ == "__main__":
    main()
