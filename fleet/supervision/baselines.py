"""Makespan baselines under iSupCon's rules, to judge its plans (OR-Tools CP-SAT).

All baselines move the robots along their own automata (robots enter from the waiting area at
their start cell, pass their item cell from above to below and leave at their goal, on shortest
paths) and use the step rule of iSupCon's rounds: in one step each robot makes at most one move,
never two robots in one grid cell, and the moves of a step must be executable one after another in
some order, so entering a cell vacated in the same step is allowed while a swap, or a rotation
around a cycle, is not. A makespan is a number of steps, comparable with a supervisor's rounds.

- :func:`lower_bound`: the longest single robot's own trip;
- :func:`optimal_makespan`: a time-expanded CP-SAT model (flow of each robot through its automaton
  over time, cell capacities, and per-step order variables that make followers move after their
  leaders); proven optimal, feasible with a gap, or unknown within the time limit;
- :func:`schedule_paths`: the best timing of fixed paths (for example iSupCon's), each cell a
  unary resource (CP-SAT interval variables and NoOverlap), swaps excluded;
- :func:`prioritized_plan`: robots planned one by one in space-time around those before them.

Every result carries its plan (events cut into steps), which the independent verifier checks.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from fleet.models.automaton import RobotModel
from fleet.supervision.isupcon import lower_bound
from fleet.supervision.retime import order_steps, schedule
from fleet.supervision.supervisor import Supervisor
from fleet.types import Event

__all__ = [
    "BaselineResult",
    "MAX_CPSAT_PAIRS",
    "MAX_PRIORITIZED_PAIRS",
    "lower_bound",
    "optimal_makespan",
    "schedule_paths",
    "prioritized_plan",
]


@dataclass
class BaselineResult:
    """A baseline's verdict and plan."""

    name: str
    status: str
    """``optimal``, ``feasible`` (with ``bound``), ``unknown``, ``failed`` or ``too large`` (not
    run: more (state, step) pairs than :data:`MAX_CPSAT_PAIRS` or
    :data:`MAX_PRIORITIZED_PAIRS`)."""
    makespan: int | None
    bound: int | None
    seconds: float
    steps: list[list[Event]] = field(default_factory=list)

    @property
    def gap(self) -> float | None:
        if self.makespan is None or self.bound is None or self.makespan == 0:
            return None
        return (self.makespan - self.bound) / self.makespan

    def supervisor(self, models: Sequence[RobotModel]) -> Supervisor:
        """The plan as a (linear) supervisor, for the verifier and the executor."""
        plan = [e for s in self.steps for e in s]
        return Supervisor.from_plan(
            models, [m.initial for m in models], plan, [len(s) for s in self.steps if s]
        )


MAX_CPSAT_PAIRS = 300_000
"""The CP-SAT baseline is not built beyond this many (state, step) pairs of the robots'
automata (its "at" variables, one per state a robot can be in at a step): larger models take
minutes to build."""


MAX_PRIORITIZED_PAIRS = 2_000_000
"""The prioritized-planning baseline is not run beyond this many (state, step) pairs, the sum
over robots of automaton states times trip length (about what its searches visit)."""


def optimal_makespan(
    models: Sequence[RobotModel],
    *,
    horizon: int | None = None,
    time_limit: float = 10.0,
    workers: int = 2,
    hint: Sequence[Sequence[Event]] | None = None,
    seed: int = 0,
) -> BaselineResult:
    """Minimum makespan in steps by a time-expanded CP-SAT model.

    Parameters
    ----------
    horizon
        Steps to model; must admit a solution (default: iSupCon's rounds, which do).
    hint
        A known plan cut into steps (e.g. iSupCon's rounds), given to CP-SAT as a hint.
    """
    from ortools.sat.python import cp_model

    t0 = time.perf_counter()
    if horizon is None or hint is None:
        from fleet.supervision.isupcon import isupcon

        sup = isupcon(models)
        horizon = horizon or sup.makespan_rounds
        hint = hint or sup.round_events()
    H = int(horizon)
    lb = lower_bound(models)
    if lb > H:
        return BaselineResult("cp-sat optimum", "failed", None, lb, 0.0)
    pairs = sum(max(0, H - g.remaining[g.initial] + 1) * g.num_states for g in models)
    if pairs > MAX_CPSAT_PAIRS:
        # Building the model alone would take minutes (a 1,843-state robot over 1,842 steps:
        # about a million variables); no verdict.
        return BaselineResult("cp-sat optimum", "too large", None, lb, time.perf_counter() - t0)
    D = models[0].delivery if models else 0
    m: Any = cp_model.CpModel()
    at: list[dict[tuple[int, int], cp_model.IntVar]] = []
    mv: list[dict[tuple[int, int, int], cp_model.IntVar]] = []  # (u, w, t) -> move u->w in step t
    for r, g in enumerate(models):
        L = g.remaining[g.initial]
        d0 = {s: L - g.remaining[s] for s in range(g.num_states)}
        a: dict[tuple[int, int], cp_model.IntVar] = {}
        for s in range(g.num_states):
            for t in range(d0[s], H - g.remaining[s] + 1):
                a[(s, t)] = m.NewBoolVar(f"at{r}_{s}_{t}")
        mvs: dict[tuple[int, int, int], cp_model.IntVar] = {}
        for s in range(g.num_states):
            for w in g.next_states[s]:
                for t in range(1, H + 1):
                    if (s, t - 1) in a and (w, t) in a:
                        mvs[(s, w, t)] = m.NewBoolVar(f"mv{r}_{s}_{w}_{t}")
        m.Add(a[(g.initial, 0)] == 1)
        pred: dict[int, list[int]] = {}
        for u in range(g.num_states):
            for w in g.next_states[u]:
                pred.setdefault(w, []).append(u)
        stay = {
            (s, t): m.NewBoolVar(f"st{r}_{s}_{t}")
            for (s, t) in a
            if t >= 1 and (s, t - 1) in a
        }
        # Flow conservation: a robot at (s, t) came from a predecessor or stayed, and leaves to a
        # successor or stays; so it is in exactly one state at every step.
        for (s, t), var in a.items():
            if t >= 1:
                inflow = [mvs[(u, s, t)] for u in pred.get(s, ()) if (u, s, t) in mvs]
                if (s, t) in stay:
                    inflow.append(stay[(s, t)])
                m.Add(var == sum(inflow))
            if t < H:
                outflow = [mvs[(s, w, t + 1)] for w in g.next_states[s] if (s, w, t + 1) in mvs]
                if (s, t + 1) in stay:
                    outflow.append(stay[(s, t + 1)])
                m.Add(var == sum(outflow))
        at.append(a)
        mv.append(mvs)
    # Exactly one state per robot per step follows from the flow; cells hold one robot.
    for t in range(H + 1):
        cells: dict[int, list[cp_model.IntVar]] = {}
        for r, g in enumerate(models):
            for (s, tt), var in at[r].items():
                c = g.cells[s]
                if tt == t and 0 < c < D:
                    cells.setdefault(c, []).append(var)
        for vs in cells.values():
            if len(vs) > 1:
                m.Add(sum(vs) <= 1)
    # Order within a step: a robot entering a cell that another robot occupied before the step
    # moves after it. Acyclic by construction: no swaps, no rotations.
    n = len(models)
    for t in range(1, H + 1):
        order = [m.NewIntVar(0, max(n - 1, 0), f"o{r}_{t}") for r in range(n)]
        enter: list[dict[int, cp_model.IntVar]] = []
        occ: list[dict[int, cp_model.IntVar]] = []
        for r, g in enumerate(models):
            en: dict[int, list[cp_model.IntVar]] = {}
            for (_u, w, tt), var in mv[r].items():
                c = g.cells[w]
                if tt == t and 0 < c < D:
                    en.setdefault(c, []).append(var)
            oc: dict[int, list[cp_model.IntVar]] = {}
            for (s, tt), var in at[r].items():
                c = g.cells[s]
                if tt == t - 1 and 0 < c < D:
                    oc.setdefault(c, []).append(var)
            enter.append({c: _or(m, vs) for c, vs in en.items()})
            occ.append({c: _or(m, vs) for c, vs in oc.items()})
        for r in range(n):
            for c, e_lit in enter[r].items():
                for q in range(n):
                    if q != r and c in occ[q]:
                        m.Add(order[q] + 1 <= order[r]).OnlyEnforceIf([e_lit, occ[q][c]])
    done = []
    for t in range(H + 1):
        lits = [at[r].get((g.marked, t)) for r, g in enumerate(models)]
        if any(x is None for x in lits):
            continue
        dvar = m.NewBoolVar(f"done{t}")
        for x in lits:
            m.Add(dvar <= x)
        done.append(dvar)
    m.Maximize(sum(done))
    if hint:
        _hint(m, models, at, mv, hint)
    solver: Any = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = time_limit
    solver.parameters.num_workers = workers
    solver.parameters.random_seed = seed
    st = solver.Solve(m)
    secs = time.perf_counter() - t0
    if st not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return BaselineResult("cp-sat optimum", "unknown", None, lb, secs)
    span = H + 1 - round(solver.ObjectiveValue())
    bound = max(lb, H + 1 - int(solver.BestObjectiveBound() + 1e-6))
    moves_at: dict[int, list[tuple[int, Event]]] = {}
    for r, g in enumerate(models):
        for (u, w, t), var in mv[r].items():
            if solver.Value(var):
                e = g.event_to(u, w)
                moves_at.setdefault(t, []).append((r, e))
    steps = order_steps(models, [moves_at[t] for t in sorted(moves_at)])
    status = "optimal" if st == cp_model.OPTIMAL else "feasible"
    return BaselineResult("cp-sat optimum", status, span, span if status == "optimal" else bound,
                          secs, steps)


def _or(m: Any, vs: list[Any]) -> Any:
    """A literal equal to the sum of at most one true literal among ``vs``."""
    if len(vs) == 1:
        return vs[0]
    b = m.NewBoolVar("")
    m.Add(sum(vs) == b)
    return b


def _hint(m: Any, models: Sequence[RobotModel], at: list, mv: list,
          steps: Sequence[Sequence[Event]]) -> None:
    index = {g.robot: r for r, g in enumerate(models)}
    pos = [g.initial for g in models]
    hist = [[(pos[r], 0)] for r in range(len(models))]
    for t, step in enumerate(steps, start=1):
        for e in step:
            r = index[e // 10]
            nxt = models[r].after(pos[r], e)
            key = (pos[r], nxt, t)
            if key in mv[r]:
                m.AddHint(mv[r][key], 1)
            pos[r] = nxt
        for r in range(len(models)):
            hist[r].append((pos[r], t))
    for r in range(len(models)):
        for s, t in hist[r]:
            if (s, t) in at[r]:
                m.AddHint(at[r][(s, t)], 1)


def schedule_paths(
    models: Sequence[RobotModel],
    paths: Sequence[Sequence[int]],
    *,
    time_limit: float = 10.0,
    workers: int = 2,
    hint_steps: Sequence[Sequence[Event]] | None = None,
    seed: int = 0,
) -> BaselineResult:
    """The shortest schedule of fixed paths: cells as unary resources (CP-SAT NoOverlap, see
    :func:`fleet.supervision.retime.schedule`)."""
    got = schedule(models, paths, seconds=time_limit, workers=workers, hint_steps=hint_steps,
                   seed=seed)
    return BaselineResult("path schedule", got.status, got.makespan, got.bound, got.seconds,
                          got.steps)


def prioritized_plan(
    models: Sequence[RobotModel], *, order: Sequence[int] | None = None, max_steps: int | None = None
) -> BaselineResult:
    """Prioritized planning (Cap et al. 2015): robots one by one, each the earliest-arriving
    space-time path around the robots planned before it (waiting allowed, same step rule).

    ``order``: robot indices, default longest trip first. Incomplete: may report ``failed``.
    """
    t0 = time.perf_counter()
    n = len(models)
    D = models[0].delivery if models else 0
    if sum(g.num_states * g.trip_length() for g in models) > MAX_PRIORITIZED_PAIRS:
        # Each robot's search visits about every state at every step of its trip: beyond
        # this it takes minutes (one robot across a 1000 x 1000 map: 3.4 million); no verdict.
        return BaselineResult("prioritized planning", "too large", None, None,
                              time.perf_counter() - t0)
    if order is None:
        order = sorted(range(n), key=lambda r: (-models[r].trip_length(), models[r].robot))
    limit = max_steps or (sum(g.trip_length() for g in models) + 1)
    occ: dict[tuple[int, int], int] = {}  # (t, cell) -> robot
    moves_at: dict[int, list[tuple[int, Event, int, int]]] = {}  # t -> (robot, event, src, dst)
    for r in order:
        g = models[r]
        parent: dict[tuple[int, int], tuple[int, Event] | None] = {(g.initial, 0): None}
        frontier = [g.initial]
        found = None
        for t in range(1, limit + 1):
            nxt_frontier: list[int] = []
            step = moves_at.get(t, [])
            leaving = {src: q for q, _, src, _ in step if 0 < src < D}
            entering = {dst: q for q, _, _, dst in step if 0 < dst < D}
            for s in frontier:
                here = g.cells[s]
                options = [(None, s)] + [(e, w) for e, w in g.succ[s]]
                for e, w in options:
                    c = g.cells[w]
                    if (w, t) in parent:
                        continue
                    if 0 < c < D and (t, c) in occ:
                        continue
                    if e is not None and 0 < c < D and (t - 1, c) in occ:
                        q = occ[(t - 1, c)]
                        if c not in leaving or leaving[c] != q:
                            continue
                        # Following q; a robot entering our cell must not lead back to q.
                        p = entering.get(here)
                        if p is not None and _reaches(step, D, p, q):
                            continue
                        if p == q:
                            continue  # swap
                    if e is None and 0 < here < D and here in entering:
                        continue
                    parent[(w, t)] = (s, e) if e is not None else (s, -1)
                    if w == g.marked:
                        found = (w, t)
                        break
                    nxt_frontier.append(w)
                if found:
                    break
            if found:
                break
            frontier = nxt_frontier
        if found is None:
            return BaselineResult("prioritized planning", "failed", None, None,
                                  time.perf_counter() - t0)
        w, t = found
        seq = []
        while parent[(w, t)] is not None:
            s, e = parent[(w, t)]  # type: ignore[misc]
            seq.append((s, e, w, t))
            w, t = s, t - 1
        for s, e, w2, t2 in reversed(seq):
            c = g.cells[w2]
            if 0 < c < D:
                occ[(t2, c)] = r
            if e != -1:
                moves_at.setdefault(t2, []).append((r, e, g.cells[s], c))
        if 0 < g.cells[g.initial] < D:
            occ[(0, g.cells[g.initial])] = r
    steps_raw = [[(r, e) for r, e, _, _ in moves_at[t]] for t in sorted(moves_at)]
    steps = order_steps(models, steps_raw)
    span = max(moves_at, default=0)
    return BaselineResult("prioritized planning", "feasible", span, None,
                          time.perf_counter() - t0, steps)


def _reaches(step: list[tuple[int, Event, int, int]], D: int, p: int, q: int) -> bool:
    """In this step's planned moves, must robot p move before robot q (p leads q, transitively)?"""
    src_of = {r: src for r, _, src, _ in step}
    follower_of: dict[int, int] = {}
    for r, _, _, dst in step:
        for r2, s2 in src_of.items():
            if s2 == dst and 0 < dst < D and r2 != r:
                follower_of[r2] = r
    seen, cur = set(), p
    while cur in follower_of and cur not in seen:
        seen.add(cur)
        cur = follower_of[cur]
        if cur == q:
            return True
    return p == q
