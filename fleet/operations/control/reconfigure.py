"""Online reconfiguration: a new supervisor for the robots in play after a change (paper 3.3).

:func:`recompute` is a function of the fleet's state and the change. It climbs a ladder of
searches and stops at the first that gives a plan:

1. incremental (:func:`~fleet.operations.control.incremental.extend`): the plan in force kept
   for the robots it still describes, the others planned around it; with failed robots' cells
   first as obstacles only until their rescuers dock, then for good; robots whose routes the
   change cut get detour automata once (at most :data:`CUT_OFF_DETOURS` of them);
2. PIBT for the whole fleet (:data:`PIBT_SECONDS`), first when most robots stand on the grid,
   else after a search failed;
3. iSupCon for the whole fleet, retried once with :data:`EXTENDED_BUDGET` times the budget
   when it runs out, and with detour automata (escalating by :data:`SLACK_STEP` up to
   :data:`~fleet.operations.control.incremental.MAX_SLACK`) for the robots it names;
4. a last, longer space-time search in which robots back off (:data:`YIELD_SECONDS`).

Only iSupCon's proof that the widest automata admit no supervisor makes tasks impossible (their
robots give up and the ladder starts again without them); a search that ran out of budget is no
verdict, and the robots hold with no plan until the next change. A robot that can no longer
reach its item or goal is reported for that task and leaves by the nearest goal it can reach
(:func:`abandon`). Every plan returned is complete (every robot reaches delivery), hence
nonblocking, and the controller replays it through the independent verifier before execution.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from fleet.errors import (
    BudgetExceededError,
    NoSupervisorError,
    UnreachableError,
    VerificationError,
)
from fleet.models.automaton import AT_ITEM, TO_GOAL, GridPaths, RobotModel
from fleet.operations.control.incremental import MAX_SLACK, Rest, extend
from fleet.operations.control.recorder import Recorder
from fleet.operations.control.remodel import PathCache, build_together, model_for, sidings
from fleet.operations.control.state import FleetState, RobotStatus
from fleet.operations.records import OrderStatus, Recomputation
from fleet.physical.dependency import Reusable
from fleet.physical.moves import Move
from fleet.supervision.budget import Budget
from fleet.supervision.isupcon import isupcon, mostly_on_grid, pibt_supervisor, yielding_supervisor
from fleet.supervision.replan import reachable_cells
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.verify import VerificationReport, verify_supervisor
from fleet.types import Cell, RobotId, Task

__all__ = [
    "CUT_OFF_DETOURS", "DETOUR_CORE", "EXTENDED_BUDGET", "PIBT_SECONDS", "PORTFOLIO_EVENTS",
    "RECOMPUTE_SECONDS", "RECOMPUTE_STATES", "SLACK_STEP", "YIELD_SECONDS",
    "Change", "Reconfiguration", "abandon", "check_plan", "recompute", "safe_to_run",
]

SLACK_STEP = 4
"""Detour allowance added per failed attempt: more freedom makes certification easier."""
RECOMPUTE_STATES = 200_000
RECOMPUTE_SECONDS = 5.0
"""Search budget of one online recomputation attempt (states and seconds). The seconds are a
backstop: the states run out first (200,000 take well under a second at 1,000 robots), so that
what a recomputation finds does not depend on the machine's speed or load. With 1 s, a loaded
machine cut searches that an idle one finished, and the same seeded 1,000-robot hour took
different courses."""
EXTENDED_BUDGET = 20
"""An attempt that runs out of budget is no verdict: it is retried once with this many times the
budget (a first plan for 1,000 robots takes several seconds) before detours or giving up."""
CUT_OFF_DETOURS = 8
"""An incremental replan whose robots on the grid are cut off by the kept plans gives them
detour automata and tries again only if there are at most this many (a detour automaton of a
long trip on a large map takes up to half a second to build: 50 robots cut off by a failure
among 1,000 cost 20 s); beyond, the whole fleet is planned afresh."""
DETOUR_CORE = 32
"""A search out of budget escalates detours only for an uncertified core of at most this many
robots (building and searching detour models for hundreds of robots costs minutes and rarely
helps); beyond, the recomputation gives up without a verdict and the robots hold."""
PIBT_SECONDS = 10.0
"""Seconds of a PIBT search for the whole fleet (:mod:`fleet.supervision.pibt`), tried once per
recomputation: first when most robots stand on the grid, else after the first search fails
(1,000 robots on the large map take 2-4 s)."""
YIELD_SECONDS = 60.0
"""Seconds of the last space-time search, with robots backing off, once the searches before it
(with :data:`EXTENDED_BUDGET` and detours) ran out or found no supervisor for their automata:
before the robots hold with no plan or a task is declared impossible."""
PORTFOLIO_EVENTS = 5_000
"""Online, iSupCon tries every entry rule (its ``entry="auto"``) only while the robots' remaining
trips add up to at most this many events; beyond, the longest-trip-first rule alone. In a 300 s
run of the large warehouse (200 robots, seed 0) the portfolio made the run 1.6 x slower and gave
the same deliveries and latencies."""


@dataclass(frozen=True)
class Change:
    """What a recomputation answers: when, why, and the cell it concerns (a box or a failed
    robot), if any."""

    time: float
    cause: str
    cell: Cell | None = None


@dataclass(frozen=True)
class Reconfiguration:
    """The outcome of :func:`recompute`."""

    sup: Supervisor | None
    """The new plan; ``None``: nothing to plan, or the robots hold (a search gave up)."""
    reusable: Mapping[RobotId, list[Move]] | Reusable | None = None
    """Scheduled moves of the plan in force that ``sup`` keeps unchanged (its schedule reuses
    them)."""


@dataclass
class _Ladder:
    """How far a recomputation has climbed (see the module docstring)."""

    waiting: dict[Cell, RobotId]
    """Failed robots' cells that are obstacles only until their rescuers dock."""
    attempts: list[str] = field(default_factory=list)
    """The fleet-wide searches that failed, with why."""
    detoured: list[RobotId] = field(default_factory=list)
    """Cut-off robots given detours for the incremental replan."""
    scale: int = 1
    """Budget multiplier: :data:`EXTENDED_BUDGET` after an attempt ran out of budget."""
    pibt_tried: bool = False
    yield_tried: bool = False
    spent: float = 0.0
    """Seconds of the searches so far."""


def check_plan(state: FleetState, sup: Supervisor) -> VerificationReport:
    """The independent verifier on ``sup`` against the grid now: boxes and parked robots as
    obstacles, failed robots' cells as obstacles until their rescuers dock."""
    waiting = state.awaiting_rescue()
    return verify_supervisor(sup, layout=state.layout, blocked=state.blocked() - waiting.keys(),
                             until_docked=waiting)


def safe_to_run(state: FleetState, sup: Supervisor, recorder: Recorder, now: float) -> bool:
    """The check before any plan is executed: a linear replay by the independent verifier.

    Every event must be a legal move of its robot onto a cell it may enter (no box, no failed
    robot but the one it rescues), no two robots may share a cell, and the plan must end with
    every robot delivered. A plan that fails is not executed: it is recorded in the
    recorder's ``rejected_plans`` and the robots hold (robots waiting for ever are then counted
    as deadlocks). With the environment variable ``FLEET_STRICT`` set (the test suite sets
    it) a :class:`~fleet.errors.VerificationError` is raised instead.
    """
    rep = check_plan(state, sup)
    if rep.ok:
        return True
    recorder.rejected(
        {"time": now, "robots": len(sup.models), "problem": rep.problems[0]},
        f"t={now:.1f}: plan rejected by the pre-execution check "
        f"({rep.problems[0]}); the robots hold")
    if os.environ.get("FLEET_STRICT"):
        raise VerificationError(
            f"t={now:g}: a plan for {len(sup.models)} robots failed the pre-execution "
            f"check: {'; '.join(rep.problems[:3])}"
        )
    return False


def recompute(
    state: FleetState, change: Change, prev: Supervisor | None, rest: Rest | None, *,
    paths: PathCache, recorder: Recorder, mode: str, seed: int,
) -> Reconfiguration:
    """A new plan for every active robot from ``state`` after ``change`` (``prev``: the rest of
    the plan in force, if any; ``rest``: that rest as read off its schedule).

    The detour allowances of the ladder's attempts are kept in ``state.slack`` for the
    recomputation that needs them: once it has a plan they are dropped, so a robot whose
    automaton is rebuilt later gets its shortest paths again (a detour automaton it still has
    is kept while nothing touches it, as a wider one than needed is still valid). Each
    recomputation is recorded in ``recorder``.
    """
    out = _recompute(state, change, prev, rest, paths, recorder, mode, seed)
    if out.sup is not None:
        state.slack.clear()
    return out


def _recompute(
    state: FleetState, change: Change, prev: Supervisor | None, rest: Rest | None,
    paths: PathCache, recorder: Recorder, mode: str, seed: int,
) -> Reconfiguration:
    t, cause = change.time, change.cause
    state.replan = False  # every robot in play, a replacement just released too, is planned
    # The robots whose current models use the changed cell (recorded before any rebuild).
    touched = {
        r for r, rb in state.robots.items()
        if change.cell is not None and rb.status is RobotStatus.ACTIVE and rb.model is not None
        and change.cell in reachable_cells(rb.model, rb.state)
    }
    # First the failed robots' cells as obstacles only until their rescuers dock: the robots
    # keep their automata and wait for the rescue where their plans cross such a cell.
    ladder = _Ladder(state.awaiting_rescue() if prev is not None and mode == "default" else {})

    def done(sup: Supervisor, outcome: str, robots: int, seconds: float,
             affected: tuple[RobotId, ...],
             reusable: Mapping[RobotId, list[Move]] | Reusable | None = None) -> Reconfiguration:
        backed = _adopt(state, sup)
        recorder.recomputation(Recomputation(
            t, cause, robots, affected, sup.num_states, sup.makespan_rounds, seconds,
            outcome + _backed(backed), backed))
        return Reconfiguration(sup, reusable)

    while True:
        blocked = state.blocked() - ladder.waiting.keys()
        grid = paths(frozenset(blocked))
        fleet = _models(state, grid, t, cause)
        if fleet is None:
            continue  # a robot gave its task up: the models again, without it
        models, initial = fleet
        if not models:
            return Reconfiguration(None)
        t0 = time.perf_counter()
        held = _grid_state(models, initial, blocked)
        if prev is None and held == state.gave_up_on:
            # Nothing on the grid changed since a search gave up on this very state (new
            # robots only wait in the waiting area): it would give up again.
            recorder.recomputation(Recomputation(
                t, cause, len(models), (), 0, 0, time.perf_counter() - t0,
                "gave up (no verdict), the robots hold: the grid is as when the last "
                "search gave up"))
            return Reconfiguration(None)
        touched_now = tuple(sorted(touched))
        if prev is not None and not ladder.attempts and mode == "default":
            ext = extend(state, paths, prev, models, initial, ladder.waiting,
                         sidings(state, grid), rest, (RECOMPUTE_STATES, RECOMPUTE_SECONDS))
            sup = ext.sup
            if sup is not None and ladder.waiting and not check_plan(state, sup).ok:
                # A plan waiting for a rescue is checked before use (its hold is the newest
                # part of the planner): if it let a robot into a failed robot's cell before
                # the rescuer docks, the cells become obstacles for good, as below.
                sup = None
            if sup is not None:
                return done(sup, _incremental_outcome(sup, ladder), len(models),
                            ladder.spent + time.perf_counter() - t0, touched_now,
                            ext.reusable)
            ladder.spent += time.perf_counter() - t0
            t0 = time.perf_counter()
            if ladder.waiting:
                # Waiting for the rescues did not fit: the failed robots' cells become
                # obstacles for good (the robots crossing them get new automata).
                ladder.waiting = {}
                continue
            cut_off = [r for r in ext.cut if state.slack.get(r, 0) < MAX_SLACK]
            if cut_off and not ladder.detoured and len(cut_off) <= CUT_OFF_DETOURS:
                # The robots whose routes the change cut, stuck among the kept plans, get
                # detour models (the widest at once: in dense traffic narrower ones rarely
                # help) and the incremental replan is tried once more before a replan of
                # the whole fleet.
                for r in cut_off:
                    state.slack[r] = MAX_SLACK
                ladder.detoured = cut_off
                continue
        if mode == "default" and not ladder.pibt_tried and (
                ladder.attempts or mostly_on_grid(models, initial)):
            # The whole fleet, mostly on the grid, or after a search that failed: PIBT, in
            # which robots pushed out of their cells back off (fast at any size; nothing is
            # concluded if it gives up).
            ladder.pibt_tried = True
            t0 = time.perf_counter()
            sup = pibt_supervisor(models, initial, sidings(state, grid),
                                  Budget(None, PIBT_SECONDS), seed)
            ladder.spent += time.perf_counter() - t0
            if sup is not None:
                return done(sup, "ok by PIBT" + (f" after: {ladder.attempts[0]}"
                                                 if ladder.attempts else ""),
                            len(models), ladder.spent, touched_now)
        work = sum(m.remaining[q] for m, q in zip(models, initial, strict=True))
        scale = ladder.scale
        try:
            sup = isupcon(models, mode=mode, seed=seed,
                          max_states=RECOMPUTE_STATES * scale,
                          time_limit=RECOMPUTE_SECONDS * scale, initial=initial,
                          entry="auto" if work <= PORTFOLIO_EVENTS else "longest",
                          # (robots back off in the first attempt; after that in the
                          # last, longer one below)
                          sidings=sidings(state, grid) if mode == "default" and scale == 1
                          else None,
                          pibt=False,  # (PIBT is this ladder's own rung, above)
                          retime=0)  # (online, a recomputation's latency comes first)
        except (NoSupervisorError, BudgetExceededError) as exc:
            if isinstance(exc, NoSupervisorError):
                # Faithful Algorithm 1 "giving up" proves nothing (exc.proven is False).
                kind = "no supervisor" if getattr(exc, "proven", True) else "gave up"
            else:
                kind = "budget"
            ladder.spent += time.perf_counter() - t0
            ladder.attempts.append(f"{kind}: {exc}")
            if kind == "budget" and scale == 1:
                ladder.scale = EXTENDED_BUDGET  # no verdict yet: search longer before detours
                continue
            named = exc.robots or tuple(m.robot for m in models)
            core = tuple(getattr(exc, "core", ())) or named
            if any(state.slack.get(r, 0) < MAX_SLACK for r in core) and (
                    kind != "budget" or len(core) <= DETOUR_CORE):
                # Shortest paths cannot get these robots past each other: allow the whole
                # uncertified core detours (escalating), then retry.
                for r in core:
                    state.slack[r] = min(state.slack.get(r, 0) + SLACK_STEP, MAX_SLACK)
                continue
            if mode == "default" and not ladder.yield_tried:
                # Last, before the robots hold with no plan or a task is declared impossible:
                # a longer space-time search in which robots back off to let others pass (a
                # jam the searches above could not untangle; their "no supervisor" is a
                # proof for automata that never back off).
                ladder.yield_tried = True
                t0 = time.perf_counter()
                sup = yielding_supervisor(models, initial, sidings(state, grid),
                                          Budget(None, YIELD_SECONDS))
                ladder.spent += time.perf_counter() - t0
                if sup is not None:
                    return done(sup, "ok by the longer space-time search after: "
                                f"{ladder.attempts[0]}", len(models), ladder.spent,
                                touched_now)
            if kind != "no supervisor":
                # No verdict: nobody's task is impossible. The robots hold where they are
                # (no plan) and the next change plans them again.
                recorder.recomputation(Recomputation(
                    t, cause, len(models), tuple(named), 0, 0, ladder.spent,
                    "gave up (no verdict), the robots hold until the next change: "
                    f"{ladder.attempts[-1]}"))
                state.gave_up_on = held
                return Reconfiguration(None)
            recorder.recomputation(Recomputation(
                t, cause, len(models), tuple(named), 0, 0, ladder.spent, ladder.attempts[-1]))
            ladder.spent, ladder.attempts = 0.0, []
            for r in named:
                state.give_up(r, t, f"{kind} after {cause}")
            continue
        dt = ladder.spent + time.perf_counter() - t0
        if not ladder.attempts:
            outcome = "ok"
        elif state.slack:
            outcome = (f"ok with detours (slack up to {max(state.slack.values())}) after: "
                       f"{ladder.attempts[0]}")
        else:
            outcome = f"ok with {EXTENDED_BUDGET} x the budget after: {ladder.attempts[0]}"
        return done(sup, outcome, len(models), dt,
                    touched_now if change.cell is not None else ())


def _models(
    state: FleetState, grid: GridPaths, t: float, cause: str,
) -> tuple[list[RobotModel], list[int]] | None:
    """The automata of the active robots and their local states; ``None`` if a robot could not
    reach its item or goal any more and gave its task up (the caller builds them again)."""
    models: list[RobotModel] = []
    initial: list[int] = []
    robots = list(state.active())
    fresh, kept = build_together(state, robots, grid)
    for r in robots:
        try:
            m, q = model_for(state, r, grid, fresh.get(r), kept=r in kept)
        except UnreachableError as exc:
            if not abandon(state, r, grid, f"impossible after {cause}: {exc}"):
                state.give_up(r, t, f"impossible after {cause}: {exc}")
            return None
        models.append(m)
        initial.append(q)
    return models, initial


def _incremental_outcome(sup: Supervisor, ladder: _Ladder) -> str:
    if ladder.detoured:
        return f"ok with detours for {len(ladder.detoured)} cut-off robots"
    if sup.stats.method == "rescue-woven":
        return "ok, the rescuer woven into the plan, every other robot's moves kept"
    if sup.stats.method == "woven":
        return "ok, the robots needing new plans woven into the plan, the others' moves kept"
    return "ok"


def _grid_state(
    models: list[RobotModel], initial: list[int], blocked: set[Cell]
) -> tuple[frozenset[tuple[RobotId, int, Cell]], frozenset[Cell]]:
    """What a search from scratch sees on the grid: each robot there with its model size and
    cell, and the blocked cells (robots in the waiting area can always wait)."""
    robots = frozenset((m.robot, m.num_states, m.cells[q])
                       for m, q in zip(models, initial, strict=True)
                       if 0 < m.cells[q] < m.delivery)
    return robots, frozenset(blocked)


def _adopt(state: FleetState, sup: Supervisor) -> tuple[RobotId, ...]:
    """Record the automata of ``sup`` for robots whose automaton the planner replaced (they
    back off to let others pass); those robots."""
    out = []
    for m, q in zip(sup.models, sup.initial, strict=True):
        rb = state.robots[m.robot]
        if rb.model is not m:
            rb.model, rb.state = m, q
            out.append(m.robot)
    return tuple(out)


def _backed(robots: tuple[RobotId, ...]) -> str:
    """The outcome's note on robots backing off."""
    return f"; {len(robots)} robots back off to let others pass" if robots else ""


def abandon(state: FleetState, r: RobotId, paths: GridPaths, note: str) -> bool:
    """Report r's task impossible (or hand its order back, with ``state.hand_back``) and send r
    off the grid by the nearest goal it can reach.

    Returns False if r is not on the grid or no goal cell is reachable (then it parks).
    """
    rb = state.robots[r]
    layout = state.layout
    if not (0 < rb.cell < layout.delivery) or rb.task.rescue:
        return False
    in_shelf = rb.phase == AT_ITEM and layout.access == "above-below"
    exit_cell = layout.below(rb.cell) if in_shelf else rb.cell
    if not exit_cell or not paths.passable[exit_cell]:
        return False
    dist = paths.dist(exit_cell)
    goals = [(int(dist[g]), g) for g in layout.allowed_goals() if paths.passable[g]]
    goals = [x for x in goals if x[0] < np.iinfo(np.int32).max]
    if not goals or (rb.task.goal == min(goals)[1] and not in_shelf):
        return False
    g = min(goals)[1]
    old = rb.task
    # In its shelf cell the robot still has to leave south; elsewhere it drops the item.
    rb.task = Task(r, old.start, g, item=old.item if in_shelf else None)
    if not in_shelf:
        rb.phase = TO_GOAL
    order = state.order_of(r)
    if order is not None and order.status is OrderStatus.OPEN:
        if state.hand_back:  # (a dispatcher serves it again once the way may be open)
            order.status = OrderStatus.RETURNED
            order.note = f"{note}; the robot leaves by goal {g}; handed back to the dispatcher"
            state.returned.append((order.order, frozenset(state.blocked())))
        else:
            order.status = OrderStatus.IMPOSSIBLE
            order.note = f"{note}; the robot leaves by goal {g}"
    return True
