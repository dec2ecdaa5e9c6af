"""iSupCon against the libFAUDES monolithic supervisor, n = 2..5 robots on the case-study layout.

Each computation runs in a child process, so that its peak memory (ru_maxrss) is its own; both
sides run on the same instances in the same script. n = 5 runs under an 8 GiB address-space limit
and a time limit and is reported as it ends.

    python benchmarks/bench_monolithic.py [--seeds 5] [--n5-timeout 600]
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys

from _common import ROOT, machine, timed

from analysis.tables import markdown_table
from fleet.config.io import load_scenario
from fleet.models import build_models


def child(kind: str, n: int, seed: int) -> None:
    from fleet.models.tasks import random_tasks
    from fleet.supervision.isupcon import isupcon
    from fleet.supervision.monolithic import included_in, monolithic_supervisor

    layout = load_scenario(ROOT / "scenarios" / "case_study.yaml").layout
    models = build_models(layout, random_tasks(layout, n, seed))
    if kind == "isupcon":
        sup, dt = timed(lambda: isupcon(models))
        out = {"seconds": dt, "states": sup.num_states}
    else:
        mono, dt = timed(lambda: monolithic_supervisor(models))
        out = {"seconds": dt, "states": mono.states, "plant": mono.plant_states,
               "included": included_in(isupcon(models), mono)}
    out["rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def spawn(kind: str, n: int, seed: int, timeout: float, limit_gb: float | None) -> dict:
    def limit() -> None:
        if limit_gb:
            b = int(limit_gb * 2**30)
            resource.setrlimit(resource.RLIMIT_AS, (b, b))

    try:
        p = subprocess.run(
            [sys.executable, __file__, "--child", kind, str(n), str(seed)],
            capture_output=True, text=True, timeout=timeout, preexec_fn=limit,
        )
    except subprocess.TimeoutExpired:
        return {"error": f"not finished in {timeout:.0f} s"}
    if p.returncode != 0:
        tail = (p.stderr.strip().splitlines() or ["?"])[-1]
        return {"error": f"failed ({tail[:80]})"}
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--n5-timeout", type=float, default=600)
    ap.add_argument("--child", nargs=3)
    args = ap.parse_args()
    if args.child:
        child(args.child[0], int(args.child[1]), int(args.child[2]))
        return
    print(f"machine: {machine()}\n")
    rows = []
    for n in (2, 3, 4, 5):
        seeds = range(args.seeds if n < 5 else 1)
        res = {"isupcon": [], "monolithic": []}
        for seed in seeds:
            res["isupcon"].append(spawn("isupcon", n, seed, 120, None))
            res["monolithic"].append(
                spawn("monolithic", n, seed, args.n5_timeout if n == 5 else 1200, 8.0 if n == 5 else None)
            )
        iso, mono = res["isupcon"], res["monolithic"]
        ok = [m for m in mono if "error" not in m]
        if ok:
            t_i = statistics.median(r["seconds"] for r in iso)
            t_m = statistics.median(r["seconds"] for r in ok)
            rows.append([
                n, len(iso), f"{t_i * 1000:.2f} ms", f"{t_m:.2f} s", f"{t_m / t_i:,.0f}x",
                int(statistics.median(r["states"] for r in iso)),
                int(statistics.median(r["plant"] for r in ok)),
                int(statistics.median(r["states"] for r in ok)),
                f"{max(r['rss_mb'] for r in iso):.0f} / {max(r['rss_mb'] for r in ok):.0f}",
                all(r["included"] for r in ok),
            ])
        else:
            rows.append([n, len(iso), f"{statistics.median(r['seconds'] for r in iso) * 1000:.2f} ms",
                         mono[0]["error"], "-", int(statistics.median(r["states"] for r in iso)),
                         "-", "-", f"{max(r['rss_mb'] for r in iso):.0f} / -", "-"])
        print(f"n={n} done", file=sys.stderr)
    print(markdown_table(
        ["robots", "instances", "iSupCon (median)", "libFAUDES (median)", "ratio",
         "iSupCon states", "plant product states", "monolithic SUP states",
         "peak RSS MB (iSupCon / libFAUDES)", "iSupCon ⊆ monolithic"], rows))


if __name__ == "__main__":
    main()
