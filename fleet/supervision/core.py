"""The robots on the grid without a clearance certificate, and the search that gets them out.

:func:`peel` is the greedy check of the sequential-clearance certificate
(:mod:`fleet.supervision.clearance`): an order in which the robots standing on the grid can
drive to delivery one after another. The robots it cannot order (the *core*: robots placed
under MAPF rules, or a change mid-run) are searched exhaustively by :func:`core_search`, depth
first with a memo of dead states and an early check for sets of robots that block each other
for good, until a certified state is reached. Exhausting that search proves that no
collision-free completion exists, because any completion of all robots contains one of the
core alone; pairs of core robots are searched first so that an impossible pair is named.
"""

from __future__ import annotations

from collections.abc import Sequence

from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.models.automaton import RobotModel
from fleet.supervision.budget import Budget
from fleet.supervision.supervisor import SearchStats
from fleet.supervision.walks import find_path
from fleet.types import Event

__all__ = ["core_search", "peel"]


def peel(
    models: Sequence[RobotModel], pos: Sequence[int], robots: Sequence[int], delivery: int,
    budget: Budget | None = None,
) -> tuple[list[int], dict[int, list[int]], list[int]]:
    """Greedy sequential-clearance check of the robots ``robots`` (indices) standing on the grid.

    Returns ``(order, paths, core)``: robots in an order in which each can drive to delivery along
    ``paths[i]`` while the robots after it stay put, and the robots for which no such order
    exists. Removing a robot only frees cells, so the greedy peel is exact for this property.
    A ``budget``'s time limit is checked before each robot.
    """
    occ: dict[int, int] = {}
    for i in robots:
        c = models[i].cells[pos[i]]
        if 0 < c < delivery:
            occ[c] = i
    remaining = list(robots)
    order: list[int] = []
    paths: dict[int, list[int]] = {}
    progress = True
    while remaining and progress:
        progress = False
        still = []
        for i in remaining:
            if budget is not None:
                budget.check("checking the robots on the grid")

            def held_by_other(c: int, i: int = i) -> bool:
                return occ.get(c, i) != i

            p = find_path(models[i], pos[i], held_by_other, lambda c: 0)
            if p is None:
                still.append(i)
                continue
            order.append(i)
            paths[i] = p
            c = models[i].cells[pos[i]]
            if occ.get(c) == i:
                del occ[c]
            progress = True
        remaining = still
    return order, paths, remaining


def core_search(
    models: Sequence[RobotModel],
    pos: list[int],
    core: list[int],
    budget: Budget,
    stats: SearchStats,
    *,
    progress: bool = False,
    pairs: bool = True,
) -> list[Event] | None:
    """Exhaustive DFS over the core robots alone (nobody else on the grid).

    With ``progress=False`` it stops at the first state where the whole core is certified and
    raises :class:`NoSupervisorError` if there is none (a proof: see the module docstring).
    With ``progress=True`` it stops at the first state where some core robot is delivered or
    certified, and returns ``None`` if there is none. ``pairs`` first searches each pair of core
    robots alone, so that an impossible pair is named.
    """
    delivery = models[0].delivery
    names = tuple(sorted(models[i].robot for i in core))

    def certified(state: tuple[int, ...], idx: list[int], prog: bool) -> bool:
        local = list(pos)
        for k, i in enumerate(idx):
            local[i] = state[k]
        on = [i for i in idx if models[i].cells[local[i]] != delivery]
        if prog and len(on) < len(idx):
            return True
        order, _, rest = peel(models, local, on, delivery, budget)
        return bool(order) if prog else not rest

    cellsets = {i: models[i].cell_set() for i in core}
    share_memo: dict[tuple[int, int], bool] = {}

    def shares_cells(i: int, j: int) -> bool:
        key = (i, j) if i < j else (j, i)
        hit = share_memo.get(key)
        if hit is None:
            hit = not cellsets[i].isdisjoint(cellsets[j])
            share_memo[key] = hit
        return hit

    pair_memo: dict[tuple[int, int, int, int], bool] = {}

    def pair_dead(i: int, si: int, j: int, sj: int) -> bool:
        """Can robots i and j, alone from these states, no longer get past each other?"""
        if i > j:
            i, si, j, sj = j, sj, i, si
        key = (i, si, j, sj)
        hit = pair_memo.get(key)
        if hit is None:
            hit = search([i, j], (si, sj), False, False) is None
            pair_memo[key] = hit
        return hit

    def doomed(idx: list[int], nxt: tuple[int, ...], k: int, t: int, prune: bool) -> bool:
        """Dead for good: robots blocking each other for ever, or (with ``prune``) the robot
        that just moved (index k, to state t) and another that can no longer get past it."""
        if _doomed(models, idx, nxt, delivery):
            return True
        i = idx[k]
        return prune and models[i].cells[t] != delivery and any(
            shares_cells(i, j)
            and models[j].cells[nxt[kk]] != delivery
            and pair_dead(i, t, j, nxt[kk])
            for kk, j in enumerate(idx)
            if kk != k
        )

    def search(
        idx: list[int], start: tuple[int, ...], prog: bool, prune: bool
    ) -> list[Event] | None:
        dead: set[tuple[int, ...]] = set()
        path: list[Event] = []
        states = [start]
        if certified(start, idx, prog):
            return []
        stack = [_moves(models, idx, start, delivery)]
        while stack:
            if not budget.spend():
                raise BudgetExceededError(
                    f"search budget ({budget.describe()}) exhausted while resolving robots "
                    f"{', '.join(map(str, names))}",
                    names,
                )
            moves = stack[-1]
            if not moves:
                stack.pop()
                dead.add(states.pop())
                stats.dead_states += 1
                if path:
                    path.pop()
                    stats.backtracks += 1
                continue
            k, e, t = moves.pop()
            st = list(states[-1])
            st[k] = t
            nxt = tuple(st)
            if nxt in dead:
                continue
            stats.expanded += 1
            path.append(e)
            states.append(nxt)
            if certified(nxt, idx, prog):
                return path
            if doomed(idx, nxt, k, t, prune):
                dead.add(nxt)
                states.pop()
                path.pop()
                continue
            stack.append(_moves(models, idx, nxt, delivery))
        return None

    def bfs(idx: list[int], start: tuple[int, ...]) -> list[Event] | None:
        """Shortest sequence of moves to a state where some robot is delivered or certified.

        Breadth first with a visited set: moves of different robots commute, so the many
        interleavings of the same moves collapse into one state.
        """
        if certified(start, idx, True):
            return []
        parent: dict[tuple[int, ...], tuple[tuple[int, ...], Event] | None] = {start: None}
        frontier = [start]
        while frontier:
            nxt_frontier = []
            for st in frontier:
                for k, e, t in _moves(models, idx, st, delivery):
                    if not budget.spend():
                        raise BudgetExceededError(
                            f"search budget ({budget.describe()}) exhausted while resolving "
                            f"robots {', '.join(map(str, names))}",
                            names,
                        )
                    lst = list(st)
                    lst[k] = t
                    nxt = tuple(lst)
                    if nxt in parent:
                        continue
                    parent[nxt] = (st, e)
                    stats.expanded += 1
                    if certified(nxt, idx, True):
                        events: list[Event] = []
                        cur: tuple[int, ...] | None = nxt
                        while cur is not None and parent[cur] is not None:
                            prev, ev = parent[cur]  # type: ignore[misc]
                            events.append(ev)
                            cur = prev
                        return events[::-1]
                    if doomed(idx, nxt, k, t, True):
                        stats.dead_states += 1
                        continue
                    nxt_frontier.append(nxt)
            frontier = nxt_frontier
        return None

    def _pair_dead(i: int, j: int) -> bool:
        return pair_dead(i, pos[i], j, pos[j])

    for a in range(len(core) if pairs else 0):
        for b in range(a + 1, len(core)):
            i, j = core[a], core[b]
            if shares_cells(i, j) and _pair_dead(i, j):
                ri, rj = models[i].robot, models[j].robot
                raise _with_core(NoSupervisorError(
                    f"no collision-free completion exists: robots {ri} and {rj} cannot get past "
                    f"each other on the paths their models allow (from cells "
                    f"{models[i].cells[pos[i]]} and {models[j].cells[pos[j]]})",
                    (ri, rj),
                ), names)
    idx = sorted(core)
    start = tuple(pos[i] for i in idx)
    found = bfs(idx, start) if progress else search(idx, start, False, True)
    if found is None and not progress:
        raise _with_core(NoSupervisorError(
            "no collision-free completion exists: robots "
            f"{', '.join(map(str, names))} block each other on every ordering of their moves",
            names,
        ), names)
    return found


def _with_core(err: NoSupervisorError, core: tuple[int, ...]) -> NoSupervisorError:
    """Attach the robots of the uncertified core (``err.core``) to a verdict."""
    err.core = core  # type: ignore[attr-defined]
    return err


def _moves(
    models: Sequence[RobotModel], idx: list[int], state: tuple[int, ...], delivery: int
) -> list[tuple[int, Event, int]]:
    """Collision-free moves of the core robots at ``state``; the last is tried first."""
    occupied = {models[i].cells[state[k]] for k, i in enumerate(idx)}
    out = []
    for k, i in enumerate(idx):
        m = models[i]
        for e, t in zip(m.next_events[state[k]], m.next_states[state[k]], strict=True):
            c = m.cells[t]
            if c == delivery or c not in occupied:
                out.append((k, e, t))
    # Prefer moves of robots far from delivery last-in-first-out: try the longest first.
    out.sort(key=lambda x: models[idx[x[0]]].remaining[state[x[0]]])
    return out


def _doomed(
    models: Sequence[RobotModel], idx: list[int], state: tuple[int, ...], delivery: int
) -> bool:
    """True if some robots each of whose next cells is held by another of them exist."""
    holder = {}
    for k, i in enumerate(idx):
        c = models[i].cells[state[k]]
        if 0 < c < delivery:
            holder[c] = k
    stuck = set()
    for k, i in enumerate(idx):
        m = models[i]
        nxt = [m.cells[t] for t in m.next_states[state[k]]]
        if nxt and all(c in holder for c in nxt):
            stuck.add(k)
    changed = True
    while changed and stuck:
        changed = False
        for k in list(stuck):
            m = models[idx[k]]
            if any(holder[m.cells[t]] not in stuck for t in m.next_states[state[k]]):
                stuck.discard(k)
                changed = True
    return bool(stuck)
