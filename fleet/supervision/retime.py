"""The best timing of a plan's paths: each cell a unary resource (OR-Tools CP-SAT).

A prioritized plan fixes, for every cell, the order in which robots pass it: a robot planned
late yields to everyone planned before it, even where letting it go first would end the plan
sooner. On small, dense fleets (the case-study layout at 10-25 robots) that costs 5-20 % of the
makespan, while the paths themselves are rarely the problem: re-timing the same paths optimally
comes within a few percent of the optimum over all plans (BENCHMARKS.md). :func:`retime_plan`
does that re-timing: robots keep their paths (states of their own automata), and CP-SAT chooses
when each move happens, with each grid cell an interval resource (a robot holds a cell from the
step it enters until the step it leaves, the next one may enter in that step: following is
allowed), swaps excluded, and rotations (three or more robots moving round a cycle in one step,
found when the steps are ordered) cut and solved again.

The result is a plan again: every robot along its own automaton, one move per robot per step,
no two robots in a cell, the moves of a step ordered leader first. :func:`retime_plan` returns it
only if the independent verifier accepts it and it is shorter; else the plan stands.

CP-SAT runs on one worker with a limit in *deterministic* time (its own measure of work, the same
on every machine), so the same inputs give the same plan anywhere; a wall-clock deadline is only
a backstop.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, NamedTuple

from fleet.errors import FleetError
from fleet.models.automaton import RobotModel
from fleet.types import Event

__all__ = ["PathSchedule", "order_steps", "plan_paths", "retime_plan", "schedule"]


class _Cycle(FleetError):
    def __init__(self, moves: list[tuple[int, Event, int, int]]) -> None:
        super().__init__("the moves of a step form a cycle")
        self.moves = moves


class PathSchedule(NamedTuple):
    """What :func:`schedule` found."""

    status: str
    """``optimal``, ``feasible`` (with ``bound``) or ``unknown`` (nothing within the limit)."""
    makespan: int | None
    bound: int | None
    steps: list[list[Event]]
    seconds: float


def plan_paths(
    models: Sequence[RobotModel], plan: Sequence[Event], initial: Sequence[int] | None = None,
) -> list[list[int]]:
    """Each robot's sequence of local states along ``plan`` (its state in ``initial``, default
    its initial state, first)."""
    index = {g.robot: r for r, g in enumerate(models)}
    paths = [[g.initial] for g in models] if initial is None else [[q] for q in initial]
    for e in plan:
        r = index[e // 10]
        paths[r].append(models[r].after(paths[r][-1], e))
    return paths


def order_steps(
    models: Sequence[RobotModel], steps: Sequence[Sequence[tuple[int, Event]]],
    initial: Sequence[int] | None = None,
) -> list[list[Event]]:
    """Order each step's moves so that a robot entering a vacated cell follows its leader.

    ``steps[t]`` holds ``(robot index, event)`` pairs; the robots start in ``initial`` (default:
    their initial states). Raises an internal error on a cycle.
    """
    pos = [m.initial for m in models] if initial is None else list(initial)
    delivery = models[0].delivery if models else 0
    out: list[list[Event]] = []
    for step in steps:
        info = []
        for i, e in step:
            nxt = models[i].after(pos[i], e)
            info.append((i, e, models[i].cells[pos[i]], models[i].cells[nxt]))
        src = {a: k for k, (_, _, a, _) in enumerate(info) if 0 < a < delivery}
        # Kahn's algorithm on "leader before follower" (a follower enters its leader's cell).
        leader = {k: src[info[k][3]] for k in range(len(info)) if src.get(info[k][3], k) != k}
        followers: dict[int, list[int]] = {}
        for k, ld in leader.items():
            followers.setdefault(ld, []).append(k)
        placed = [k for k in range(len(info)) if k not in leader]
        for k in placed:
            placed.extend(followers.get(k, []))
        if len(placed) != len(info):
            raise _Cycle([info[k] for k in range(len(info)) if k not in set(placed)])
        out.append([info[k][1] for k in placed])
        for i, e, _, _ in info:
            pos[i] = models[i].after(pos[i], e)
    return out


def schedule(
    models: Sequence[RobotModel],
    paths: Sequence[Sequence[int]],
    *,
    seconds: float | None = 10.0,
    work: float | None = None,
    workers: int = 2,
    hint_steps: Sequence[Sequence[Event]] | None = None,
    seed: int = 0,
    horizon: int | None = None,
) -> PathSchedule:
    """The shortest schedule of fixed ``paths`` (local states per robot, from its state now).

    ``seconds`` bounds the wall time of each solve, ``work`` its deterministic time (CP-SAT's
    machine-independent measure; with ``workers=1`` the result is then the same on every
    machine); ``hint_steps`` is a known schedule of the same paths (each step's events);
    ``horizon`` a number of steps some schedule fits in (default: one robot after another)."""
    from ortools.sat.python import cp_model

    t0 = time.perf_counter()
    D = models[0].delivery if models else 0
    H = sum(len(p) - 1 for p in paths) + 1 if horizon is None else horizon
    m: Any = cp_model.CpModel()
    arr: list[list[Any]] = []
    by_cell: dict[int, list[object]] = {}
    for r, (g, p) in enumerate(zip(models, paths, strict=True)):
        # Move k comes after the k - 1 before it and leaves room for the rest before H.
        n = len(p) - 1
        a = [m.NewIntVar(k, H - n + k, f"a{r}_{k}") for k in range(n + 1)]
        m.Add(a[0] == 0)
        for k in range(len(p) - 1):
            m.Add(a[k + 1] >= a[k] + 1)
        for k in range(len(p) - 1):
            c = g.cells[p[k]]
            if 0 < c < D:
                size = m.NewIntVar(1, H, f"d{r}_{k}")
                by_cell.setdefault(c, []).append(m.NewIntervalVar(a[k], size, a[k + 1], ""))
        arr.append(a)
    for ivs in by_cell.values():
        if len(ivs) > 1:
            m.AddNoOverlap(ivs)
    # No swaps: two robots crossing one edge in opposite directions never do it in one step.
    edges: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for r, (g, p) in enumerate(zip(models, paths, strict=True)):
        for k in range(len(p) - 1):
            a_, b_ = g.cells[p[k]], g.cells[p[k + 1]]
            if 0 < a_ < D and 0 < b_ < D:
                edges.setdefault((a_, b_), []).append((r, k + 1))
    for (a_, b_), users in edges.items():
        for r, k in users:
            for q, j in edges.get((b_, a_), []):
                if r < q:
                    m.Add(arr[r][k] != arr[q][j])
    span = m.NewIntVar(0, H, "makespan")
    for a in arr:
        m.Add(span >= a[-1])
    m.Minimize(span)
    if hint_steps:
        index = {g.robot: r for r, g in enumerate(models)}
        k_of = [0] * len(models)
        for t, step in enumerate(hint_steps, start=1):
            for e in step:
                r = index[e // 10]
                k_of[r] += 1
                m.AddHint(arr[r][k_of[r]], t)
    solver: Any = cp_model.CpSolver()
    if seconds is not None:
        solver.parameters.max_time_in_seconds = max(seconds, 0.0)
    if work is not None:
        solver.parameters.max_deterministic_time = work
    solver.parameters.num_workers = workers
    solver.parameters.random_seed = seed
    initial = [p[0] for p in paths]
    for _ in range(20):  # rotations (cycles of >= 3 robots) are cut lazily
        st = solver.Solve(m)
        if st not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            return PathSchedule("unknown", None, None, [], time.perf_counter() - t0)
        moves_at: dict[int, list[tuple[int, Event]]] = {}
        for r, (g, p) in enumerate(zip(models, paths, strict=True)):
            for k in range(len(p) - 1):
                e = g.event_to(p[k], p[k + 1])
                moves_at.setdefault(solver.Value(arr[r][k + 1]), []).append((r, e))
        try:
            steps = order_steps(models, [moves_at[t] for t in sorted(moves_at)], initial)
        except _Cycle as cyc:
            ts = []
            for r, _, _, _ in cyc.moves:
                k = next(k for k in range(1, len(paths[r])) if solver.Value(arr[r][k]) in moves_at
                         and any(rr == r for rr, _ in moves_at[solver.Value(arr[r][k])]))
                ts.append(arr[r][k])
            b = [m.NewBoolVar("") for _ in ts[1:]]
            for x, bb in zip(ts[1:], b, strict=True):
                m.Add(x != ts[0]).OnlyEnforceIf(bb)
            m.AddBoolOr(b)
            continue
        span_v = int(solver.Value(span))
        status = "optimal" if st == cp_model.OPTIMAL else "feasible"
        bound = int(solver.BestObjectiveBound()) if status == "feasible" else span_v
        return PathSchedule(status, span_v, bound, steps, time.perf_counter() - t0)
    return PathSchedule("unknown", None, None, [], time.perf_counter() - t0)


def retime_plan(
    models: Sequence[RobotModel], start: Sequence[int], plan: Sequence[Event],
    rounds: Sequence[int], *, work: float, deadline: float | None = None,
) -> tuple[list[Event], list[int]] | None:
    """The paths of ``plan`` (from ``start``, cut into ``rounds``) re-timed to end sooner:
    ``(plan, rounds)`` if CP-SAT finds a shorter schedule within ``work`` deterministic seconds
    (one worker) and the independent verifier accepts it, else ``None`` (see the module
    docstring). ``deadline`` (a ``time.perf_counter()`` reading) is a wall-clock backstop."""
    from fleet.supervision.supervisor import Supervisor
    from fleet.supervision.verify import verify_supervisor

    if not plan or work <= 0:
        return None
    seconds = None if deadline is None else deadline - time.perf_counter()
    if seconds is not None and seconds <= 0:
        return None
    steps, i = [], 0
    for n in rounds:
        steps.append(list(plan[i : i + n]))
        i += n
    got = schedule(models, plan_paths(models, plan, start), seconds=seconds, work=work,
                   workers=1, hint_steps=steps, horizon=len(rounds))
    if got.makespan is None or got.makespan >= len(rounds):
        return None
    new_rounds = [len(s) for s in got.steps if s]
    new_plan = [e for s in got.steps for e in s]
    if not verify_supervisor(Supervisor.from_plan(models, start, new_plan, new_rounds)).ok:
        return None  # pragma: no cover - the model's constraints are the verifier's rules
    return new_plan, new_rounds
