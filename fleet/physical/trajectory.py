"""Trajectory checker: physical safety measured on the robots' positions over a whole run.

Independent of the supervisor: it looks only at the executed moves (times, start points,
waypoints) and the dynamics. It samples every robot's exact position (closed form of the
point-mass model; numerical integration under input saturation) and reports the smallest
distance between two robots on the grid, the pairs that came closer than a safety distance
(collisions), and cell-order violations: two robots holding one cell at once, where a robot holds
a cell from the start of its move into it until the report of its move out of it.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from fleet.physical.dynamics import SAFE_SEPARATION, PointMass, integrate
from fleet.physical.executor import Move
from fleet.types import Cell, RobotId

__all__ = ["TrajectoryReport", "sample_positions", "check_trajectories"]


@dataclass
class TrajectoryReport:
    """Outcome of :func:`check_trajectories`."""

    min_separation: float
    min_pair: tuple[RobotId, RobotId] | None
    collisions: int
    cell_order_violations: int
    samples: int
    details: list[str] = field(default_factory=list)


def _saturated_samples(pm: PointMass, mv: Move, ts: np.ndarray) -> np.ndarray:
    """Positions of ``mv``'s robot at ``ts`` under input saturation (integrated); without it
    :func:`_sample_moves` samples many moves at once in closed form."""
    x0, x1 = np.array(mv.x0), np.array(mv.x1)
    tau = np.clip(ts - mv.start, 0.0, mv.duration) * mv.speed
    times, traj, _ = integrate(pm, (x0 - x1)[None], np.zeros((1, 2)), dt=0.002)
    return x1 + np.stack([np.interp(tau, times, traj[:, 0, k]) for k in (0, 1)], axis=1)


def _at(times: list[float], t: float, right: bool = False) -> int:
    """Index of the first sample at or after ``t`` (after, with ``right``)."""
    return bisect.bisect_right(times, t) if right else bisect.bisect_left(times, t)


def _end(pm: PointMass, mv: Move) -> np.ndarray:
    """Where ``mv`` leaves its robot: the closed form at the report (scalar maths, it runs once
    per move), or the integrated trajectory's end under saturation."""
    if pm.u_max is not None:
        return _saturated_samples(pm, mv, np.array([mv.report]))[0]
    tau = mv.duration * mv.speed
    fx, fy = math.exp(-pm.gain[0] * tau), math.exp(-pm.gain[1] * tau)
    return np.array((mv.x1[0] + fx * (mv.x0[0] - mv.x1[0]), mv.x1[1] + fy * (mv.x0[1] - mv.x1[1])))


def _group(
    moves: Sequence[Move], robots: Sequence[RobotId]
) -> dict[RobotId, tuple[list[Move], list[float]]]:
    """Each robot's moves in time order, with their report times (for bisection)."""
    by_robot: dict[RobotId, list[Move]] = {r: [] for r in robots}
    for mv in moves:
        by_robot[mv.robot].append(mv)
    out = {}
    for r, mvs in by_robot.items():
        mvs.sort(key=lambda m: m.start)
        out[r] = (mvs, [m.report for m in mvs])
    return out


def sample_positions(
    moves: Sequence[Move],
    pm: PointMass,
    robots: Sequence[RobotId],
    *,
    t_end: float,
    dt: float = 0.02,
    initial: Mapping[RobotId, tuple[float, float]] | None = None,
    delivery: Cell,
    removed: Mapping[RobotId, float] | None = None,
    t_start: float = 0.0,
    grouped: dict[RobotId, tuple[list[Move], list[float]]] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(T, n, 2)`` at times ``t_start, t_start + dt, ...`` up to ``t_end`` (NaN while
    a robot is off the grid).

    A robot is off the grid before its first move out of the waiting area and after its move to
    delivery is reported. ``initial`` gives the positions of robots that start on the grid;
    ``removed`` the times at which robots leave the plane otherwise (a failed robot picked up by
    its rescuer).
    """
    times = np.arange(t_start, t_end + dt / 2, dt)
    tl = times.tolist()
    out = np.full((len(times), len(robots), 2), np.nan)
    col = {r: k for k, r in enumerate(robots)}
    groups = grouped if grouped is not None else _group(moves, robots)
    closed = pm.u_max is None
    segments: list[tuple[int, int, int, Move]] = []
    gone: list[tuple[int, int]] = []
    for r, (mvs, reports) in groups.items():
        k = col[r]
        here: np.ndarray | None = None
        t_here = 0.0
        if initial and r in initial:
            here = np.array(initial[r])
        first = bisect.bisect_left(reports, t_start)
        if first > 0:  # before the window only where the robot ended up matters
            prev = mvs[first - 1]
            here = None if prev.dst == delivery else _end(pm, prev)
            t_here = prev.report
        for mv in mvs[first:]:
            if mv.start > t_end:
                break
            if here is not None:
                out[_at(tl, t_here) : _at(tl, mv.start), k] = here
            a, b = _at(tl, mv.start), _at(tl, mv.report, right=True)
            if b > a:
                if closed:
                    segments.append((k, a, b, mv))  # sampled below, all at once
                else:
                    out[a:b, k] = _saturated_samples(pm, mv, times[a:b])
            here = None if mv.dst == delivery else _end(pm, mv)
            t_here = mv.report
        if here is not None:
            out[_at(tl, t_here) :, k] = here
        if removed and r in removed:
            gone.append((k, _at(tl, removed[r])))
    if segments:
        _sample_moves(pm, times, out, segments)
    for k, a in gone:
        out[a:, k] = np.nan
    return times, out


def _sample_moves(pm: PointMass, times: np.ndarray, out: np.ndarray,
                  segments: list[tuple[int, int, int, Move]]) -> None:
    """Positions in closed form of many moves at once: ``out[a:b, k]`` for each
    ``(k, a, b, move)``."""
    k = np.array([s[0] for s in segments], dtype=np.int64)
    a = np.array([s[1] for s in segments], dtype=np.int64)
    n = np.array([s[2] - s[1] for s in segments], dtype=np.int64)
    mv = [s[3] for s in segments]
    x0 = np.array([m.x0 for m in mv], dtype=float)
    x1 = np.array([m.x1 for m in mv], dtype=float)
    start = np.array([m.start for m in mv], dtype=float)
    dur = np.array([m.report - m.start for m in mv], dtype=float)
    speed = np.array([m.speed for m in mv], dtype=float)
    seg = np.repeat(np.arange(len(segments)), n)
    row = np.repeat(a, n) + (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n))
    tau = np.minimum(np.maximum(times[row] - start[seg], 0.0), dur[seg]) * speed[seg]
    f = np.exp(-pm.F[None, :] * tau[:, None])
    out[row, k[seg]] = x1[seg] + f * (x0[seg] - x1[seg])


WINDOW_SAMPLES = 512
"""Samples per window of :func:`check_trajectories`: a shorter window has fewer robots within
one cell of each other to compare (:func:`_window_pairs`)."""

_PAIR_SAMPLES = 2_000_000
"""Samples x pairs compared at once (about 100 MB of positions and distances)."""


def _window_pairs(
    grouped: dict[RobotId, tuple[list[Move], list[float]]],
    col: Mapping[RobotId, int],
    a0: float,
    a1: float,
    initial_cells: Mapping[RobotId, Cell] | None,
    delivery: Cell,
    width: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of robots (column indices) to sample in the window ``[a0, a1]``.

    A robot's cells in the window are the one it stands in at ``a0`` and those of its moves that
    overlap the window. Each robot stays within the stop distance d of the segments between its
    cells' centres, so two robots whose window cells are never within one cell of each other
    stay at least 1 - 2d apart there and are not sampled. Without the grid width (``width`` 0)
    every pair of robots present in the window is sampled.
    """
    cells: dict[int, set[Cell]] = {}
    for r, (mvs, reports) in grouped.items():
        here: set[Cell] = set()
        first = bisect.bisect_left(reports, a0)
        if first > 0:
            here.add(mvs[first - 1].dst)
        elif initial_cells and r in initial_cells:
            here.add(initial_cells[r])
        for mv in mvs[first:]:
            if mv.start > a1:
                break
            here.update((mv.src, mv.dst))
        here = {c for c in here if 0 < c < delivery}
        if here:
            cells[col[r]] = here
    present = sorted(cells)
    if not width:
        pairs = [(a, b) for x, a in enumerate(present) for b in present[x + 1 :]]
    else:
        holders: dict[Cell, list[int]] = {}
        for k, cs in cells.items():
            for c in cs:
                holders.setdefault(c, []).append(k)
        found: set[tuple[int, int]] = set()
        for k, cs in cells.items():
            for c in cs:
                x = (c - 1) % width
                for dx in (-1, 0, 1):
                    if not 0 <= x + dx < width:
                        continue
                    for dy in (-width, 0, width):
                        for j in holders.get(c + dx + dy, ()):
                            if j > k:
                                found.add((k, j))
        pairs = sorted(found)
    ci = np.array([a for a, _ in pairs], dtype=int)
    cj = np.array([b for _, b in pairs], dtype=int)
    return ci, cj


def check_trajectories(
    moves: Sequence[Move],
    pm: PointMass,
    robots: Sequence[RobotId],
    *,
    t_end: float,
    delivery: Cell,
    dt: float = 0.02,
    safety: float = SAFE_SEPARATION,
    initial: Mapping[RobotId, tuple[float, float]] | None = None,
    initial_cells: Mapping[RobotId, Cell] | None = None,
    removed: Mapping[RobotId, float] | None = None,
    cols: int | None = None,
) -> TrajectoryReport:
    """Smallest separation, collisions (pairs closer than ``safety``) and cell-order violations.

    Robots in the shared waiting area and delivery are off the plane and not compared; a robot
    moving in from the waiting area or out to delivery is. The run is checked in windows of
    :data:`WINDOW_SAMPLES` samples; in each, pairs of robots whose cells never come within one
    cell of each other are not sampled (:func:`_window_pairs`), which needs the grid width
    ``cols`` (without it every pair present is sampled), and pairs are compared in slices, so
    memory stays bounded.
    """
    best, pair = math.inf, None
    window = WINDOW_SAMPLES * dt
    grouped = _group(moves, robots)
    close: set[tuple[int, int]] = set()
    col = {r: k for k, r in enumerate(robots)}
    width = cols or 0
    samples = 0
    a0 = 0.0
    while a0 <= t_end:
        a1 = min(t_end, a0 + window)
        ci, cj = _window_pairs(grouped, col, a0, a1, initial_cells, delivery, width)
        if len(ci):
            # Only the robots of some pair are sampled, in columns of their own.
            used = np.unique(np.concatenate([ci, cj]))
            sub = [robots[k] for k in used.tolist()]
            _, chunk = sample_positions(
                moves, pm, sub, t_end=a1, dt=dt, initial=initial, delivery=delivery,
                removed=removed, t_start=a0, grouped={r: grouped[r] for r in sub},
            )
            ci, cj = np.searchsorted(used, ci), np.searchsorted(used, cj)
            samples += len(chunk)
            # Pairs in slices, so that memory stays bounded whatever the fleet size.
            step = max(1, _PAIR_SAMPLES // max(len(chunk), 1))
            for lo in range(0, len(ci), step):
                pi, pj = ci[lo : lo + step], cj[lo : lo + step]
                diff = chunk[:, pi, :] - chunk[:, pj, :]
                d = np.hypot(diff[..., 0], diff[..., 1])
                d = np.where(np.isnan(d), np.inf, d)
                m = float(d.min())
                if m < best:
                    best = m
                    q = int(np.argmin(d.min(axis=0)))
                    pair = (sub[pi[q]], sub[pj[q]])
                for hit in np.flatnonzero((d < safety).any(axis=0)).tolist():
                    close.add((col[sub[pi[hit]]], col[sub[pj[hit]]]))
        a0 = a1 + dt
    details = [f"robots {robots[i]} and {robots[j]} closer than {safety}" for i, j in sorted(close)]
    # Cell holding intervals.
    # A robot holds a cell from the start of the move into it to the report of the move out;
    # a robot following another into the cell it leaves in the same round (Move.follows) may
    # start with that move, no earlier (its distance is measured above).
    holds: dict[Cell, list[tuple[float, float, float, bool, RobotId]]] = {}
    entered: dict[RobotId, tuple[Cell, float, bool]] = {}
    for r, c in (initial_cells or {}).items():
        if 0 < c < delivery:
            entered[r] = (c, 0.0, False)
    for mv in sorted(moves, key=lambda m: (m.start, m.position)):
        if mv.robot in entered and entered[mv.robot][0] == mv.src:
            c, t_in, follows = entered.pop(mv.robot)
            holds.setdefault(c, []).append((t_in, mv.start, mv.report, follows, mv.robot))
        if 0 < mv.dst < delivery:
            entered[mv.robot] = (mv.dst, mv.start, mv.follows)
    end = max(t_end, 0.0) + 1.0
    for r, (c, t_in, follows) in entered.items():
        out = removed.get(r, end) if removed else end
        holds.setdefault(c, []).append((t_in, out, out, follows, r))
    violations = 0
    for c, iv in holds.items():
        iv.sort()
        for (_a0, leave, a1, _, ra), (b0, _, _, follows, rb) in zip(iv, iv[1:], strict=False):
            if b0 < (leave if follows else a1) - 1e-9:
                violations += 1
                details.append(f"cell {c}: robot {rb} entered at {b0:.3f} before {ra} left at "
                               f"{a1:.3f}" + (f" (or started leaving at {leave:.3f})" if follows else ""))
    return TrajectoryReport(best, pair, len(close), violations, samples, details)
