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
and the rest (the *core*) is searched exhaustively (:mod:`fleet.supervision.core`) until a
certified state is reached, or no collision-free completion is proven to exist.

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

import random
import time
from collections.abc import Sequence

from fleet.errors import BudgetExceededError
from fleet.models.automaton import RobotModel
from fleet.supervision.budget import Budget
from fleet.supervision.core import core_search, peel
from fleet.supervision.supervisor import SearchStats
from fleet.supervision.walks import depth_first
from fleet.types import Event

__all__ = ["ENTRY_RULES", "certified_plan"]

_INF = float("inf")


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
        outs = m.next_states[s]
        if not outs:
            return False
        self.expanded += 1
        occ, claims, prio, cells = self.occ, self.claims, self.prio, m.cells
        path = self.path[i]
        nxt = path[-1] if path else -1
        cur = prio[i]
        cand = list(outs)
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
        cells, succ, marked = m.cells, m.next_states, m.marked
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

        def options(s: int) -> list[int]:
            opts = []
            for t in succ[s]:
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

        return depth_first(options, start, marked, dead, limit)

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
        event = m.event_to(self.pos[i], t)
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
            nxt = m.after(self.pos[i], e)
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
                events = core_search(models, eng.pos, core, budget, stats, progress=True)
            else:
                events = core_search(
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
                events = core_search(models, eng.pos, first_core, budget, stats, pairs=False)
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
