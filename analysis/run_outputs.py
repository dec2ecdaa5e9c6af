"""Files of one run: summary, command/report log, orders, trajectories, layout plot, animation.

Everything is written into a temporary folder beside the target and renamed into place at the
end, so an interrupted or failed run never leaves a folder that looks finished.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from analysis.viewer import KIND_RGB, MAX_VALUES, fault_marks, viewer_html
from fleet.errors import FleetError
from fleet.models.layout import Layout
from fleet.operations.run import RunResult
from fleet.physical.dynamics import PointMass
from fleet.physical.executor import Move
from fleet.physical.trajectory import sample_positions

__all__ = ["ANIMATION_MAX_CELLS", "MAX_FIGURE_INCHES", "figure_size", "summary_document", "write_run_outputs"]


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


MAX_FIGURE_INCHES = (16.0, 10.0)
"""Largest plot of a layout (width, height): half an inch per cell up to that, so a 1000 x 1000
map is drawn in a few megapixels, not billions."""

_KIND_RGB = KIND_RGB


def figure_size(rows: int, cols: int, per_cell: float = 0.5) -> tuple[float, float]:
    """Inches for a plot of a ``rows`` x ``cols`` map: ``per_cell`` inches a cell, capped at
    :data:`MAX_FIGURE_INCHES` (one scale for both sides)."""
    scale = min(per_cell, MAX_FIGURE_INCHES[0] / max(cols, 1),
                MAX_FIGURE_INCHES[1] / max(rows + 2, 1))
    return max(4.0, cols * scale), max(3.0, rows * scale + 1)


def _plot_layout(ax: Any, layout: Layout, boxes: list[int]) -> None:
    """The map as one image (aisles light, walls dark, shelves brown), cell edges on small maps,
    fallen boxes in red."""
    from matplotlib.patches import Rectangle

    kinds = np.asarray(layout.kinds).reshape(layout.rows, layout.cols)
    ax.imshow(_KIND_RGB[kinds], extent=(-0.5, layout.cols - 0.5, layout.rows - 0.5, -0.5),
              interpolation="nearest")
    if layout.rows * layout.cols <= 10_000:
        ax.hlines(np.arange(layout.rows + 1) - 0.5, -0.5, layout.cols - 0.5, color="#cccccc",
                  lw=0.5)
        ax.vlines(np.arange(layout.cols + 1) - 0.5, -0.5, layout.rows - 0.5, color="#cccccc",
                  lw=0.5)
    for b in boxes:
        x, y = layout.centre(b)
        ax.add_patch(Rectangle((x - 0.4, y - 0.4), 0.8, 0.8, facecolor="#d62728", alpha=0.8))
    ax.set_xlim(-0.5, layout.cols - 0.5)
    ax.set_ylim(layout.rows + 0.5, -1.5)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


ANIMATION_MAX_CELLS = 2_500
"""The largest map drawn as a GIF (``fleet run`` skips the animation beyond, and says so):
a GIF of the 161 x 63 MovingAI map took 11 minutes and 11 GB."""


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
    series: Sequence[Mapping[str, Any]] = (),
    world: Mapping[str, Any] | None = None,
    arrivals: Mapping[int, float] | None = None,
) -> list[Path]:
    """Write the run's files into the new folder ``out`` (which must not exist). A world's
    run also gives ``series`` (:func:`~fleet.operations.timeseries.day_series`, to
    ``series.csv``), ``world`` (:meth:`~fleet.operations.world.WorldResult.record`, kept in
    ``summary.json``: the orders that arrived, the unfinished ones with their reasons) and
    ``arrivals`` (order id -> arrival time, a column of ``orders.csv``)."""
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
        if world is not None:
            doc["world"] = dict(world)
        (tmp / "summary.json").write_text(json.dumps(doc, indent=2) + "\n")
        with open(tmp / "log.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["time", "robot", "kind", "event", "from", "to"])
            for t, r, kind, e, a, b in result.log:
                w.writerow([f"{t:.6f}", r, kind, e, a, b])
        with open(tmp / "orders.csv", "w", newline="") as f:
            w = csv.writer(f)
            fields = ["order", "robot", "start", "item", "goal", "arrival", "dispatched",
                      "picked", "delivered", "status", "note"]
            w.writerow(fields)
            for o in result.orders.values():
                # (arrival: a world's order arrives before it is dispatched; none in a scenario)
                arrival = (arrivals or {}).get(o.order)
                w.writerow(["" if v is None else round(v, 6) if isinstance(v, float) else v
                            for v in (arrival if k == "arrival" else getattr(o, k)
                                      for k in fields)])
        if series:
            with open(tmp / "series.csv", "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(list(series[0]))
                w.writerows(["" if v is None else round(v, 6) if isinstance(v, float) else v
                             for v in row.values()] for row in series)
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
        # The viewer samples as finely as its bound on numbers allows (a world's hour is stored
        # every horizon/4000 above, where robots jump cells between samples).
        v_dt = max(0.1, result.makespan * 2 * max(1, len(result.robots)) / MAX_VALUES)
        v_times, v_pos = (times, pos) if v_dt >= dt else sample_positions(
            result.moves, pm, result.robots, t_end=result.makespan, dt=v_dt, initial=initial,
            delivery=layout.delivery, removed=result.removed)
        (tmp / "viewer.html").write_text(viewer_html(
            layout, v_times, v_pos, result.robots, boxes=result.boxes, failures=result.failures,
            recomputations=[r.time for r in result.recomputations],
            title=f"{result.scenario}: {len(result.robots)} robots with tasks ({result.policy})"),
            encoding="utf-8")
        boxes = sorted({int(str(b["cell"])) for b in result.boxes if "detected" in b})
        fig, ax = plt.subplots(figsize=figure_size(layout.rows, layout.cols))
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
            from matplotlib.colors import hsv_to_rgb
            from matplotlib.patches import Rectangle

            fig, ax = plt.subplots(figsize=figure_size(layout.rows, layout.cols))
            _plot_layout(ax, layout, [])
            # Each box from the moment it falls (until cleared), as in viewer.html.
            marks = fault_marks(result.boxes, result.failures)
            shown_boxes = []
            for cell, fell, cleared in marks.boxes:
                x, y = layout.centre(cell)
                patch = Rectangle((x - 0.4, y - 0.4), 0.8, 0.8, facecolor="#d62728", alpha=0.8,
                                  visible=False)
                ax.add_patch(patch)
                shown_boxes.append((patch, fell, math.inf if cleared is None else cleared))
            # Hues a golden angle apart: no two robots numbered close look alike at any size;
            # failed robots grey, rescue robots ringed black.
            colours = hsv_to_rgb(np.column_stack([
                (np.arange(len(result.robots)) * 0.381966) % 1.0,
                np.full(len(result.robots), 0.75), np.full(len(result.robots), 0.8)]))
            failed_at, rescuers = marks.failed_at, marks.rescuers
            ring = np.array(["black" if r in rescuers else "none" for r in result.robots])
            dots = ax.scatter([], [], s=60, zorder=3, linewidths=1.5)
            names = [ax.text(0, 0, str(r), fontsize=6, ha="center", va="center", zorder=4,
                             visible=False) for r in result.robots] \
                if len(result.robots) <= 60 else []
            label = ax.text(0.0, -1.0, "", fontsize=8)

            def draw(i: int) -> tuple[Any, ...]:
                t, xy = times[i], pos[i]
                ok = ~np.isnan(xy[:, 0])
                dots.set_offsets(xy[ok] if ok.any() else np.empty((0, 2)))
                face = colours.copy()
                for k, r in enumerate(result.robots):
                    if failed_at.get(r, math.inf) <= t:
                        face[k] = (0.6, 0.6, 0.6)
                dots.set_facecolor(face[ok])
                dots.set_edgecolor(ring[ok])
                for k, txt in enumerate(names):
                    txt.set_visible(bool(ok[k]))
                    if ok[k]:
                        txt.set_position(xy[k])
                for patch, fell, gone in shown_boxes:
                    patch.set_visible(fell <= t < gone)
                label.set_text(f"t = {t:.1f}")
                return dots, label

            from tqdm import tqdm

            anim = FuncAnimation(fig, draw, frames=frames, blit=False)
            with tqdm(total=len(frames), unit="frame", desc="animation.gif", leave=False) as bar:
                anim.save(tmp / "animation.gif", writer=PillowWriter(fps=15),
                          progress_callback=lambda i, n: bar.update())
            plt.close(fig)
        os.chmod(tmp, 0o755)  # mkdtemp makes it private
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return sorted(out.iterdir())
