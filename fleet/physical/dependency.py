"""The dependency policy's schedule, computed incrementally from the schedule it replaces.

Under the dependency policy (:mod:`fleet.physical.executor`) a move is commanded when two earlier
plan events allow it: its robot's previous move has reported (its *robot predecessor*), and the
last move before it in the plan that leaves its target cell (its *lead*) has reported, or has
started if the robot may follow it (:func:`~fleet.physical.moves.can_follow`). Its times are a
function of those two moves' times, where its robot stands, its speed and its delay; so the
schedule is a longest-path computation over a graph in which each move has at most two
predecessors, both earlier in the plan.

A change replans a fleet whose robots mostly keep their moves (a 1,000-robot plan has about
50,000 of them, a change adds a few thousand). Here a kept robot's moves (``previous``) keep
their times unless one of their two predecessors changed; so the graph is built with numpy
(leads by a sort of the cells' entries and exits), every kept move whose lead is no longer
the move it waited for is marked, and only the marked moves, the new robots' moves and the
moves downstream of a move whose times changed are recomputed, in plan order. The result is
the schedule a pass over the whole plan gives, move for move.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from operator import itemgetter

import numpy as np

from fleet.errors import ScenarioError
from fleet.models.layout import Layout
from fleet.physical.moves import Move, Point, Timing, Waypoints, can_follow, waypoint
from fleet.supervision.supervisor import Supervisor
from fleet.types import Cell, RobotId

__all__ = ["COLUMNS", "Reusable", "Schedule", "cell_leads", "dependency_schedule"]

COLUMNS = ("event", "src", "dst", "command", "start", "report", "lead_robot", "lead_report",
           "speed", "follows", "after")
"""The fields of :class:`~fleet.physical.moves.Move` a schedule also keeps as columns."""
_FIELD = {f: itemgetter(Move._fields.index(f)) for f in COLUMNS}
_EVENT = _FIELD["event"]
_DTYPE = {f: np.int64 if f in {"event", "src", "dst", "lead_robot", "after"} else
          bool if f == "follows" else float for f in COLUMNS}


def _columns(moves: Sequence[Move]) -> dict[str, np.ndarray]:
    """:data:`COLUMNS` of ``moves`` as arrays."""
    return {f: np.fromiter(map(_FIELD[f], moves), dtype=_DTYPE[f], count=len(moves))
            for f in COLUMNS}


class Schedule(list[Move]):
    """A schedule's moves in plan order (a list), with :data:`COLUMNS` of them as arrays, in
    the same order, for the schedule that replaces it."""

    __slots__ = ("columns",)

    def __init__(self, moves: Sequence[Move], columns: dict[str, np.ndarray] | None = None):
        super().__init__(moves)
        self.columns = columns if columns is not None else _columns(moves)


class Reusable(Mapping[RobotId, list[Move]]):
    """Each robot's moves not yet commanded in a schedule (robot -> moves), and where they are
    in it, so that the schedule replacing it reads their fields off its columns.

    Parameters
    ----------
    moves
        Robot -> its moves not yet commanded, in plan order.
    at
        Robot -> their positions in ``schedule`` (an integer array).
    schedule
        The schedule they come from.
    """

    def __init__(self, moves: dict[RobotId, list[Move]], at: dict[RobotId, np.ndarray],
                 schedule: Schedule) -> None:
        self.moves, self.at, self.schedule = moves, at, schedule

    def __getitem__(self, r: RobotId) -> list[Move]:
        return self.moves[r]

    def __iter__(self) -> Iterator[RobotId]:
        return iter(self.moves)

    def __len__(self) -> int:
        return len(self.moves)

    def only(self, robots: set[RobotId] | frozenset[RobotId]) -> Reusable:
        """The same for these robots only."""
        return Reusable({r: v for r, v in self.moves.items() if r in robots},
                        {r: v for r, v in self.at.items() if r in robots}, self.schedule)


def cell_leads(src: np.ndarray, dst: np.ndarray, delivery: int) -> np.ndarray:
    """For each plan position, the last earlier position whose move leaves its target cell
    (-1: none, or the target is off the grid)."""
    n = len(src)
    pos = np.arange(n, dtype=np.int64)
    out = np.full(n, -1, dtype=np.int64)
    leave = (src > 0) & (src < delivery)
    enter = (dst > 0) & (dst < delivery)
    cell = np.concatenate([src[leave], dst[enter]])
    if not len(cell):
        return out
    where = np.concatenate([pos[leave], pos[enter]])
    # An exit's value is its position; an entry's is -1. Sorted by cell, then position (a
    # move never leaves and enters one cell), a running maximum within each cell gives each
    # entry the last exit before it.
    value = np.concatenate([pos[leave], np.full(int(enter.sum()), -1, dtype=np.int64)])
    k = np.lexsort((where, cell))
    cell, where, value = cell[k], where[k], value[k]
    group = np.cumsum(np.r_[0, (cell[1:] != cell[:-1]).astype(np.int64)])
    shift = group * (n + 1)
    best = np.maximum.accumulate(value + 1 + shift) - shift - 1
    is_entry = value < 0
    out[where[is_entry]] = best[is_entry]
    return out


def dependency_schedule(
    sup: Supervisor,
    layout: Layout,
    timing: Timing,
    t0: float,
    positions: Mapping[RobotId, Point],
    speed: Mapping[RobotId, float],
    delay: Callable[[RobotId, int], float] | None,
    busy: Mapping[RobotId, float],
    vacate: Mapping[Cell, Move],
    previous: Mapping[RobotId, Sequence[Move]],
) -> Schedule:
    """Every move of ``sup``'s plan under the dependency policy (see
    :func:`fleet.physical.executor.schedule` for the arguments; ``delay`` ``None``: no
    delays); a move of ``previous`` whose predecessors and start are unchanged is reused as it
    is."""
    models, plan = sup.models, sup.plan
    n = len(plan)
    delivery = layout.delivery
    ev = np.array(plan, dtype=np.int64)
    ids = np.array([m.robot for m in models], dtype=np.int64)
    rank = np.argsort(ids, kind="stable")
    at_id = np.searchsorted(ids[rank], ev // 10) if len(ids) else np.zeros(n, dtype=np.int64)
    known = at_id < len(ids)
    known[known] = ids[rank][at_id[known]] == (ev // 10)[known]
    if not known.all():
        bad = plan[int(np.argmin(known))]
        raise ScenarioError(f"event {bad} is not defined for robot {bad // 10} at its state")
    owner = rank[at_id] if n else np.zeros(0, dtype=np.int64)
    owner_l = owner.tolist()
    # Each robot's positions in plan order; its predecessor and successor; its move numbers.
    order = np.argsort(owner, kind="stable")
    grouped = owner[order]
    bounds = np.searchsorted(grouped, np.arange(len(models) + 1)).tolist()
    same = grouped[1:] == grouped[:-1]
    prev_a = np.full(n, -1, dtype=np.int64)
    nxt_a = np.full(n, -1, dtype=np.int64)
    prev_a[order[1:][same]] = order[:-1][same]
    nxt_a[order[:-1][same]] = order[1:][same]
    nth_a = np.empty(n, dtype=np.int64)
    nth_a[order] = np.arange(n) - np.asarray(bounds[:-1], dtype=np.int64)[grouped]
    src = np.zeros(n, dtype=np.int64)
    dst = np.zeros(n, dtype=np.int64)
    after = [0] * n  # local state reached (new moves)
    kept_at: list[np.ndarray] = []  # positions of kept robots' moves ...
    kept_moves: list[Move] = []  # ... and those moves, in the same order
    old_at: list[np.ndarray] = []  # ... and their positions in the old schedule
    reusable = previous if isinstance(previous, Reusable) else None
    columns = reusable.schedule.columns if reusable is not None else None
    # Robots whose moves left in the old schedule begin with this plan's events for them
    # (checked at once off the old columns, or per robot off the moves).
    candidates: list[int] = []
    for i, m in enumerate(models):
        lo, hi = bounds[i], bounds[i + 1]
        olds = previous.get(m.robot)
        if lo < hi and olds is not None and len(olds) >= hi - lo and (
                olds[0].src == m.cells[sup.initial[i]]):
            candidates.append(i)
    reused = set(candidates)
    if candidates and reusable is not None and columns is not None:
        mine = [reusable.at[models[i].robot][: bounds[i + 1] - bounds[i]] for i in candidates]
        new_at = order[np.concatenate([np.arange(bounds[i], bounds[i + 1]) for i in candidates])]
        equal = columns["event"][np.concatenate(mine)] == ev[new_at]
        sizes = np.array([bounds[i + 1] - bounds[i] for i in candidates], dtype=np.int64)
        all_equal = np.logical_and.reduceat(equal, np.r_[0, np.cumsum(sizes)[:-1]])
        reused = {i for i, ok in zip(candidates, all_equal.tolist(), strict=True) if ok}
        old_at = [a for a, ok in zip(mine, all_equal.tolist(), strict=True) if ok]
    for i, m in enumerate(models):
        lo, hi = bounds[i], bounds[i + 1]
        if lo == hi:
            continue
        where = order[lo:hi]
        here = m.cells[sup.initial[i]]
        if i in reused:
            olds = previous[m.robot]
            if columns is not None or (
                    list(map(_EVENT, olds[: hi - lo])) == ev[where].tolist()):
                kept_at.append(where)
                kept_moves.extend(olds[: hi - lo])
                continue
        events = ev[where].tolist()
        s = sup.initial[i]
        cells = [here]
        for p, e in zip(where.tolist(), events, strict=True):
            t = m.after_or_none(s, e)
            if t is None:
                raise ScenarioError(f"event {e} is not defined for robot {e // 10} at its state")
            after[p] = s = t
            cells.append(m.cells[t])
        src[where] = cells[:-1]
        dst[where] = cells[1:]
    if kept_moves:
        at = np.concatenate(kept_at)
        # The kept moves' fields: off the old schedule's columns, or off the moves.
        if columns is not None:
            old_pos = np.concatenate(old_at)
            col = {f: columns[f][old_pos] for f in COLUMNS}
        else:
            col = _columns(kept_moves)
        src[at], dst[at] = col["src"], col["dst"]
    lead = cell_leads(src, dst, delivery)
    # Followers of each exit (the entries whose lead it is), as slices of one sorted array.
    entries = np.flatnonzero(lead >= 0)
    entries = entries[np.argsort(lead[entries], kind="stable")]
    fol_at = np.searchsorted(lead[entries], np.arange(n + 1)).tolist()
    entries_l = entries.tolist()
    kept = np.zeros(n, dtype=bool)
    spd = {m.robot: float(speed.get(m.robot, 1.0)) for m in models}
    todo = np.ones(n, dtype=bool)
    placed = np.full(n, None, dtype=object)
    if kept_moves:
        placed[at] = np.fromiter(kept_moves, dtype=object, count=len(kept_moves))
    final: list[Move | None] = placed.tolist()
    if kept_moves:
        kept[at] = True
        todo[at] = False
        # Kept moves that must be looked at again: a robot's first move (what it waits for
        # comes from outside the plan), moves whose lead is not the move they waited for, and
        # moves whose delay or speed is not the one they had. (``col`` is in the order of
        # ``at``; ``report`` is wanted by plan position.)
        report = np.empty(n)
        report[at] = col["report"]
        lead_robot_a = col["lead_robot"]
        robot_l = [m.robot for m in models]
        robot_at = np.asarray(robot_l, dtype=np.int64)[owner]
        delays = 0.0 if delay is None else np.array(
            [delay(robot_l[owner_l[p]], k) for p, k in
             zip(at.tolist(), nth_a[at].tolist(), strict=True)])
        want = np.asarray([spd[r] for r in robot_l])[owner]
        q = lead[at]
        has = q >= 0
        qk = np.where(has, q, 0)
        same_lead = has & kept[qk] & (robot_at[qk] == lead_robot_a) & (
            report[qk] == col["lead_report"])
        pa = prev_a[at]
        ready_a = np.where(pa >= 0, report[np.maximum(pa, 0)], -np.inf)
        d = dst[at]
        leaving = np.zeros(delivery + 1, dtype=bool)  # cells that moves under way leave
        leaving[[c for c in vacate if 0 < c < delivery]] = True
        no_lead_same = (~has) & ~leaving[d] & (lead_robot_a < 0) & ~col["follows"] & (
            d > 0) & (d < delivery) & (np.maximum(ready_a, t0) == col["command"])
        clean = (same_lead | no_lead_same) & (pa >= 0) & (
            col["start"] == col["command"] + delays) & (col["speed"] == want[at])
        todo[at[~clean]] = True
    kept_l = kept.tolist()
    prev_l, nxt_l, nth_l = prev_a.tolist(), nxt_a.tolist(), nth_a.tolist()
    lead_l, src_l, dst_l = lead.tolist(), src.tolist(), dst.tolist()

    pm = timing.pm
    followable: dict[tuple[int, float, int, float], bool] = {}
    ways = Waypoints(layout)
    lifted, point = ways.lifted, ways.point

    # Marked positions, visited in plan order; a changed move marks the later moves that
    # depend on it.
    mark = bytearray(todo.astype(np.uint8).tobytes())
    made: list[Move] = []  # moves new or changed (their columns are written at the end) ...
    made_at: list[int] = []  # ... and their positions
    p = mark.find(1)
    while p >= 0:
        e = plan[p]
        r = e // 10
        m = models[owner_l[p]]
        a, b = src_l[p], dst_l[p]
        # What it waits for: its robot's previous move, and the lead's exit of its cell.
        before = final[prev_l[p]] if prev_l[p] >= 0 else None
        if before is None:
            ready = max(t0, busy.get(r, t0))
            x0 = positions.get(r)
            if x0 is None:
                x0 = waypoint(layout, m, a)
        else:
            ready = before.report
            x0 = before.stop if before.stop is not None else before.x1
        by_cell, follows, lead_robot, lead_report = t0, False, -1, 0.0
        if 0 < b < delivery:
            q = lead_l[p]
            lq = final[q] if q >= 0 else vacate.get(b)
            if lq is not None:
                lead_robot, lead_report = lq.robot, lq.report
                by_cell = lq.report
                # (A move under way to delivery is not followed: its robot has left the plan,
                # and with it whether it leaves by a lift.)
                if not (a == 0 and lifted(m, a, b)) and not (lq.dst == delivery and (
                        q < 0 or lifted(models[owner_l[q]], lq.src, lq.dst))):
                    key = (lq.event % 10, lq.speed, e % 10, spd[r])
                    ok = followable.get(key)
                    if ok is None:
                        ok = followable[key] = can_follow(pm, lq, e, spd[r])
                    if ok:
                        by_cell, follows = lq.start, True
        command = max(ready, by_cell)
        start = command + (0.0 if delay is None else delay(r, nth_l[p]))
        old = final[p] if kept_l[p] else None
        if (old is not None and old.command == command and old.start == start
                and old.follows == follows and old.x0 == x0 and old.speed == spd[r]):
            # Unchanged: nothing downstream changes either. Its lead may be another move now
            # (or none: the move it waited for has reported); it is recorded, so that the
            # next schedule compares with the lead these times were checked against.
            if (old.lead_robot, old.lead_report) != (lead_robot, lead_report):
                final[p] = mv = Move._make((*old[:-2], lead_robot, lead_report))
                made.append(mv)
                made_at.append(p)
            p = mark.find(1, p + 1)
            continue
        k = spd[r]
        x1 = point(m, b)
        if lifted(m, a, b):
            dur, stop = timing((0.0, 0.0), (0.0, 1.0), k)[0], x1  # in the lift: a one-cell move
        else:
            dur, stop = timing(x0, x1, k)
        state = old.after if old is not None else after[p]
        final[p] = mv = Move(p, r, e, a, b, command, start, start + dur, x0, x1, k, stop,
                             state, follows, lead_robot, lead_report)
        made.append(mv)
        made_at.append(p)
        for d in (nxt_l[p], *entries_l[fol_at[p] : fol_at[p + 1]]):
            if d >= 0:
                mark[d] = 1  # (always later in the plan than p)
        p = mark.find(1, p + 1)
    out = {f: np.empty(n, dtype=_DTYPE[f]) for f in COLUMNS}
    if kept_moves:
        for f in COLUMNS:
            out[f][at] = col[f]
    if made:
        fresh = _columns(made)
        where_made = np.array(made_at, dtype=np.int64)
        for f in COLUMNS:
            out[f][where_made] = fresh[f]
    return Schedule(final, out)  # type: ignore[arg-type]
