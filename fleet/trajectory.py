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

from fleet.dynamics import PointMass, integrate
from fleet.executor import Move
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


def _move_samples(pm: PointMass, mv: Move, ts: np.ndarray) -> np.ndarray:
    x0, x1 = np.array(mv.x0), np.array(mv.x1)
    tau = np.clip(ts - mv.start, 0.0, mv.duration) * mv.speed
    if pm.u_max is None:
        return x1 + np.exp(-pm.F * tau[:, None]) * (x0 - x1)
    times, traj, _ = integrate(pm, (x0 - x1)[None], np.zeros((1, 2)), dt=0.002)
    return x1 + np.stack([np.interp(tau, times, traj[:, 0, k]) for k in (0, 1)], axis=1)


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
    out = np.full((len(times), len(robots), 2), np.nan)
    col = {r: k for k, r in enumerate(robots)}
    groups = grouped if grouped is not None else _group(moves, robots)
    for r, (mvs, reports) in groups.items():
        k = col[r]
        here: np.ndarray | None = None
        t_here = 0.0
        if initial and r in initial:
            here = np.array(initial[r])
        first = bisect.bisect_left(reports, t_start)
        if first > 0:  # before the window only where the robot ended up matters
            prev = mvs[first - 1]
            here = None if prev.dst == delivery else _move_samples(
                pm, prev, np.array([prev.report]))[0]
            t_here = prev.report
        for mv in mvs[first:]:
            if mv.start > t_end:
                break
            if here is not None:
                idle = (times >= t_here) & (times < mv.start)
                out[idle, k] = here
            seg = (times >= mv.start) & (times <= mv.report)
            if seg.any():
                out[seg, k] = _move_samples(pm, mv, times[seg])
            here = None if mv.dst == delivery else _move_samples(pm, mv, np.array([mv.report]))[0]
            t_here = mv.report
        if here is not None:
            out[times >= t_here, k] = here
        if removed and r in removed:
            out[times >= removed[r], k] = np.nan
    return times, out


def check_trajectories(
    moves: Sequence[Move],
    pm: PointMass,
    robots: Sequence[RobotId],
    *,
    t_end: float,
    delivery: Cell,
    dt: float = 0.02,
    safety: float = 0.5,
    initial: Mapping[RobotId, tuple[float, float]] | None = None,
    initial_cells: Mapping[RobotId, Cell] | None = None,
    removed: Mapping[RobotId, float] | None = None,
    cols: int | None = None,
) -> TrajectoryReport:
    """Smallest separation, collisions (pairs closer than ``safety``) and cell-order violations.

    Robots in the shared waiting area and delivery are off the plane and not compared; a robot
    moving in from the waiting area or out to delivery is. Pairs of robots whose routes never come
    within one cell of each other are not sampled: each robot stays within the stop distance d
    of the segments between its cells' centres, so such a pair is always at least 1 - 2d apart.
    That pre-selection needs the grid width ``cols``; without it every pair is sampled.
    """
    best, pair = math.inf, None
    window = 4096 * dt
    grouped = _group(moves, robots)
    close: set[tuple[int, int]] = set()
    # Only pairs whose routes come within one cell of each other can get closer than 1 - 2d:
    # elsewhere both robots stay within d of segments between cell centres at least 2 apart.
    col = {r: k for k, r in enumerate(robots)}
    visited: dict[int, set[int]] = {k: set() for k in range(len(robots))}
    for mv in moves:
        for c in (mv.src, mv.dst):
            if 0 < c < delivery:
                visited[col[mv.robot]].add(c)
    for r, c in (initial_cells or {}).items():
        if r in col and 0 < c < delivery:
            visited[col[r]].add(c)
    width = cols or 0

    def near(c: int) -> set[int]:
        x = (c - 1) % width
        return {c + dx + dy * width for dx in (-1, 0, 1) for dy in (-1, 0, 1)
                if 0 <= x + dx < width}

    cand_i, cand_j = [], []
    n = len(robots)
    halo = {k: set().union(*(near(c) for c in cells)) if cells and width else set()
            for k, cells in visited.items()}
    for a in range(n):
        for b in range(a + 1, n):
            if not width or halo[a] & visited[b]:
                cand_i.append(a)
                cand_j.append(b)
    ci, cj = np.array(cand_i, dtype=int), np.array(cand_j, dtype=int)
    samples = 0
    a0 = 0.0
    while len(ci) and a0 <= t_end:
        a1 = min(t_end, a0 + window)
        _, chunk = sample_positions(
            moves, pm, robots, t_end=a1, dt=dt, initial=initial, delivery=delivery,
            removed=removed, t_start=a0, grouped=grouped,
        )
        samples += len(chunk)
        a0 = a1 + dt
        diff = chunk[:, ci, :] - chunk[:, cj, :]
        d = np.hypot(diff[..., 0], diff[..., 1])
        d = np.where(np.isnan(d), np.inf, d)
        m = float(d.min())
        if m < best:
            best = m
            q = int(np.argmin(d.min(axis=0)))
            pair = (robots[ci[q]], robots[cj[q]])
        for hit in np.flatnonzero((d < safety).any(axis=0)).tolist():
            close.add((int(ci[hit]), int(cj[hit])))
    details = [f"robots {robots[i]} and {robots[j]} closer than {safety}" for i, j in sorted(close)]
    # Cell holding intervals.
    holds: dict[Cell, list[tuple[float, float, RobotId]]] = {}
    entered: dict[RobotId, tuple[Cell, float]] = {}
    for r, c in (initial_cells or {}).items():
        if 0 < c < delivery:
            entered[r] = (c, 0.0)
    for mv in sorted(moves, key=lambda m: (m.start, m.index)):
        if mv.robot in entered and entered[mv.robot][0] == mv.src:
            c, t_in = entered.pop(mv.robot)
            holds.setdefault(c, []).append((t_in, mv.report, mv.robot))
        if 0 < mv.dst < delivery:
            entered[mv.robot] = (mv.dst, mv.start)
    end = max(t_end, 0.0) + 1.0
    for r, (c, t_in) in entered.items():
        holds.setdefault(c, []).append((t_in, removed.get(r, end) if removed else end, r))
    violations = 0
    for c, iv in holds.items():
        iv.sort()
        for (_a0, a1, ra), (b0, _, rb) in zip(iv, iv[1:], strict=False):
            if b0 < a1 - 1e-9:
                violations += 1
                details.append(f"cell {c}: robot {rb} entered at {b0:.3f} before {ra} left at {a1:.3f}")
    return TrajectoryReport(best, pair, len(close), violations, samples, details)
