"""A run played back in the browser: one self-contained HTML file (``viewer.html``).

No network and no files beside it: the map, the robots' sampled positions and the run's events
are embedded as JSON and drawn on a canvas by a few lines of plain JavaScript. A time slider
(and a play button) moves the robots; each robot has its number and a colour of its own (hues a
golden angle apart, so that no two neighbours in numbering look alike however large the fleet);
a fallen box appears in its cell when it falls (and goes when it is cleared); a failed robot turns
grey with a red cross from its failure on, a rescue robot has a black ring; the timeline under
the slider marks the recomputations (blue), falls (red) and failures (black).

The positions are at most :data:`MAX_VALUES` numbers (frames thinned evenly), so the file stays a
few megabytes for any run. Opened with ``#selftest`` the page checks itself, as the tests do in a
headless browser: it draws the first frame, the middle frame and frames just before and after
each box falls and just after each failure, and writes what the canvas shows (robots drawn, a
box's cell before and after, robots that moved, the failed robot's centre) as JSON into the
element ``#probe``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from fleet.models.layout import Layout

__all__ = ["KIND_RGB", "MAX_VALUES", "FaultMarks", "fault_marks", "viewer_html"]

KIND_RGB = np.array([[0xF4, 0xF4, 0xF4], [0x33, 0x33, 0x33], [0x9A, 0x6B, 0x3F]]) / 255.0
"""Colours of aisle, shelf and wall cells (RGB, 0-1), shared by every picture of a map."""

MAX_VALUES = 1_000_000
"""The most position numbers (frames x robots x 2) the page embeds."""


def _num(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


class FaultMarks(NamedTuple):
    """What the pictures of a run mark, read once from its records."""

    boxes: list[tuple[int, float, float | None]]
    """``(cell, fell, cleared or None)`` per fallen box."""
    failed_at: dict[int, float]
    """Robot -> the time it failed."""
    rescuers: set[int]


def fault_marks(boxes: Sequence[dict[str, Any]], failures: Sequence[dict[str, Any]]) -> FaultMarks:
    """The boxes, failures and rescue robots of a run's records (viewer and GIF alike)."""
    return FaultMarks(
        [(int(b["cell"]), _num(b.get("fell")) or 0.0, _num(b.get("cleared")))
         for b in boxes if "cell" in b],
        {int(f["robot"]): _num(f.get("time")) or 0.0 for f in failures if "robot" in f},
        {int(f["rescuer"]) for f in failures if f.get("rescuer") is not None})


def _data(layout: Layout, times: np.ndarray, positions: np.ndarray, robots: Sequence[int],
          boxes: Sequence[dict[str, Any]], failures: Sequence[dict[str, Any]],
          recomputations: Sequence[float], title: str) -> dict[str, Any]:
    n = len(times)
    per_frame = max(1, 2 * len(robots))
    keep = max(2, MAX_VALUES // per_frame)
    idx = np.unique(np.linspace(0, n - 1, min(n, keep)).round().astype(int)) if n else np.array(
        [], dtype=int)
    pos = np.round(positions[idx], 3) if n else np.empty((0, len(robots), 2))

    marks = fault_marks(boxes, failures)
    frames = [[None if math.isnan(x) else x for x in row.reshape(-1).tolist()] for row in pos]
    return {
        "title": title,
        "rows": layout.rows, "cols": layout.cols,
        "kinds": [int(k) for k in np.asarray(layout.kinds).reshape(-1)],
        "robots": [int(r) for r in robots],
        "times": [round(float(t), 3) for t in np.asarray(times)[idx]],
        "frames": frames,
        "boxes": [{"cell": c, "fell": fell, "cleared": cleared}
                  for c, fell, cleared in marks.boxes],
        "failures": [{"robot": r, "time": t} for r, t in marks.failed_at.items()],
        "rescuers": sorted(marks.rescuers),
        "recomputations": [t for t in (_num(x) for x in recomputations) if t is not None],
        "colours": ["#" + "".join(f"{round(255 * v):02x}" for v in rgb) for rgb in KIND_RGB],
    }


def viewer_html(layout: Layout, times: np.ndarray, positions: np.ndarray,
                robots: Sequence[int], *, boxes: Sequence[dict[str, Any]] = (),
                failures: Sequence[dict[str, Any]] = (), recomputations: Sequence[float] = (),
                title: str = "fleet run") -> str:
    """The page (see the module docstring); ``positions[frame, robot] = (x, y)`` in cell units
    (``x`` the column, ``y`` the row; ``nan`` off the grid), ``times[frame]`` in time units."""
    data = json.dumps(_data(layout, times, positions, robots, boxes, failures, recomputations,
                            title), separators=(",", ":"))
    data = data.replace("</", "<\\/")  # (no "</script>" inside the script element)
    safe_title = (title.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;"))
    return _PAGE.replace("@TITLE@", safe_title).replace("@DATA@", data)


_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>@TITLE@</title>
<style>
body{font-family:sans-serif;margin:1em}#bar{display:flex;gap:.6em;align-items:center;margin:.4em 0}
#slider{flex:1}#time{font-variant-numeric:tabular-nums;min-width:9em}canvas{display:block}
#legend{font-size:.85em;color:#444}
</style></head><body>
<h1 style="font-size:1.2em">@TITLE@</h1>
<canvas id="map"></canvas>
<div id="bar"><button id="play">play</button><input id="slider" type="range" min="0" value="0">
<span id="time"></span></div>
<canvas id="timeline" height="18"></canvas>
<p id="legend">Light cells: aisles; dark: shelves; brown: walls. The band above the map: robots
entering from the waiting area; below: leaving to delivery. Robots: number and own colour; grey with a red cross: failed; black ring: rescue
robot. Red square: a fallen box. Timeline: recomputations (blue), boxes falling (red), failures
(black).</p>
<pre id="probe" hidden></pre>
<script type="application/json" id="data">@DATA@</script>
<script>
"use strict";
const D = JSON.parse(document.getElementById("data").textContent);
const cell = Math.max(4, Math.min(40, Math.floor(Math.min(1100 / D.cols, 700 / (D.rows + 2)))));
const map = document.getElementById("map"), ctx = map.getContext("2d");
// One row above the map for robots entering from the waiting area, one below for delivery.
const band = cell;
map.width = D.cols * cell; map.height = (D.rows + 2) * cell;
document.getElementById("bar").style.width = map.width + "px";
const KIND = D.colours;  // aisle, shelf, wall: as in layout.png and fleet show
const base = document.createElement("canvas"); base.width = map.width; base.height = map.height;
const b = base.getContext("2d");
b.fillStyle = "#e8eef8"; b.fillRect(0, 0, map.width, band);
b.fillRect(0, band + D.rows * cell, map.width, cell);
b.translate(0, band);
for (let i = 0; i < D.kinds.length; i++) {
  const r = Math.floor(i / D.cols), c = i % D.cols;
  b.fillStyle = KIND[D.kinds[i]] || "#f4f4f4"; b.fillRect(c * cell, r * cell, cell, cell);
  if (cell >= 8) { b.strokeStyle = "#d0d0d0"; b.strokeRect(c * cell + .5, r * cell + .5, cell - 1, cell - 1); }
}
const failedAt = new Map(D.failures.map(f => [f.robot, f.time]));
const rescuers = new Set(D.rescuers);
function colour(k) { return "hsl(" + ((k * 137.508) % 360).toFixed(1) + ",70%,42%)"; }
function frameAt(t) {  // the last frame at or before t
  let lo = 0, hi = D.times.length - 1;
  while (lo < hi) { const m = (lo + hi + 1) >> 1; if (D.times[m] <= t) lo = m; else hi = m - 1; }
  return lo;
}
function draw(f) {
  const t = D.times.length ? D.times[f] : 0;
  ctx.drawImage(base, 0, 0);
  const shown = {robots: 0, boxes: []};
  for (const bx of D.boxes) {
    if (bx.fell <= t && (bx.cleared === null || t < bx.cleared)) {
      const r = Math.floor((bx.cell - 1) / D.cols), c = (bx.cell - 1) % D.cols;
      ctx.fillStyle = "#d62728"; ctx.fillRect(c * cell + cell * .1, band + r * cell + cell * .1, cell * .8, cell * .8);
      shown.boxes.push(bx.cell);
    }
  }
  const row = D.frames[f] || [];
  for (let k = 0; k < D.robots.length; k++) {
    const x = row[2 * k], y = row[2 * k + 1];
    if (x === null || x === undefined) continue;
    const id = D.robots[k], cx = (x + .5) * cell, cy = band + (y + .5) * cell, rad = cell * .38;
    const failed = failedAt.has(id) && failedAt.get(id) <= t;
    ctx.beginPath(); ctx.arc(cx, cy, rad, 0, 2 * Math.PI);
    ctx.fillStyle = failed ? "#9a9a9a" : colour(k); ctx.fill();
    if (rescuers.has(id)) { ctx.lineWidth = Math.max(1.5, cell * .08); ctx.strokeStyle = "#000"; ctx.stroke(); }
    if (failed) {
      ctx.strokeStyle = "#e00000"; ctx.lineWidth = Math.max(1, cell * .07); ctx.beginPath();
      ctx.moveTo(cx - rad, cy - rad); ctx.lineTo(cx + rad, cy + rad);
      ctx.moveTo(cx + rad, cy - rad); ctx.lineTo(cx - rad, cy + rad); ctx.stroke();
    }
    if (cell >= 14) {
      ctx.fillStyle = "#fff"; ctx.font = Math.floor(cell * .42) + "px sans-serif";
      ctx.textAlign = "center"; ctx.textBaseline = "middle"; ctx.fillText(String(id), cx, cy);
    }
    shown.robots++;
  }
  document.getElementById("time").textContent = "t = " + t.toFixed(1) + " / " +
    (D.times.length ? D.times[D.times.length - 1].toFixed(1) : "0");
  return shown;
}
const slider = document.getElementById("slider");
slider.max = Math.max(0, D.times.length - 1);
slider.addEventListener("input", () => draw(+slider.value));
const tl = document.getElementById("timeline"); tl.width = Math.max(map.width, 300);
(function timeline() {
  const g = tl.getContext("2d"), end = D.times.length ? D.times[D.times.length - 1] || 1 : 1;
  g.fillStyle = "#eee"; g.fillRect(0, 0, tl.width, tl.height);
  const mark = (t, col, h) => { g.fillStyle = col; g.fillRect(Math.round(t / end * (tl.width - 2)), 0, 2, h); };
  D.recomputations.forEach(t => mark(t, "#1f77b4", tl.height));
  D.boxes.forEach(bx => mark(bx.fell, "#d62728", tl.height));
  D.failures.forEach(f => mark(f.time, "#000", tl.height));
})();
let timer = null;
document.getElementById("play").addEventListener("click", e => {
  if (timer) { clearInterval(timer); timer = null; e.target.textContent = "play"; return; }
  e.target.textContent = "pause";
  timer = setInterval(() => {
    if (+slider.value >= +slider.max) { clearInterval(timer); timer = null; e.target.textContent = "play"; return; }
    slider.value = +slider.value + 1; draw(+slider.value);
  }, 40);
});
draw(0);
function pixel(c) {  // the colour near the top left corner of cell c
  const r = Math.floor((c - 1) / D.cols), k = (c - 1) % D.cols;  // (inside a box, off a robot)
  return Array.from(ctx.getImageData(Math.floor((k + .2) * cell), band + Math.floor((r + .2) * cell), 1, 1).data);
}
if (location.hash === "#selftest") {
  const out = {cell: cell, frames: D.times.length, robots: D.robots.length};
  out.first = draw(0);
  const mid = D.times.length >> 1;
  slider.value = mid; slider.dispatchEvent(new Event("input"));
  out.mid = {frame: mid, time: D.times[mid], shown: draw(mid), slider: +slider.value};
  // Robots on the map both at the middle frame and a few frames on, that are elsewhere then.
  const on = Math.min(D.times.length - 1, mid + 5), moved = [];
  for (let k = 0; k < D.robots.length; k++) {
    const a = D.frames[mid][2 * k], bb = D.frames[on][2 * k];
    if (a !== null && bb !== null && (a !== bb || D.frames[mid][2 * k + 1] !== D.frames[on][2 * k + 1])) moved.push(D.robots[k]);
  }
  out.moved = moved.length;
  out.later = {frame: on, shown: draw(on)};
  out.boxes = D.boxes.map(bx => {
    const before = frameAt(bx.fell - 1e-6);
    let after = before; while (after < D.times.length && D.times[after] < bx.fell) after++;
    const r = {cell: bx.cell, fell: bx.fell};
    if (D.times[before] < bx.fell) { draw(before); r.before = {time: D.times[before], pixel: pixel(bx.cell)}; }
    if (after < D.times.length) { draw(after); r.after = {time: D.times[after], pixel: pixel(bx.cell)}; }
    return r;
  });
  out.failures = D.failures.map(fl => {  // the failed robot drawn just after its failure
    let f = 0; while (f < D.times.length - 1 && D.times[f] <= fl.time) f++;
    const k = D.robots.indexOf(fl.robot), x = D.frames[f][2 * k], y = D.frames[f][2 * k + 1];
    const r = {robot: fl.robot, time: D.times[f]};
    if (x !== null && x !== undefined) {
      draw(f);
      r.centre = Array.from(ctx.getImageData(Math.floor((x + .5) * cell), band + Math.floor((y + .5) * cell), 1, 1).data);
    }
    return r;
  });
  draw(0);
  const p = document.getElementById("probe"); p.textContent = JSON.stringify(out); p.hidden = false;
}
</script></body></html>
"""
