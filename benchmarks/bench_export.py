"""Exporting a supervisor (libFAUDES ``.gen``) against computing it.

The first N agents of a MovingAI ``.scen`` entering from off the grid, default mode; compute
time includes model building; export time is ``Supervisor.export`` to a ``.gen`` file in a
temporary folder (what ``fleet supervise --export`` does).

    python benchmarks/bench_export.py [--sizes 100,200,500] [--scen random-1]
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from _common import MOVINGAI, movingai_args

from analysis.tables import markdown_table
from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.models import build_models
from fleet.supervision.isupcon import isupcon

MAP = "warehouse-10-20-10-2-1"


def main() -> None:
    args = movingai_args("100,200,500")
    lay = read_map(MOVINGAI / f"{MAP}.map")
    entries = read_scen(MOVINGAI / f"{MAP}-{args.scen}.scen")
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        t0 = time.perf_counter()
        sup = isupcon(build_models(lay, scen_tasks(lay, entries, n)))
        compute = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "sup.gen"
            t0 = time.perf_counter()
            sup.export(path)
            export = time.perf_counter() - t0
            size = path.stat().st_size
        rows.append([n, sup.num_states, round(compute, 2), round(export, 2),
                     round(export / compute, 2), round(size / 1e6, 1)])
        print(rows[-1], flush=True)
    print()
    print(markdown_table(["robots", "supervisor states", "compute (s)", "export (s)",
                          "export / compute", "file (MB)"], rows))


if __name__ == "__main__":
    main()
