"""Incremental reconfiguration: the plan in force kept for the robots it still describes, the
others planned around it.

A change (new orders, a box, a failure) recomputes only the robots it affects: every robot
whose automaton and local state are those of the plan in force keeps its timed events, and
the others are planned around those reservations by space-time search (:func:`extend`). The
result is one complete plan in which every robot reaches delivery, so it is nonblocking by
construction; like every plan it is replayed by the independent verifier before execution.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from fleet.errors import BudgetExceededError, UnreachableError
from fleet.models.automaton import TO_GOAL, RobotModel
from fleet.operations.control.remodel import PathCache, model_for
from fleet.operations.control.state import FleetState
from fleet.physical.dependency import Reusable
from fleet.physical.moves import Move
from fleet.supervision.budget import Budget
from fleet.supervision.replan import WAY_WINDOW, in_the_way, replay, same_task
from fleet.supervision.reroute import continuation_model, turn_points
from fleet.supervision.rescue import rescue_plan
from fleet.supervision.spacetime import StuckError, yielding_plan
from fleet.supervision.supervisor import SearchStats, Supervisor
from fleet.supervision.timed import Timed, timed_events
from fleet.supervision.weave import weave
from fleet.supervision.yielding import Sidings
from fleet.types import Cell, RobotId

__all__ = ["MAX_SLACK", "WEAVE_MAX", "WIDEN_STEPS", "Rest", "Extension", "extend"]

MAX_SLACK = 8
"""Largest detour (extra events) given to robots that shortest paths cannot get past."""
WEAVE_MAX = 32
"""At most this many robots needing a new plan are woven into the running one, one by one
(each costs a pass over the plan), before the whole fleet is planned afresh."""
WIDEN_STEPS = 8
"""How many times an incremental replan whose robot on the grid is cut off by kept reservations
plans the kept robots in its way again, before the whole fleet is planned afresh."""


@dataclass(frozen=True)
class Rest:
    """The rest of an interrupted plan, read off its schedule once at the cut."""

    sup: Supervisor
    timed: dict[RobotId, Timed]
    """Each robot's timed events in ``sup``."""
    untaken: Mapping[RobotId, list[Move]] | Reusable
    """The scheduled moves not commanded yet (reusable by the next schedule)."""


@dataclass(frozen=True)
class Extension:
    """The outcome of :func:`extend`."""

    sup: Supervisor | None
    """The plan, ``None`` if the search gave up."""
    cut: list[RobotId]
    """Robots on the grid whose planned moves the change made illegal (cut off)."""
    reusable: Mapping[RobotId, list[Move]] | Reusable | None = None
    """The scheduled moves of the robots that kept their very automata (the next schedule
    reuses them), if ``sup`` comes from the space-time search."""


def extend(
    state: FleetState, paths: PathCache, prev: Supervisor, models: list[RobotModel], initial: list[int],
    waiting: dict[Cell, RobotId], sidings: Sidings, rest: Rest | None,
    limits: tuple[int, float],
) -> Extension:
    """The previous plan kept for the robots it still describes, the others planned around
    it by space-time search (:func:`~fleet.supervision.spacetime.prioritized_plan`), ``None`` if there
    is nothing to keep or that search gives up; and the robots on the grid whose planned
    moves the change made illegal (cut off).

    A robot keeps its timed events when its automaton and local state are those of the
    previous plan (:func:`~fleet.operations.control.remodel.model_for` keeps the automaton while the change blocks none of its
    cells), or when its automaton was rebuilt but still has those events from its state to
    delivery (a box beside the robot's route, not on it): they are then legal moves on cells
    that stay free. The robots dropped from the plan (delivered, failed, parked) only free
    reservations. New robots wait in the waiting area until the kept ones let them through,
    so a plan for them always exists; robots on the grid that need a new plan may be cut off
    by kept reservations: then such a robot is first rerouted (:func:`_reroute`), then
    planned first with the kept robots in its way (:func:`~fleet.supervision.replan.in_the_way`)
    planned again after it (up to :data:`WIDEN_STEPS` times). If that fails, robots whose
    automaton was rebuilt although the old one is still valid (a box cleared:
    the old routes stay free, only shorter ones appeared) take back the old automaton and
    plan, and the search is repeated; if that fails too, the whole fleet is planned afresh.
    With ``waiting`` (failed robots' cells -> their rescuers, left out of the models'
    obstacles) a failed robot holds its cell only until its rescuer docks: a rescuer not in
    the plan yet is planned first, and the kept robots that would enter the cell before
    it docks follow their plan up to there and are planned again after it.
    The result is one complete plan, so it is nonblocking by construction, and it is
    verified before execution like every plan.

    ``limits``: states and seconds of each search attempt. ``rest``: the rest of ``prev`` as read off its schedule at the cut, if ``prev`` is that
    rest (else each robot's timed events are derived from ``prev``'s rounds).
    """
    index = {m.robot: i for i, m in enumerate(models)}
    new = [index[r] for r in waiting.values() if r in index and r not in prev.robots]
    if len(new) == 1:
        # A robot just failed: the rescuer woven into the plan, everyone's moves kept.
        mine = next(c for c, r in waiting.items() if r == models[new[0]].robot)
        first = rescue_plan(prev, models, initial, new[0], set(waiting) - {mine})
        if first is not None:
            return Extension(Supervisor.from_plan(models, initial, *first, SearchStats(
                mode="default", method="rescue-woven")), [])
    old = {m.robot: (m, q) for m, q in zip(prev.models, prev.initial, strict=True)}
    untaken: Mapping[RobotId, list[Move]] | Reusable
    if rest is not None and rest.sup is prev:
        timed, untaken = rest.timed, rest.untaken
    else:
        timed = timed_events(prev.models, prev.initial, prev.rounds, prev.plan)
        untaken = {}
    keep: dict[int, Timed] = {}
    cut: list[RobotId] = []  # robots on the grid whose planned moves the change made illegal
    same: set[RobotId] = set()  # kept with the very same automaton: scheduled moves reusable
    revert: dict[int, tuple[RobotModel, int]] = {}
    prefix: dict[int, Timed] = {}
    routes: dict[int, tuple[list[Cell], Timed]] = {}
    blocked = state.blocked()
    for i, (m, q) in enumerate(zip(models, initial, strict=True)):
        o, t_old = old.get(m.robot), timed.get(m.robot)
        if o is None or not t_old:
            continue
        if o[0] is m and o[1] == q:
            keep[i] = t_old
            same.add(m.robot)
        elif (replayed := replay(m, q, t_old)) is not None:
            keep[i] = replayed
        else:
            # Its new route starts like the old one: follow that part as planned.
            prefix[i] = replay(m, q, t_old, whole=False) or []
            if 0 < m.cells[q] < m.delivery:
                routes[i] = ([m.cells[q]] + [o[0].cells[b] for _, _, b in t_old], t_old)
                if not state.robots[m.robot].task.rescue:
                    cut.append(m.robot)
            if same_task(o[0].task, state.robots[m.robot].task) and (
                    o[0].cell_set().isdisjoint(blocked)):
                revert[i] = o
    rescues = _wait_for_rescues(waiting, models, initial, keep, prefix)
    # Each attempt works on copies (planning around may give robots new automata); a
    # failed one is undone, so the robots' records match the automata of the plan in force.
    saved = _records(state, models)
    ms, qs, pf = list(models), list(initial), dict(prefix)
    budget = Budget(*limits)
    got = _plan_around(state, paths, ms, qs, dict(keep), prev, budget, pf, sidings, routes, rescues)
    expanded = budget.used
    if got is None and revert:
        _restore(state, saved)
        ms, qs, pf, kp = list(models), list(initial), dict(prefix), dict(keep)
        for i, (m, q) in revert.items():
            ms[i], qs[i] = m, q
            rb = state.robots[m.robot]
            rb.model, rb.state, rb.model_blocked = m, q, frozenset(blocked)
            kp[i] = timed[m.robot]
            same.add(m.robot)
        _wait_for_rescues(waiting, ms, qs, kp, pf)
        budget = Budget(*limits)
        got = _plan_around(state, paths, ms, qs, kp, prev, budget, pf, sidings, rescues=rescues)
        expanded += budget.used
    if got is None:
        _restore(state, saved)
        # Last, before the whole fleet is planned afresh: every other robot keeps its moves
        # and the robots that need a new plan are woven in one by one, the moves in their
        # way waiting for them (fleet.supervision.weave.weave).
        return Extension(_weave_all(prev, models, initial, waiting, timed), cut)
    plan, rounds, keep = got
    sup = Supervisor.from_plan(ms, qs, plan, rounds, SearchStats(
        mode="default", method="spacetime-incremental", expanded=expanded))
    kept = {ms[i].robot for i in keep} & same
    reusable = (untaken.only(kept) if isinstance(untaken, Reusable) else
                {r: mv for r, mv in untaken.items() if r in kept})
    return Extension(sup, cut, reusable)


def _records(state: FleetState, models: list[RobotModel]) -> tuple[dict[RobotId, tuple], dict[RobotId, int]]:
    """The automaton records of the robots of ``models`` and the detour allowances."""
    robots = {m.robot: state.robots[m.robot] for m in models}
    return ({r: (rb.model, rb.state, rb.model_blocked, rb.model_slack)
             for r, rb in robots.items()}, dict(state.slack))


def _restore(state: FleetState, saved: tuple[dict[RobotId, tuple], dict[RobotId, int]]) -> None:
    """Undo an attempt's new automata (:func:`_records`)."""
    for r, (m, q, blocked, slack) in saved[0].items():
        rb = state.robots[r]
        rb.model, rb.state, rb.model_blocked, rb.model_slack = m, q, blocked, slack
    state.slack.clear()
    state.slack.update(saved[1])


def _weave_all(
    prev: Supervisor, models: list[RobotModel], initial: list[int],
    waiting: dict[Cell, RobotId], timed: dict[RobotId, Timed],
) -> Supervisor | None:
    """The robots whose moves in ``prev`` are not those of their automata now (or that have
    none) woven into it one after another, those on the grid first
    (:func:`~fleet.supervision.weave.weave`); ``None`` if one finds no way or there are more than
    :data:`WEAVE_MAX`. ``timed``: each robot's moves in ``prev``."""
    todo = [i for i, (m, q) in enumerate(zip(models, initial, strict=True))
            if replay(m, q, timed.get(m.robot, [])) is None]
    if not todo or len(todo) > WEAVE_MAX:
        return None
    delivery = models[0].delivery
    todo.sort(key=lambda i: (not 0 < models[i].cells[initial[i]] < delivery, i))
    cur = prev
    for k, i in enumerate(todo):
        m = models[i]
        here = m.cells[initial[i]]
        if m.task.rescue and m.task.item is not None:
            roots, avoid = {m.task.item}, set(waiting) - {m.task.item}
        else:
            roots, avoid = ({here} if 0 < here < delivery else set()), set(waiting)
        got = weave(cur, models, initial, i, roots, frozen=todo[k + 1:], avoid=avoid)
        if got is None:
            return None
        cur = Supervisor.from_plan(models, initial, *got)  # complete once all are woven
    return Supervisor.from_plan(models, initial, cur.plan, cur.rounds, SearchStats(
        mode="default", method="woven"))


def _wait_for_rescues(
    waiting: dict[Cell, RobotId], models: list[RobotModel], initial: list[int],
    keep: dict[int, Timed], prefix: dict[int, Timed],
) -> dict[int, Cell]:
    """Rescuer index -> failed robot's cell, for the rescuers among ``models``; kept robots
    holding such a cell before its rescuer docks (per the kept plans) are taken out of
    ``keep`` and follow their plans up to it (``prefix``)."""
    index = {m.robot: i for i, m in enumerate(models)}
    rescues = {index[r]: c for c, r in waiting.items() if r in index}
    for ir, c in rescues.items():
        docked = math.inf
        if ir in keep:
            rm = models[ir]
            docked = next((t + 1 for t, _, b in keep[ir] if rm.cells[b] == c), math.inf)
        for i in [i for i in keep if i != ir]:
            m = models[i]
            k = next((k for k, (t, _, b) in enumerate(keep[i])
                      if m.cells[b] == c and t + 1 < docked), None)
            if k is not None:
                prefix[i] = keep.pop(i)[:k]
    return rescues


def _plan_around(
    state: FleetState, paths: PathCache, models: list[RobotModel], initial: list[int], keep: dict[int, Timed],
    prev: Supervisor, budget: Budget, prefix: dict[int, Timed], sidings: Sidings,
    routes: dict[int, tuple[list[Cell], Timed]] | None = None,
    rescues: dict[int, Cell] | None = None,
) -> tuple[list[int], list[int], dict[int, Timed]] | None:
    """The robots not in ``keep`` planned around the kept ones: ``(plan, rounds, kept)``,
    where ``kept`` is ``keep`` less the robots re-planned by widening; ``None`` if the
    search gives up.

    A stuck robot with an old route in ``routes`` (its cells and timed moves) is first
    rerouted (:mod:`fleet.supervision.reroute`): it carries on along that route, as planned, to the
    route's first turn before the obstacle and takes the shortest paths from there; only a
    robot stuck again widens the search. Robots may back off on ``sidings`` (the grid of
    the recomputation's automata)."""
    routes = dict(routes or {})
    first: list[int] = []
    ahead: list[int] = []  # robots in a rescuer's way, planned before it
    tries: dict[RobotId, int] = {}
    kept_before = dict(keep)
    index = {m.robot: i for i, m in enumerate(models)}
    for step in range(WIDEN_STEPS + 1):
        if not keep and not rescues:
            return None  # nothing to keep: the fleet-wide search plans them all
        try:
            # Robots dropped from keep start by following their plan as far as it fits.
            starts = {**prefix, **{i: t for i, t in kept_before.items() if i not in keep}}
            plan, rounds, ms, qs = yielding_plan(
                models, initial, sidings=sidings, keep=keep, first=first,
                base=(prev.plan, prev.rounds), budget=budget, prefix=starts,
                rescues=rescues, ahead=ahead)
            models[:], initial[:] = ms, qs  # with the automata of robots that back off
            return plan, rounds, keep
        except BudgetExceededError:
            return None
        except StuckError as exc:
            if exc.rescuer is not None and step < WIDEN_STEPS:
                # Robots on every way of a rescue robot to its failed robot. First the
                # rescuer may take detours (round them, into the failed robot's cell from
                # another side); then they drive off first, along new automata around the
                # failed robot's cell.
                k = index[exc.rescuer]
                if state.slack.get(exc.rescuer, 0) < MAX_SLACK:
                    state.slack[exc.rescuer] = MAX_SLACK
                    soft = frozenset(state.blocked() - set((rescues or {}).values()))
                    try:
                        models[k], initial[k] = model_for(state, exc.rescuer,
                                                               paths(soft))
                    except UnreachableError:  # pragma: no cover - its shortest way exists
                        return None
                    prefix.pop(k, None)
                    kept_before.pop(k, None)
                    continue
                moved = [index[r] for r in exc.robots if index[r] not in ahead]
                if not moved or not all(_around_failed(state, paths, i, models, initial, prefix)
                                        for i in moved):
                    return None
                for i in moved:
                    kept_before.pop(i, None)
                ahead += moved
                continue
            if not exc.by_kept or step == WIDEN_STEPS:
                return None
            rerouted = [index[r] for r in exc.robots if index[r] in routes
                        and _reroute(state, paths, index[r], models, initial, prefix, routes)]
            if rerouted:
                first += [i for i in rerouted if i not in first]
                continue
            # A robot stuck again looks further ahead and behind in time for robots in
            # its way.
            for r in exc.robots:
                tries[r] = tries.get(r, 0) + 1
            window = WAY_WINDOW * 2 ** (max(tries[r] for r in exc.robots) - 1)
            # (A kept rescuer stays: the robots after it rely on its docking time.)
            drop = in_the_way(keep, exc.robots, models, initial, window) - set(rescues or ())
            stuck = [index[r] for r in exc.robots]
            if not drop:
                # Robots planned before it in this search are in its way: it goes first.
                if first[: len(stuck)] == stuck:
                    return None
                first = stuck + [i for i in first if i not in stuck]
                continue
            for i in drop:  # they made way for the stuck robot before: plan them again
                del keep[i]
            # The stuck robots go first, the robots dropped for them after.
            first += [i for i in stuck if i not in first]
    return None  # pragma: no cover - the loop returns


def _around_failed(
    state: FleetState, paths: PathCache, i: int, models: list[RobotModel], initial: list[int], prefix: dict[int, Timed],
) -> bool:
    """Give robot ``models[i]`` an automaton that avoids every failed robot's cell (from its
    cell now, with the start of its plan as far as the new automaton has it); ``False`` if
    none reaches its goal."""
    r = models[i].robot
    try:
        m, q = model_for(state, r, paths(frozenset(state.blocked())))
    except UnreachableError:
        return False
    old = prefix.pop(i, None)
    if old:
        prefix[i] = replay(m, q, old, whole=False) or []
    models[i], initial[i] = m, q
    return True


def _reroute(
    state: FleetState, paths: PathCache, i: int, models: list[RobotModel], initial: list[int], prefix: dict[int, Timed],
    routes: dict[int, tuple[list[Cell], Timed]],
) -> bool:
    """Give robot ``models[i]`` a continuation automaton along its old route (once);
    ``False`` if it has none to give (not carrying, no turn, goal unreachable)."""
    route, timed = routes.pop(i)
    m = models[i]
    rb = state.robots[m.robot]
    if m.phases[initial[i]] != TO_GOAL or rb.task.rescue:
        return False
    blocked = frozenset(state.blocked())
    ks = turn_points(route, blocked, m.delivery)
    if not ks:
        return False
    try:
        new = continuation_model(state.layout, state.current_task(m.robot), route,
                                 [e for _, e, _ in timed], ks[0], blocked=blocked,
                                 paths=paths(blocked))
    except UnreachableError:
        return False
    models[i], initial[i] = new, new.initial
    rb.model, rb.state, rb.model_blocked = new, new.initial, blocked
    # Along the old route it keeps the old timing (which fits the kept robots).
    prefix[i] = [(t, e, j + 1) for j, (t, e, _) in enumerate(timed[: ks[0]])]
    return True
