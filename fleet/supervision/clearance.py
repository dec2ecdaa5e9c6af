"""Default-mode iSupCon search: incremental construction guided by a clearance certificate.

iSupCon (paper Algorithm 1) tries one event per robot, rejects events that collide, records the
rest, and backtracks out of deadlocks. Its weak point is that a deadlock can be *inevitable* long
before it is visible, so the search may backtrack exponentially far. The default mode removes that
by accepting an event only if the state it leads to carries a proof that the all-delivered state is
still reachable.

The proof is a *sequential-clearance certificate*: a priority order of the robots on the grid and,
for each, a path in its own automaton to delivery, such that the path of every robot avoids the
current cells of all robots later in the order. Such a state is nonblocking: the robots can drive
out one after another in that order. The certificate is kept incrementally. An event of robot i to
cell c is accepted when

* c is free (no collision), and
* there is a priority p for i and a path from c such that every robot whose remaining path crosses
  c is later than p, and every robot standing on the path is earlier than p.

The first robot of the order can always advance along its path, so the search never gets stuck and
never backtracks from a certified state; each accepted event moves a robot one step along a
shortest path, so it terminates. Within a round the robots are tried in priority order (a leader
before the robot following it), each at most once, then robots in the waiting area try to enter:
as many robots as possible move in each round, as the paper asks.

A state where the robots already on the grid have no certificate (robots placed on the grid under
MAPF rules, or a change mid-run) is handled exactly: the robots that do have one drive out first,
and the rest (the *core*) is searched exhaustively, depth first with a memo of dead states and an
early check for sets of robots that block each other for good, until a certified state is reached.
Exhausting that search proves that no collision-free completion exists, because any completion of
all robots contains one of the core alone. Pairs of core robots are searched first so that an
impossible pair is named.

Why the result is sound, for shortest-path and detour models alike:

1. every accepted event is a transition of its robot's own automaton onto a cell no other robot
   holds (or into delivery), so no state of the plan has a collision;
2. every state reached after the core is certified, and the first robot of a certificate can
   always take the next step of its path, so the rounds never stall; each automaton is acyclic
   (shortest paths, or detour states counting the events taken), so they end, with every robot
   delivered;
3. the supervisor is the prefix closure of that one plan, so each of its states reaches the
   all-delivered state: nonblocking; compaction (:func:`fleet.supervision.isupcon.compact_plan`) keeps each
   robot's path and each cell's order of occupants, hence both properties.

All three read an event of the plan as *one* move, which needs deterministic automata: at each
state an event has at most one target. Detour models once broke this at the goal cell, where a
robot could both deliver and move on "south"; the search took the delivery and the replay the move,
so plans looked incomplete or colliding (issue 14). Model construction now refuses a
nondeterministic automaton, the verifier checks it independently, and the controller replays each
plan with the verifier before executing it.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable, Sequence

from fleet.errors import BudgetExceededError, NoSupervisorError, ScenarioError
from fleet.models.automaton import RobotModel
from fleet.supervision.supervisor import SearchStats
from fleet.types import Event

__all__ = [
    "Budget", "ENTRY_RULES", "certified_plan", "find_path", "least_walled_path", "peel", "postorder",
]

_INF = float("inf")


MAX_STATES = 4_000_000
"""The default state budget of a search (``isupcon``, ``fleet supervise --max-states``): at
1,000 robots on the MovingAI warehouse a space-time plan takes about 1.7 million states and its
improvement (:mod:`fleet.supervision.neighbourhood`) up to 0.4 times as many more."""


class Budget:
    """A search budget: joint states expanded and wall-clock seconds (``None``: unlimited)."""

    def __init__(
        self, max_states: int | None = MAX_STATES, seconds: float | None = None,
        of: float | None = None,
    ) -> None:
        """``of``: the time limit these ``seconds`` are what is left of (named in messages)."""
        if max_states is not None and (isinstance(max_states, bool) or max_states < 0):
            raise ScenarioError(f"state budget {max_states!r} must be a non-negative integer")
        if seconds is not None and not (seconds >= 0 and math.isfinite(seconds)):
            raise ScenarioError(f"time budget {seconds!r} must be a finite number of seconds >= 0")
        self.max_states = max_states
        self.seconds = seconds
        self.of = of
        self.start = time.perf_counter()
        self.deadline = None if seconds is None else self.start + seconds
        """The ``time.perf_counter()`` reading at which the time is up (``None``: never)."""
        self.used = 0
        self.optional = 0
        """Of :attr:`used`, the states spent on optional work (work a search may skip, such as
        trying to improve a plan it already has; see :meth:`spares`)."""

    def spend(self, n: int = 1, check_clock: bool = False, optional: bool = False) -> bool:
        """Count ``n`` expansions (also as optional work, with ``optional``); ``False`` once
        the budget is exhausted.

        The clock is read every 256 units, or at once with ``check_clock`` (callers that spend
        many units at a time).
        """
        before = self.used
        self.used += n
        if optional:
            self.optional += n
        if self.max_states is not None and self.used > self.max_states:
            return False
        return not ((check_clock or before // 256 != self.used // 256) and self.expired())

    def spares(self, n: int, share: float) -> bool:
        """Whether optional work of at most ``n`` states may start: with the optional work
        before it, it fits in ``share`` of the states, and that share of the time has not
        passed (reads the clock); the rest stays for the work a search cannot skip."""
        if self.max_states is not None and self.optional + n > share * self.max_states:
            return False
        return self.seconds is None or time.perf_counter() < self.start + share * self.seconds

    def expired(self) -> bool:
        """Whether the time is up (reads the clock)."""
        return self.deadline is not None and time.perf_counter() > self.deadline

    def check(self, doing: str) -> None:
        """Raise :class:`BudgetExceededError` if the time is up (reads the clock): for work
        that spends no states, so that a time limit holds there too."""
        if self.expired():
            raise BudgetExceededError(f"search budget ({self.describe()}) exhausted {doing}")

    def describe(self) -> str:
        parts = []
        if self.max_states is not None:
            parts.append(f"{self.max_states} states")
        if self.of is not None:
            parts.append(f"{self.of:g} s in all")
        elif self.seconds is not None:
            parts.append(f"{self.seconds:g} s")
        return " / ".join(parts) or "unlimited"


def least_walled_path(
    m: RobotModel, start: int, walls: set[int], forbidden: frozenset[int] | set[int] = frozenset(),
) -> list[int] | None:
    """The grid cells after ``start`` of the path of ``m`` to its marked state through the fewest
    cells in ``walls`` and none in ``forbidden`` (``None``: no such path); dynamic programming
    over the acyclic automaton (ties: lowest successor state)."""
    cells, succ = m.cells, m.succ
    big = len(cells) + 1
    cost: dict[int, int] = {}
    best: dict[int, int] = {}
    for s in postorder(m, start):
        here = big if cells[s] in forbidden else int(cells[s] in walls and s != start)
        if s == m.marked:
            cost[s] = here
            continue
        opts = [(cost[t], t) for _, t in succ[s]]
        c, t = min(opts) if opts else (big, -1)
        cost[s], best[s] = min(big, here + c), t
    if cost[start] >= big:
        return None
    out, at = [], start
    while at in best:
        at = best[at]
        if 0 < cells[at] < m.delivery:
            out.append(cells[at])
    return out


def find_path(
    model: RobotModel, start: int, forbidden: Callable[[int], bool], prefer: Callable[[int], int]
) -> list[int] | None:
    """A path of local states from ``start`` (exclusive) to the marked state, or ``None``.

    States whose cell satisfies ``forbidden`` are avoided; among successors, lower
    ``prefer(cell)`` is tried first. Depth first with a memo of dead states: O(model size).
    """
    cells, succ, marked, remaining = model.cells, model.succ, model.marked, model.remaining
    if start == marked:
        return []
    dead: set[int] = set()
    path: list[int] = []
    stack: list[list[int]] = []

    def options(s: int) -> list[int]:
        opts = [t for _, t in succ[s] if t not in dead and not forbidden(cells[t])]
        if len(opts) > 1:  # popped from the end: fewest remaining events (no detour) first
            opts.sort(key=lambda t: (remaining[t], prefer(cells[t])), reverse=True)
        return opts

    stack.append(options(start))
    while stack:
        opts = stack[-1]
        if not opts:
            stack.pop()
            if path:
                dead.add(path.pop())
            continue
        t = opts.pop()
        if t == marked:
            path.append(t)
            return path
        path.append(t)
        stack.append(options(t))
    return None


def postorder(model: RobotModel, start: int) -> list[int]:
    """The local states reachable from ``start``, every state after all its successors (a
    reverse topological order of the acyclic automaton, by depth-first search): the order in
    which dynamic programming over paths to the marked state visits them."""
    succ = model.succ
    order: list[int] = []
    seen = {start}
    stack = [(start, iter(succ[start]))]
    while stack:
        s, it = stack[-1]
        nxt = next(it, None)
        if nxt is None:
            order.append(s)
            stack.pop()
        elif nxt[1] not in seen:
            seen.add(nxt[1])
            stack.append((nxt[1], iter(succ[nxt[1]])))
    return order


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


class _Engine:
    """Incremental state of the certified search (indices are positions in ``models``)."""

    def __init__(
        self, models: Sequence[RobotModel], pos: list[int], rng: random.Random | None,
        budget: Budget | None = None,
    ) -> None:
        self.models = models
        self.n = len(models)
        self.delivery = models[0].delivery if models else 0
        self.pos = pos
        self.prio: list[float | None] = [None] * self.n
        self.path: list[list[int]] = [[] for _ in range(self.n)]  # reversed: next is path[-1]
        # claims[c][j]: how many times robot j's remaining path enters cell c (a path can
        # pass a cell twice, once before and once after the pick).
        self.claims: dict[int, dict[int, int]] = {}
        self.occ: dict[int, int] = {}
        for i, m in enumerate(models):
            c = m.cells[pos[i]]
            if 0 < c < self.delivery:
                self.occ[c] = i
        self.required = []
        for k, m in enumerate(models):
            if budget is not None and k % 16 == 0:
                budget.check("setting up the search")
            self.required.append(m.required_cells)
        self.round = 0
        self.backoff = [0] * self.n
        self.fails = [0] * self.n
        self.plan: list[Event] = []
        self.rounds: list[int] = []
        self.expanded = 0
        self.rng = rng

    # -- certificate bookkeeping ------------------------------------------------------------
    def set_path(self, i: int, forward: list[int]) -> None:
        m = self.models[i]
        for s in self.path[i]:
            self._unclaim(i, m.cells[s])
        rev = forward[::-1]
        self.path[i] = rev
        for s in rev:
            c = m.cells[s]
            if 0 < c < self.delivery:
                cl = self.claims.setdefault(c, {})
                cl[i] = cl.get(i, 0) + 1

    def _unclaim(self, i: int, c: int) -> None:
        cl = self.claims.get(c)
        if cl is not None and i in cl:
            if cl[i] > 1:
                cl[i] -= 1
            else:
                del cl[i]

    def renumber(self) -> None:
        """Spread priorities to multiples of 1024 (order kept): midpoints halve the gaps."""
        live = sorted((p, i) for i, p in enumerate(self.prio) if p is not None and p != _INF)
        for rank, (_, i) in enumerate(live):
            self.prio[i] = float(rank * 1024)

    def max_prio(self) -> float:
        return max((p for p in self.prio if p is not None and p != _INF), default=0.0)

    # -- one move ---------------------------------------------------------------------------
    def try_move(self, i: int) -> bool:
        """Try the events of robot i at the current state; take the first certified one."""
        m = self.models[i]
        s = self.pos[i]
        outs = m.succ[s]
        if not outs:
            return False
        self.expanded += 1
        occ, claims, prio, cells = self.occ, self.claims, self.prio, m.cells
        path = self.path[i]
        nxt = path[-1] if path else -1
        cur = prio[i]
        cand = [t for _, t in outs]
        if len(cand) > 1:
            cand.sort(key=lambda t: (t != nxt, len(claims.get(cells[t], ()))))
        for t in cand:
            c = cells[t]
            if c == self.delivery:
                self._apply(i, t, None, None)
                return True
            if c in occ:
                continue
            cl = claims.get(c)
            hi = _INF
            if cl:
                for j in cl:
                    if j != i:
                        pj = prio[j]
                        if pj is not None and pj < hi:
                            hi = pj
            if t == nxt and cur is not None:
                if cur < hi:
                    self._apply(i, t, cur, None)
                    return True
                # Claimed by an earlier robot: jump ahead of it if the rest of our path holds.
                lo = self._path_bound(i, hi)
                if lo is not None:
                    p = self._pick(lo, hi)
                    if p is not None:
                        self._apply(i, t, p, None)
                        return True
            if self.round < self.backoff[i]:
                continue
            forward = self._route(i, t, hi)
            if forward is None:
                # Waiting is always safe; a robot whose detours failed retries them after a few
                # rounds instead of every round (exponential back-off, capped).
                self.fails[i] = min(self.fails[i] + 1, 3)
                self.backoff[i] = self.round + (1 << self.fails[i]) - 1
                continue
            self.fails[i] = 0
            lo = -_INF
            for x in forward:
                j = occ.get(cells[x], i)
                if j != i:
                    pj = prio[j]
                    if pj is not None and pj > lo:
                        lo = pj
            if cur is not None and lo < cur < hi:
                p = cur
            else:
                p = self._pick(lo, hi)
                if p is None:
                    continue
            self._apply(i, t, p, forward)
            return True
        return False

    def _path_bound(self, i: int, hi: float) -> float | None:
        """Largest priority of a robot on i's remaining path, or None if one is >= ``hi``."""
        cells = self.models[i].cells
        occ, prio = self.occ, self.prio
        lo = -_INF
        for s in self.path[i][:-1]:
            j = occ.get(cells[s])
            if j is not None and j != i:
                pj = prio[j]
                if pj is None or pj >= hi:
                    return None
                if pj > lo:
                    lo = pj
        return lo

    def _route(self, i: int, start: int, hi: float) -> list[int] | None:
        """A path for robot i from ``start`` avoiding robots with priority >= ``hi``.

        Depth first, unclaimed cells first, giving up after a bounded number of expansions: a
        move that is not taken is always safe, so the search stays linear in the path length.
        """
        m = self.models[i]
        cells, succ, marked = m.cells, m.succ, m.marked
        if start == marked:
            return []
        occ, prio, claims = self.occ, self.prio, self.claims
        # Cells every path must cross (a layer of the shortest-path DAG with one state): if a
        # robot that may not be passed stands on one, no route exists.
        r0 = m.remaining[start]
        for r, c in self.required[i]:
            if r >= r0:
                break
            j = occ.get(c)
            if j is not None and j != i:
                pj = prio[j]
                if pj is None or pj >= hi:
                    return None
        limit = 2 * r0 + 16
        dead: set[int] = set()
        path: list[int] = []

        def options(s: int) -> list[int]:
            opts = []
            for _, t in succ[s]:
                if t in dead:
                    continue
                j = occ.get(cells[t])
                if j is not None and j != i:
                    pj = prio[j]
                    if pj is None or pj >= hi:
                        continue
                opts.append(t)
            if len(opts) > 1:  # popped from the end: no detour, then the least claimed cell
                rem = m.remaining
                opts.sort(key=lambda t: (rem[t], len(claims.get(cells[t], ()))), reverse=True)
            return opts

        stack = [options(start)]
        while stack:
            limit -= 1
            if limit < 0:
                return None
            opts = stack[-1]
            if not opts:
                stack.pop()
                if path:
                    dead.add(path.pop())
                continue
            t = opts.pop()
            path.append(t)
            if t == marked:
                return path
            stack.append(options(t))
        return None

    def _pick(self, lo: float, hi: float) -> float | None:
        if hi == _INF:
            p = max(self.max_prio(), lo) + 1024.0
            return p if lo < p < hi else None
        if lo == -_INF:
            lo = hi - 2048.0
        p = (lo + hi) / 2
        if not (lo < p < hi):
            return None
        return p

    def _apply(self, i: int, t: int, p: float | None, forward: list[int] | None) -> None:
        m = self.models[i]
        old = m.cells[self.pos[i]]
        if self.occ.get(old) == i:
            del self.occ[old]
        c = m.cells[t]
        event = next(e for e, u in m.succ[self.pos[i]] if u == t)
        self.pos[i] = t
        self.plan.append(event)
        if c == self.delivery:
            self.set_path(i, [])
            self.prio[i] = None
            return
        self.occ[c] = i
        self.prio[i] = p
        if forward is not None:
            self.set_path(i, forward)
        else:
            self.path[i].pop()
            self._unclaim(i, c)

    def apply_events(self, events: Sequence[Event]) -> None:
        """Append a searched sequence of events, cut into rounds of distinct robots."""
        index = {m.robot: i for i, m in enumerate(self.models)}
        run: set[int] = set()
        for e in events:
            i = index[e // 10]
            if i in run:
                self.rounds.append(len(run))
                run = set()
            run.add(i)
            m = self.models[i]
            nxt = dict(m.succ[self.pos[i]])[e]
            old, new = m.cells[self.pos[i]], m.cells[nxt]
            if self.occ.get(old) == i:
                del self.occ[old]
            if 0 < new < self.delivery:
                self.occ[new] = i
            self.pos[i] = nxt
            self.plan.append(e)
        if run:
            self.rounds.append(len(run))

    # -- rounds -----------------------------------------------------------------------------
    def _exhausted(self, budget: Budget, robots: list[int]) -> BudgetExceededError:
        """The error of a budget run out during the rounds, naming the robots not delivered."""
        return BudgetExceededError(
            f"search budget ({budget.describe()}) exhausted after {len(self.plan)} events",
            tuple(self.models[i].robot for i in robots),
        )

    def run_rounds(self, active: list[int], waiting: list[int], budget: Budget) -> None:
        """Rounds until every robot of ``active`` and ``waiting`` is delivered."""
        marked = [m.marked for m in self.models]
        waiting = list(waiting)
        on_grid = [i for i in active if self.pos[i] != marked[i]]
        while on_grid or waiting:
            before = len(self.plan)
            self.round += 1
            self.renumber()
            on_grid.sort(key=lambda i: self.prio[i] or 0.0)
            # (The clock every 8 robots too: a round of hundreds of robots takes a while.)
            for k, i in enumerate(on_grid):
                if not k & 7 and budget.expired():
                    raise self._exhausted(budget, on_grid + waiting)
                self.try_move(i)
            still_waiting = []
            failures = 0
            for k, i in enumerate(waiting):
                if not k & 7 and budget.expired():
                    raise self._exhausted(budget, on_grid + waiting)
                if failures < 64 and self.try_move(i):
                    on_grid.append(i)
                else:
                    failures += 1
                    still_waiting.append(i)
            waiting = still_waiting
            on_grid = [i for i in on_grid if self.pos[i] != marked[i]]
            moved = len(self.plan) - before
            if moved == 0:
                if any(b > self.round for b in self.backoff):
                    # Back-off is a speed heuristic; the progress guarantee (the first robot
                    # of the order, or the first to enter an empty grid, can always move)
                    # holds without it, so retry the round with every robot eligible.
                    self.backoff = [0] * self.n
                    self.round -= 1
                    continue
                raise RuntimeError(  # pragma: no cover - the certificate makes this impossible
                    "certified search made no move: certificate broken"
                )
            self.rounds.append(moved)
            if not budget.spend(moved):
                raise self._exhausted(budget, on_grid + waiting)


def _core_search(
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
        for e, t in m.succ[state[k]]:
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
        nxt = [m.cells[t] for _, t in m.succ[state[k]]]
        if nxt and all(c in holder for c in nxt):
            stuck.add(k)
    changed = True
    while changed and stuck:
        changed = False
        for k in list(stuck):
            m = models[idx[k]]
            if any(holder[m.cells[t]] not in stuck for _, t in m.succ[state[k]]):
                stuck.discard(k)
                changed = True
    return bool(stuck)


def _rule_longest(models: Sequence[RobotModel], pos: Sequence[int], tie: dict[int, float]):  # type: ignore[no-untyped-def]
    return lambda i: (-models[i].remaining[pos[i]], tie[i], models[i].robot)


def _rule_shortest(models: Sequence[RobotModel], pos: Sequence[int], tie: dict[int, float]):  # type: ignore[no-untyped-def]
    return lambda i: (models[i].remaining[pos[i]], tie[i], models[i].robot)


def _rule_column(models: Sequence[RobotModel], pos: Sequence[int], tie: dict[int, float]):  # type: ignore[no-untyped-def]
    return lambda i: (models[i].task.start, -models[i].remaining[pos[i]], tie[i], models[i].robot)


def _rule_robot(models: Sequence[RobotModel], pos: Sequence[int], tie: dict[int, float]):  # type: ignore[no-untyped-def]
    return lambda i: (tie[i], models[i].robot)


_ENTRY_RULES = {
    "longest": _rule_longest,
    "shortest": _rule_shortest,
    "column": _rule_column,
    "robot": _rule_robot,
}
ENTRY_RULES = tuple(_ENTRY_RULES)


def certified_plan(
    models: Sequence[RobotModel],
    initial: Sequence[int] | None = None,
    *,
    seed: int | None = None,
    budget: Budget | None = None,
    entry: str = "longest",
) -> tuple[list[Event], list[int], SearchStats]:
    """Plan all robots to delivery; returns ``(plan, rounds, stats)``.

    Parameters
    ----------
    models
        Robot models; their ``initial`` states are used unless ``initial`` is given.
    seed
        Breaks ties in the order robots enter from the waiting area (``None``: robot order).
    budget
        Limit on expanded states / seconds.
    entry
        Order in which robots leave the waiting area, one of :data:`ENTRY_RULES`: ``longest``
        trip first, ``shortest`` first, ``column`` (start cell, left to right), or ``robot``
        number.

    Raises
    ------
    NoSupervisorError
        The search was exhausted: no collision-free completion exists (names the robots).
    BudgetExceededError
        The budget ran out first.
    """
    t0 = time.perf_counter()
    budget = budget or Budget()
    stats = SearchStats(mode="default")
    pos = list(initial) if initial is not None else [m.initial for m in models]
    if not models:
        return [], [], stats
    delivery = models[0].delivery
    rng = random.Random(seed) if seed is not None else None
    eng = _Engine(models, pos, rng, budget)
    on_grid = [i for i, m in enumerate(models) if 0 < m.cells[pos[i]] < delivery]
    waiting = [i for i, m in enumerate(models) if m.cells[pos[i]] == 0]
    tie = {i: (rng.random() if rng else 0.0) for i in waiting}
    waiting.sort(key=_ENTRY_RULES[entry](models, pos, tie))
    order, paths, core = peel(models, pos, on_grid, delivery, budget)
    for rank, i in enumerate(order):
        eng.prio[i] = float(rank * 1024)
        eng.set_path(i, paths[i])
    if core:
        stats.core = tuple(sorted(models[i].robot for i in core))
        first_core = list(core)
        snapshot: tuple[int, int, list[int], dict[int, int]] | None = None
        while core:
            for i in core:  # static and last: nobody may plan a path through them
                eng.prio[i] = _INF
            eng.run_rounds(order, [], budget)
            if snapshot is None:
                snapshot = (len(eng.plan), len(eng.rounds), list(eng.pos), dict(eng.occ))
                events = _core_search(models, eng.pos, core, budget, stats, progress=True)
            else:
                events = _core_search(
                    models, eng.pos, core, budget, stats, progress=True, pairs=False
                )
            if events is None:
                # A committed step led into a dead end: search again from the first core state,
                # exhaustively for a fully certified state (a proof if there is none).
                n_plan, n_rounds, spos, socc = snapshot
                del eng.plan[n_plan:], eng.rounds[n_rounds:]
                eng.pos[:] = spos
                eng.occ = socc
                for i in first_core:
                    eng.set_path(i, [])
                events = _core_search(models, eng.pos, first_core, budget, stats, pairs=False)
                core = first_core
            eng.apply_events(events or [])
            left = [i for i in core if eng.pos[i] != models[i].marked]
            order, paths, core = peel(models, eng.pos, left, delivery, budget)
            for rank, i in enumerate(order):
                eng.prio[i] = float(rank * 1024)
                eng.set_path(i, paths[i])
        stats.certified_from = len(eng.plan)
        on_grid = order
    else:
        on_grid = order
        stats.certified_from = 0
    eng.run_rounds(on_grid, waiting, budget)
    stats.expanded += eng.expanded
    stats.seconds = time.perf_counter() - t0
    return eng.plan, eng.rounds, stats
