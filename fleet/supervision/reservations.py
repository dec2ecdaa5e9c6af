"""Cells held over rounds by the robots planned so far, and one robot's A* search around them.

The building block of the space-time planners (:mod:`fleet.supervision.spacetime`,
:mod:`fleet.supervision.weave`, :mod:`fleet.supervision.yielding`): a robot planned later may
not be in a cell another holds in that round; it may follow a robot into the cell that robot
leaves in the same round, but a swap or a rotation around a cycle is refused
(:func:`cycle_free`).
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Sequence

import numpy as np

from fleet.models.automaton import RobotModel
from fleet.supervision.walks import find_path

__all__ = ["Reservations", "cycle_free", "plan_robot"]


class Reservations:
    """Cells held over rounds by the robots planned so far.

    ``track[i]`` is robot ``i``'s cell at rounds ``0, 1, ...``; after its last entry the robot is
    delivered (off the grid). :attr:`horizon` is the first round from which no planned robot is
    on the grid.
    """

    def __init__(self, delivery: int) -> None:
        self.delivery = delivery
        self.stride = delivery + 1
        self.occ: dict[int, int] = {}
        self.track: dict[int, list[int]] = {}
        self.horizon = 0

    def reserve(self, i: int, cells: Sequence[int]) -> None:
        d, stride, occ = self.delivery, self.stride, self.occ
        last = 0
        for t, c in enumerate(cells):
            if 0 < c < d:
                occ[t * stride + c] = i
                last = t + 1
        self.track[i] = list(cells)
        self.horizon = max(self.horizon, last)

    def reserve_kept(
        self, robots: Sequence[tuple[int, Sequence[int], int, Sequence[tuple[int, int, int]]]],
    ) -> None:
        """:meth:`reserve` of the tracks of robots that keep their moves, all at once:
        ``(i, cells, start, timed)`` per robot, which starts in local state ``start`` and moves
        at the given rounds (``(round, event, state reached)``; ``cells`` of its automaton's
        states). A kept robot may wait hundreds of rounds, and a 1,000-robot plan keeps about
        a quarter of a million (cell, round) pairs: they are laid out with numpy."""
        if not robots:
            return
        seg_cell: list[int] = []  # each robot's stays: the cell ...
        seg_end: list[int] = []  # ... and the last round in it
        first: list[int] = []  # index of each robot's first stay
        for _, cells, start, timed in robots:
            first.append(len(seg_cell))
            seg_cell.append(cells[start])
            seg_cell += [cells[b] for _, _, b in timed]
            seg_end += [t for t, _, _ in timed]
            # The last stay lasts one round (the track's last entry).
            seg_end.append(timed[-1][0] + 1 if timed else 0)
        end = np.asarray(seg_end, dtype=np.int64)
        since = np.empty_like(end)
        since[0] = 0
        since[1:] = end[:-1] + 1
        since[first] = 0
        length = end - since + 1
        cell = np.repeat(np.asarray(seg_cell, dtype=np.int64), length)
        offset = np.cumsum(length) - length  # where each stay begins in the flat tracks
        rounds = np.arange(len(cell), dtype=np.int64) - np.repeat(offset - since, length)
        per_robot = np.add.reduceat(length, first)
        owner = np.repeat(np.asarray([i for i, _, _, _ in robots], dtype=np.int64), per_robot)
        on = (cell > 0) & (cell < self.delivery)
        if on.any():
            keys = rounds[on] * self.stride + cell[on]
            self.occ.update(zip(keys.tolist(), owner[on].tolist(), strict=True))
            self.horizon = max(self.horizon, int(rounds[on].max()) + 1)
        flat = cell.tolist()
        bounds = np.r_[0, np.cumsum(per_robot)].tolist()
        for k, (i, _, _, _) in enumerate(robots):
            self.track[i] = flat[bounds[k] : bounds[k + 1]]

    def holder(self, cell: int, t: int) -> int | None:
        return self.occ.get(t * self.stride + cell)

    def cell_of(self, i: int, t: int) -> int:
        tr = self.track[i]
        return tr[t] if t < len(tr) else self.delivery


def cycle_free(res: Reservations, src: int, dst: int, t: int) -> bool:
    """Moving ``src -> dst`` in round ``t -> t+1`` closes no swap or rotation with planned moves.

    Only when a planned robot enters ``src`` in that round can the chain of robots leaving the
    cells ahead (``dst``, the cell its holder moves to, ...) come back to ``src``.
    """
    d, stride, occ = res.delivery, res.stride, res.occ
    if not (0 < src < d) or (t + 1) * stride + src not in occ:
        return True
    cur = dst
    for _ in range(len(res.track) + 1):
        j = occ.get(t * stride + cur)
        if j is None:
            return True
        nxt = res.cell_of(j, t + 1)
        if nxt == src:
            return False
        if not (0 < nxt < d):
            return True
        cur = nxt
    return False  # pragma: no cover - a chain longer than the fleet


def plan_robot(
    model: RobotModel,
    start: int,
    res: Reservations,
    walls: frozenset[int] | set[int] = frozenset(),
    max_expansions: int | None = None,
    t0: int = 0,
    tail_walls: frozenset[int] | set[int] | None = None,
    deadline: float | None = None,
) -> tuple[list[int] | None, int, int]:
    """Local states of ``model`` at rounds ``0, 1, ...`` from ``start`` to its marked state,
    the number of (state, round) pairs expanded, and the search's last priority (rounds: with
    no plan found, every plan ending in an earlier round was ruled out, since the heuristic,
    the events left on the automaton, never overestimates and never drops by more than a move).

    A* over (state, round) with waiting allowed, avoiding cells in ``walls`` and cells other
    robots hold in ``res`` (following a robot that leaves is allowed, see :func:`cycle_free`).
    From round ``res.horizon`` on the grid is free but for ``walls``: the rest is any path of the
    automaton avoiding them (and ``tail_walls``, if given: cells held for good from then on).
    ``None`` when ``max_expansions`` run out or no path exists. With ``t0`` the robot is in
    ``start`` at round ``t0`` and the states are those of rounds ``t0, t0 + 1, ...``. Past
    ``deadline`` (a ``time.perf_counter()`` reading, checked every 1,024 expansions) it stops as
    if its expansions had run out.
    """
    after = walls if tail_walls is None else walls | tail_walls
    cells, succ, rem, marked = model.cells, model.next_states, model.remaining, model.marked
    d, stride, occ = res.delivery, res.stride, res.occ
    horizon = res.horizon
    big = len(cells)
    seen: dict[int, int] = {t0 * big + start: -1}  # key t * big + s -> parent key
    heap = [(t0 + rem[start], -t0, start, t0)]
    expanded = 0
    f = t0 + rem[start]
    while heap:
        f, negt, s, t = heapq.heappop(heap)
        key = t * big + s
        if s == marked:
            return _unwind(seen, key, big), expanded, f
        if t >= horizon:
            tail = find_path(model, s, after.__contains__, lambda c: 0)
            if tail is not None:
                return _unwind(seen, key, big) + tail, expanded, f
            continue
        if max_expansions is not None and expanded >= max_expansions:
            return None, expanded, f  # (the states expanded: the cap, not one more)
        expanded += 1
        if deadline is not None and not expanded & 1023 and time.perf_counter() > deadline:
            return None, expanded, f
        c = cells[s]
        t1 = t + 1
        base = t1 * big
        if not (0 < c < d) or t1 * stride + c not in occ:
            k2 = base + s
            if k2 not in seen:
                seen[k2] = key
                heapq.heappush(heap, (t1 + rem[s], -t1, s, t1))
        # Someone entering this cell next round makes a move a possible swap or rotation.
        entered = 0 < c < d and t1 * stride + c in occ
        for s2 in succ[s]:
            c2 = cells[s2]
            if 0 < c2 < d and (
                c2 in walls or t1 * stride + c2 in occ
                or (t1 >= horizon and c2 in after)
                or (entered and not cycle_free(res, c, c2, t))
            ):
                continue
            k2 = base + s2
            if k2 not in seen:
                seen[k2] = key
                heapq.heappush(heap, (t1 + rem[s2], -t1, s2, t1))
    return None, expanded, f


def _unwind(seen: dict[int, int], key: int, big: int) -> list[int]:
    out = []
    while key != -1:
        out.append(key % big)
        key = seen[key]
    out.reverse()
    return out
