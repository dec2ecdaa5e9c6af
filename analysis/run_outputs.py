"""Files of one run: summary, command/report log, orders, trajectories, layout plot, animation.

Everything is written into a temporary folder beside the target and renamed into place at the
end, so an interrupted or failed run never leaves a folder that looks finished.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from fleet.errors import FleetError
from fleet.models.layout import Layout
from fleet.operations.run import RunResult
from fleet.physical.dynamics import PointMass
from fleet.physical.executor import Move
from fleet.physical.trajectory import sample_positions

__all__ = ["write_run_outputs", "summary_document"]


def summary_document(result: RunResult) -> dict[str, Any]:
    """``summary.json``: totals, recomputations, boxes, failures and per-order records."""
    doc: dict[str, Any] = dict(result.summary())
    doc["recomputation_log"] = [asdict(r) for r in result.recomputations]
    doc["boxes"] = result.boxes
    doc["failures"] = result.failures
    doc["orders_detail"] = [asdict(o) for o in result.orders.values()]
    if result.trajectory is not None:
        doc["closest_pair"] = result.trajectory.min_pair
    return doc


def _plot_layout(ax: Any, layout: Layout, boxes: list[int]) -> None:
    from matplotlib.patches import Rectangle

    for c in range(1, layout.size + 1):
        x, y = layout.centre(c)
        kind = layout.kind(c)
        colour = {0: "#f4f4f4", 1: "#333333", 2: "#9a6b3f"}[kind]
        ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, facecolor=colour, edgecolor="#cccccc"))
    for b in boxes:
        x, y = layout.centre(b)
        ax.add_patch(Rectangle((x - 0.4, y - 0.4), 0.8, 0.8, facecolor="#d62728", alpha=0.8))
    ax.set_xlim(-0.5, layout.cols - 0.5)
    ax.set_ylim(layout.rows + 0.5, -1.5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def write_run_outputs(
    result: RunResult,
    layout: Layout,
    pm: PointMass,
    out: Path,
    *,
    animation: bool = True,
    dt: float = 0.1,
    max_frames: int = 300,
    scenario_path: Path | None = None,
) -> list[Path]:
    """Write the run's files into the new folder ``out`` (which must not exist)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    out = Path(out)
    if out.exists():
        raise FleetError(f"output folder {out} already exists; choose another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        doc = summary_document(result)
        doc["layout"] = {"map": layout.to_ascii(), "access": layout.access}
        doc["dynamics"] = {"gain": list(pm.gain), "stop_distance": pm.stop_distance}
        doc["scenario_path"] = str(Path(scenario_path).resolve()) if scenario_path else None
        (tmp / "summary.json").write_text(json.dumps(doc, indent=2) + "\n")
        with open(tmp / "log.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["time", "robot", "kind", "event", "from", "to"])
            for t, r, kind, e, a, b in result.log:
                w.writerow([f"{t:.6f}", r, kind, e, a, b])
        with open(tmp / "orders.csv", "w", newline="") as f:
            w = csv.writer(f)
            fields = ["robot", "start", "item", "goal", "dispatched", "picked", "delivered",
                      "status", "note"]
            w.writerow(fields)
            for o in result.orders.values():
                w.writerow([getattr(o, k) for k in fields])
        first_src: dict[int, Move] = {}
        for mv in sorted(result.moves, key=lambda m: m.start):
            first_src.setdefault(mv.robot, mv)
        initial = {r: mv.x0 for r, mv in first_src.items() if mv.src != 0}
        times, pos = sample_positions(
            result.moves, pm, result.robots, t_end=result.makespan, dt=dt, initial=initial,
            delivery=layout.delivery, removed=result.removed,
        )
        np.savez_compressed(
            tmp / "trajectories.npz", times=times, positions=pos, robots=np.array(result.robots)
        )
        boxes = sorted({int(str(b["cell"])) for b in result.boxes if "detected" in b})
        fig, ax = plt.subplots(figsize=(max(4, layout.cols * 0.5), max(3, layout.rows * 0.5 + 1)))
        _plot_layout(ax, layout, boxes)
        cmap = plt.get_cmap("tab20")
        for k in range(len(result.robots)):
            xy = pos[:, k]
            ok = ~np.isnan(xy[:, 0])
            if ok.any():
                ax.plot(xy[ok, 0], xy[ok, 1], lw=0.8, alpha=0.7, color=cmap(k % 20))
        ax.set_title(f"{result.scenario}: paths of {len(result.robots)} robots ({result.policy})")
        fig.tight_layout()
        fig.savefig(tmp / "layout.png", dpi=120)
        plt.close(fig)
        if animation:
            step = max(1, int(np.ceil(len(times) / max_frames)))
            frames = list(range(0, len(times), step))
            fig, ax = plt.subplots(figsize=(max(4, layout.cols * 0.5), max(3, layout.rows * 0.5 + 1)))
            _plot_layout(ax, layout, boxes)
            dots = ax.scatter([], [], s=60, c=[], cmap="tab20", vmin=0, vmax=19, zorder=3)
            label = ax.text(0.0, -1.0, "", fontsize=8)

            def draw(i: int) -> tuple[Any, ...]:
                xy = pos[i]
                ok = ~np.isnan(xy[:, 0])
                dots.set_offsets(xy[ok] if ok.any() else np.empty((0, 2)))
                dots.set_array(np.flatnonzero(ok) % 20)
                label.set_text(f"t = {times[i]:.1f}")
                return dots, label

            anim = FuncAnimation(fig, draw, frames=frames, blit=False)
            anim.save(tmp / "animation.gif", writer=PillowWriter(fps=15))
            plt.close(fig)
        os.chmod(tmp, 0o755)  # mkdtemp makes it private
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return sorted(out.iterdir())
