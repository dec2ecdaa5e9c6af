"""Independent supervisor verifier: the test oracle and ``fleet supervise --verify``.

It shares no code with the search (:mod:`fleet.supervision.clearance`, :mod:`fleet.supervision.isupcon`) nor with the
supervisor's own replay (:meth:`Supervisor.joint_state`): it recomputes every joint state from the
initial one by applying the robots' own transition relations, and checks

1. every transition is one robot's move defined in its own automaton, with one target there
   (deterministic) (and, with a layout, a move to the adjacent cell in the event's direction,
   onto a cell the robot may enter);
2. the supervisor is deterministic and every state is reachable (trim, forward);
3. no reachable state has two robots in one cell other than the waiting area and delivery;
4. every reachable state reaches the marked state, and the marked state is all-delivered;
5. the plan is a path from the initial to the marked state and its rounds partition it into runs
   of events of distinct robots;
6. (``until_docked``) no robot but its rescuer enters the cell of a failed robot before the
   rescuer has docked there: such a cell is an obstacle until then, and an ordinary cell after
   (the rescuer, carrying the failed robot, holds it until it leaves).
"""

from __future__ import annotations

import weakref
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from fleet.errors import VerificationError
from fleet.models.automaton import AT_ITEM, RobotModel
from fleet.models.layout import Layout
from fleet.supervision.supervisor import PathEdges, Supervisor
from fleet.types import Cell

__all__ = ["VerificationReport", "verify_supervisor"]

_MAX_PROBLEMS = 20


@dataclass
class VerificationReport:
    """Outcome of :func:`verify_supervisor`."""

    states: int = 0
    transitions: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def add(self, msg: str) -> None:
        if len(self.problems) < _MAX_PROBLEMS:
            self.problems.append(msg)


def _geometry_problem(
    layout: Layout, model: RobotModel, a: int, b: int, event: int, blocked: frozenset[Cell]
) -> str | None:
    """What is wrong with ``model``'s move ``a -> b`` by ``event`` on the grid, or ``None``."""
    msg = _move_problem(layout, model, a, b, event)
    if msg is not None:
        return msg
    cb = model.cells[b]
    if cb in blocked and not (model.task.rescue and cb == model.task.item):
        # A rescue robot drives into the failed robot's (blocked) cell to pick it up.
        return f"event {event}: robot enters blocked cell {cb}"
    return None


_MOVES: weakref.WeakKeyDictionary[RobotModel, tuple[Layout, dict[int, str | None]]] = (
    weakref.WeakKeyDictionary())
"""Per model, the verdicts of :func:`_move_problem` already computed (models outlive plans)."""


def _targets(model: RobotModel, state: int, event: int) -> list[int]:
    """The states ``event`` leads to from ``state`` of ``model``: one in a deterministic
    automaton (the verifier reports more)."""
    return [t for e, t in zip(model.next_events[state], model.next_states[state], strict=True)
            if e == event]


def _move_problem(layout: Layout, model: RobotModel, a: int, b: int, event: int) -> str | None:
    """The obstacle-independent checks of a move: the event's direction leads from ``a``'s cell
    to ``b``'s, entry and exit are southward, and ``b``'s cell may be entered by this robot."""
    seen = _MOVES.get(model)
    if seen is None or seen[0] is not layout:
        seen = (layout, {})
        _MOVES[model] = seen
    key = (a * len(model.cells) + b) * 10 + event % 10
    if key in seen[1]:
        return seen[1][key]
    ca, cb = model.cells[a], model.cells[b]
    d = event % 10
    size, cols = layout.size, layout.cols
    msg: str | None = None
    if ca == 0 or cb == size + 1:
        msg = None if d == 5 else f"event {event}: entering/leaving the grid must be south"
    elif not (1 <= cb <= size):
        msg = f"event {event}: target {cb} is not a grid cell"
    else:
        r, c = divmod(ca - 1, cols)
        if d == 1:
            expect = ca - cols if r > 0 else -1
        elif d == 5:
            expect = ca + cols if r < layout.rows - 1 else -1
        elif d == 3:
            expect = ca + 1 if c < cols - 1 else -1
        else:
            expect = ca - 1 if c > 0 and d == 7 else -1
        kind = int(layout.kinds[cb - 1])
        if cb != expect:
            msg = f"event {event}: {ca} -> {cb} is not a move in direction {d}"
        elif kind == 2 or (kind == 1 and cb != model.task.item):
            msg = f"event {event}: robot {model.robot} enters cell {cb}, which it may not enter"
    seen[1][key] = msg
    return msg


def verify_supervisor(
    sup: Supervisor,
    *,
    layout: Layout | None = None,
    blocked: Iterable[Cell] = (),
    until_docked: Mapping[Cell, int] | None = None,
    raise_on_error: bool = False,
) -> VerificationReport:
    """Check ``sup`` against its robots' models (see the module docstring).

    Parameters
    ----------
    layout, blocked
        If given, transitions are also checked against the grid geometry and obstacles.
    until_docked
        Cell of a failed robot -> the robot number of its rescuer: the cell is an obstacle to
        every other robot until the rescuer has entered it (for ever if the rescuer is not in
        the supervisor or never enters it), and an ordinary cell afterwards.
    raise_on_error
        Raise :class:`VerificationError` with the first problems instead of returning them.
    """
    rep = VerificationReport(states=sup.num_states, transitions=len(sup.edges))
    models = sup.models
    blocked_set = frozenset(blocked)
    docks = _docks(models, until_docked or {})
    if _is_linear(sup):
        _verify_linear(sup, layout, blocked_set, rep, docks)
        if raise_on_error and not rep.ok:
            raise VerificationError(
                "supervisor verification failed: " + "; ".join(rep.problems[:3]))
        return rep
    owner = {m.robot: i for i, m in enumerate(models)}
    delivery = models[0].delivery if models else 0
    out: list[list[tuple[int, int]]] = [[] for _ in range(sup.num_states)]
    for s, e, t in sup.edges:
        if not (0 <= s < sup.num_states and 0 <= t < sup.num_states):
            rep.add(f"transition ({s}, {e}, {t}) names a state outside 0..{sup.num_states - 1}")
            continue
        out[s].append((e, t))
    for s, lst in enumerate(out):
        evs = [e for e, _ in lst]
        if len(evs) != len(set(evs)):
            rep.add(f"state {s}: nondeterministic (an event has two targets)")
    goal = tuple(m.marked for m in models)
    def advance(state: list[int] | tuple[int, ...], e: int) -> tuple[int, int] | None:
        """(robot index, its new local state) or None with a problem recorded."""
        i = owner.get(e // 10)
        if i is None:
            rep.add(f"event {e} belongs to no robot of the supervisor")
            return None
        # Only the transitions the supervisor uses are looked up (linear in the plan); an event
        # with two targets there makes the plan's meaning ambiguous: the search and the executor
        # could read it as different moves.
        targets = _targets(models[i], state[i], e)
        if len(targets) > 1:
            rep.add(
                f"robot {models[i].robot}'s automaton is nondeterministic: event {e} at its "
                f"state {models[i].label(state[i])} has {len(targets)} targets"
            )
        b = targets[0] if targets else None
        if b is None:
            rep.add(
                f"event {e}: not defined in robot {models[i].robot}'s automaton at its state "
                f"{models[i].cells[state[i]]}"
            )
            return None
        if layout is not None:
            msg = _geometry_problem(layout, models[i], state[i], b, e, blocked_set)
            if msg:
                rep.add(msg)
        dock = docks.get(models[i].cells[b])
        if dock is not None and dock[0] != i and (
                dock[0] < 0 or state[dock[0]] in dock[1]):
            rep.add(f"event {e}: robot {models[i].robot} enters the failed robot's cell "
                    f"{models[i].cells[b]} before its rescuer has docked")
        return i, b

    # Any other supervisor: joint states by breadth-first replay.
    joint: list[tuple[int, ...] | None] = [None] * sup.num_states
    joint[0] = tuple(sup.initial)
    _initial_docks(models, sup.initial, docks, rep)
    queue = deque([0])
    while queue:
        s = queue.popleft()
        js = joint[s]
        if js is None:  # pragma: no cover - set before enqueuing
            continue
        cells = [m.cells[q] for m, q in zip(models, js, strict=True)]
        grid = [c for c in cells if 0 < c < delivery]
        if len(grid) != len(set(grid)):
            dup = sorted({c for c in grid if grid.count(c) > 1})
            rep.add(f"state {s}: two robots in cell(s) {dup}")
        for e, t in out[s]:
            step = advance(js, e)
            if step is None:
                continue
            i, b = step
            nxt = js[:i] + (b,) + js[i + 1 :]
            if joint[t] is None:
                joint[t] = nxt
                queue.append(t)
            elif joint[t] != nxt:
                rep.add(f"state {t} is reached with two different joint states")
    unreachable = [s for s in range(sup.num_states) if joint[s] is None]
    if unreachable:
        rep.add(f"{len(unreachable)} state(s) unreachable from the initial state (not trim)")
    if joint[sup.marked] != goal:
        rep.add("the marked state is not the all-delivered state")
    # Coreachability: every reachable state reaches the marked state.
    back: list[list[int]] = [[] for _ in range(sup.num_states)]
    for s, lst in enumerate(out):
        for _, t in lst:
            back[t].append(s)
    co = {sup.marked}
    queue = deque([sup.marked])
    while queue:
        t = queue.popleft()
        for s in back[t]:
            if s not in co:
                co.add(s)
                queue.append(s)
    blocking = [s for s in range(sup.num_states) if joint[s] is not None and s not in co]
    if blocking:
        rep.add(f"{len(blocking)} reachable state(s) cannot reach all-delivered (blocking)")
    # The plan and its rounds.
    s = 0
    for k, e in enumerate(sup.plan):
        nxt_state = next((t for ee, t in out[s] if ee == e), None)
        if nxt_state is None:
            rep.add(f"plan event {k} ({e}) is not enabled at supervisor state {s}")
            break
        s = nxt_state
    else:
        if s != sup.marked:
            rep.add("the plan does not end in the marked state")
    if sum(sup.rounds) != len(sup.plan) or any(r <= 0 for r in sup.rounds):
        rep.add(f"rounds sum to {sum(sup.rounds)}, the plan has {len(sup.plan)} events")
    else:
        k = 0
        for n_r, r in enumerate(sup.rounds):
            robots = [e // 10 for e in sup.plan[k : k + r]]
            if len(robots) != len(set(robots)):
                rep.add(f"round {n_r} moves a robot twice")
            k += r
    if raise_on_error and not rep.ok:
        raise VerificationError("supervisor verification failed: " + "; ".join(rep.problems[:3]))
    return rep


Docks = dict[Cell, tuple[int, frozenset[int]]]
"""Failed robot's cell -> (index of its rescuer among the models or -1, the rescuer's local
states before docking there)."""


def _docks(models: Sequence[RobotModel], until_docked: Mapping[Cell, int]) -> Docks:
    """For check 6: per failed robot's cell, its rescuer and the rescuer's local states from
    which it has still to enter the cell (it has not docked yet)."""
    out: Docks = {}
    index = {m.robot: i for i, m in enumerate(models)}
    for c, r in until_docked.items():
        i = index.get(r, -1)
        if i < 0:
            out[c] = (-1, frozenset())
            continue
        m = models[i]
        if m.task.rescue and m.task.item == c:
            # A rescue automaton's phase changes as it docks (to the goal leg from an aisle
            # cell, to the item from a shelf cell): before that it is still on its way. (Which
            # states can still reach the cell is no test: a detour may pass it again later.)
            out[c] = (i, frozenset(s for s in range(m.num_states) if m.phases[s] < AT_ITEM))
            continue
        # Any other robot named as the rescuer: the states that can still reach the cell (a
        # backward closure over its automaton), less those in it.
        pred: dict[int, list[int]] = {}
        for a, lst in enumerate(m.next_states):
            for b in lst:
                pred.setdefault(b, []).append(a)
        todo = [s for s in range(m.num_states) if m.cells[s] == c]
        seen = set(todo)
        while todo:
            for a in pred.get(todo.pop(), ()):
                if a not in seen:
                    seen.add(a)
                    todo.append(a)
        out[c] = (i, frozenset(s for s in seen if m.cells[s] != c))
    return out


def _initial_docks(
    models: Sequence[RobotModel], state: Iterable[int], docks: Docks, rep: VerificationReport
) -> None:
    """Check 6 in the initial state: nobody but the rescuer stands in a failed robot's cell."""
    for i, (m, q) in enumerate(zip(models, state, strict=True)):
        if m.cells[q] in docks and docks[m.cells[q]][0] != i:
            rep.add(f"initial state: robot {m.robot} stands in the failed robot's cell "
                    f"{m.cells[q]}")


def _is_linear(sup: Supervisor) -> bool:
    """One path through states ``0..n`` that spells the plan (the default mode's supervisors)."""
    edges, plan = sup.edges, sup.plan
    if not (len(edges) == len(plan) == sup.num_states - 1 and sup.marked == sup.num_states - 1):
        return False
    if isinstance(edges, PathEdges) and edges.plan is plan:
        return True  # (k, plan[k], k + 1) by definition
    return all(s == k and t == k + 1 and e == plan[k] for k, (s, e, t) in enumerate(edges))


_STEPS: weakref.WeakKeyDictionary[RobotModel, list] = weakref.WeakKeyDictionary()
"""Per model: the layout checked against; its transitions found legal so far,
``10 a + direction -> b`` (defined, deterministic, and with a layout a move on the grid that
:func:`_move_problem` accepts); and its last walk to delivery found legal (events, states,
cells), of which a kept robot's next walk is a suffix."""


def _verify_linear(
    sup: Supervisor, layout: Layout | None, blocked: frozenset[Cell], rep: VerificationReport,
    docks: Docks,
) -> None:
    """Checks 1-5 for a linear supervisor (a 1,000-robot plan has 10^5 states of 10^3 robots
    each). Its one path is deterministic and trim, and every state on it reaches the last, so
    what remains is: each event a legal, deterministic move of its robot on the grid; no two
    robots in a cell; the last state all-delivered; the rounds a partition into runs of
    distinct robots. :func:`_linear_clean` decides that robot by robot and cell by cell; only
    a plan it does not find clean is walked event by event (:func:`_walk_linear`), which
    names the problems."""
    if not _linear_clean(sup, layout, blocked, docks):
        _walk_linear(sup, layout, blocked, rep, docks)


def _linear_clean(
    sup: Supervisor, layout: Layout | None, blocked: frozenset[Cell], docks: Docks
) -> bool:
    """True if :func:`_walk_linear` would find no problem; computed per robot, then per cell.

    Each robot's events, in plan order, are walked through its own automaton (its transitions
    found legal are remembered per automaton: automata are immutable), giving the cell it
    leaves and the cell it enters at each plan position. Then, per grid cell, the entries and
    exits in plan order must alternate from its initial occupancy (a cumulative sum of +1/-1
    sorted by cell and position never exceeds 1): since every exit is by the robot that is
    there (its own walk says so), that is exactly "no two robots in one cell". A failed
    robot's cell is checked against its rescuer's walk."""
    import numpy as np

    models, plan, rounds = sup.models, sup.plan, sup.rounds
    n, total = len(models), len(plan)
    if sum(rounds) != total or any(r <= 0 for r in rounds):
        return False
    delivery = models[0].delivery if models else 0
    ids = np.array([m.robot for m in models], dtype=np.int64)
    rank = np.argsort(ids, kind="stable")
    if n and np.any(ids[rank][1:] == ids[rank][:-1]):
        return False
    ev = np.array(plan, dtype=np.int64)
    who = ev // 10
    if total:
        at = np.searchsorted(ids[rank], who)
        if np.any(at >= n) or np.any(ids[rank][np.minimum(at, n - 1)] != who):
            return False  # an event of no robot
        owner = rank[at]
    else:
        owner = np.zeros(0, dtype=np.int64)
    # Rounds of distinct robots.
    if total:
        rid = np.repeat(np.arange(len(rounds), dtype=np.int64), rounds)
        # A robot's events are in plan order (the stable sort below), so a robot moving twice
        # in one round has two consecutive events with the same round.
        by_robot = np.argsort(owner, kind="stable")
        same = owner[by_robot][1:] == owner[by_robot][:-1]
        if np.any(same & (rid[by_robot][1:] == rid[by_robot][:-1])):
            return False
    src = np.zeros(total, dtype=np.int64)
    dst = np.zeros(total, dtype=np.int64)
    order = by_robot if total else np.zeros(0, dtype=np.int64)
    bounds = np.searchsorted(owner[order], np.arange(n + 1))
    walks: dict[int, tuple[np.ndarray, list[int]]] = {}
    for i, m in enumerate(models):
        lo, hi = int(bounds[i]), int(bounds[i + 1])
        s = sup.initial[i]
        if lo == hi:
            if s != m.marked:
                return False
            continue
        memo = _STEPS.get(m)
        if memo is None or memo[0] is not layout:
            memo = [layout, {}, None]
            _STEPS[m] = memo
        where = order[lo:hi]
        events = ev[where].tolist()
        last = memo[2]
        j = len(last[0]) - len(events) if last is not None else -1
        if j >= 0 and last[1][j] == s and last[0][j:] == events:
            # The same walk as last time from a later point (a kept robot further on).
            states, cells = last[1][j:], last[2][j:]
        else:
            steps = memo[1]
            states = [s]
            for e in events:
                key = s * 10 + e % 10
                b = steps.get(key)
                if b is None:
                    evs = m.next_events[s]
                    if evs.count(e) != 1:
                        return False
                    b = m.next_states[s][evs.index(e)]
                    if layout is not None and _move_problem(layout, m, s, b, e) is not None:
                        return False
                    steps[key] = b
                states.append(b)
                s = b
            if s != m.marked:
                return False
            cells = [m.cells[q] for q in states]
            memo[2] = (events, states, cells)
        src[where] = cells[:-1]
        dst[where] = cells[1:]
        if docks:
            walks[i] = (where, states)
        if blocked and layout is not None:
            entered = set(cells[1:]) & blocked
            if entered and not (m.task.rescue and entered == {m.task.item}):
                return False
    # Occupancy: +1 on entering a grid cell, -1 on leaving it, in plan order per cell.
    first = np.array([m.cells[q] for m, q in zip(models, sup.initial, strict=True)],
                     dtype=np.int64)
    first = first[(first > 0) & (first < delivery)]
    if len(np.unique(first)) != len(first):
        return False
    leave = (src > 0) & (src < delivery)
    enter = (dst > 0) & (dst < delivery)
    pos = np.arange(total, dtype=np.int64)
    cell = np.concatenate([first, src[leave], dst[enter]])
    when = np.concatenate([np.full(len(first), -1, dtype=np.int64), pos[leave], pos[enter]])
    delta = np.concatenate([np.ones(len(first), dtype=np.int64),
                            -np.ones(int(leave.sum()), dtype=np.int64),
                            np.ones(int(enter.sum()), dtype=np.int64)])
    if len(cell):
        k = np.lexsort((when, cell))
        cell, delta = cell[k], delta[k]
        level = np.cumsum(delta)
        start = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
        base = np.repeat(np.r_[0, level][start], np.diff(np.r_[start, len(cell)]))
        occupancy = level - base
        if occupancy.max() > 1 or occupancy.min() < 0:
            return False
    # A failed robot's cell: nobody but its rescuer enters before the rescuer has docked.
    for c, (j, before) in docks.items():
        if any(models[i].cells[q] == c and i != j for i, q in enumerate(sup.initial)):
            return False
        entries = np.flatnonzero(dst == c)
        if j >= 0 and j in walks:
            where_j, states_j = walks[j]
        else:
            where_j, states_j = np.zeros(0, dtype=np.int64), [sup.initial[j]] if j >= 0 else []
        for p in entries.tolist():
            if owner[p] == j:
                continue
            if j < 0 or states_j[int(np.searchsorted(where_j, p))] in before:
                return False
    return True


def _walk_linear(
    sup: Supervisor, layout: Layout | None, blocked: frozenset[Cell], rep: VerificationReport,
    docks: Docks,
) -> None:
    """Checks 1-5 for a linear supervisor, walked event by event with a mutable state and an
    occupancy map: names the problems :func:`_linear_clean` found."""
    models = sup.models
    owner = {m.robot: i for i, m in enumerate(models)}
    delivery = models[0].delivery if models else 0
    state = list(sup.initial)
    occ: dict[int, int] = {}
    for i, m in enumerate(models):
        c = m.cells[state[i]]
        if 0 < c < delivery:
            if c in occ:
                rep.add(f"initial state: robots {models[occ[c]].robot} and {m.robot} in {c}")
            occ[c] = i
    _initial_docks(models, state, docks, rep)
    for k, e in enumerate(sup.plan):
        if e // 10 not in owner:
            rep.add(f"event {e} belongs to no robot of the supervisor")
            break
        i = owner[e // 10]
        m = models[i]
        a = state[i]
        # An event with two targets would make the plan ambiguous: the search and the
        # executor could read it as different moves.
        targets = _targets(m, a, e)
        if len(targets) != 1:
            rep.add(
                f"robot {m.robot}'s automaton is nondeterministic: event {e} at its state "
                f"{m.label(a)} has {len(targets)} targets" if targets else
                f"event {e}: not defined in robot {m.robot}'s automaton at its state {m.cells[a]}"
            )
            if not targets:
                break
        b = targets[0]
        old, new = m.cells[a], m.cells[b]
        if layout is not None:
            msg = _geometry_problem(layout, m, a, b, e, blocked)
            if msg:
                rep.add(msg)
        dock = docks.get(new)
        if dock is not None and dock[0] != i and (dock[0] < 0 or state[dock[0]] in dock[1]):
            rep.add(f"event {e}: robot {m.robot} enters the failed robot's cell {new} before "
                    "its rescuer has docked")
        if occ.get(old) == i:
            del occ[old]
        if 0 < new < delivery:
            if new in occ:
                rep.add(f"state {k + 1}: collision of robots {models[occ[new]].robot} and "
                        f"{m.robot} in cell {new}")
            occ[new] = i
        state[i] = b
    else:
        if tuple(state) != tuple(m.marked for m in models):
            rep.add("the last state of the plan is not the all-delivered state")
    if sum(sup.rounds) != len(sup.plan) or any(r <= 0 for r in sup.rounds):
        rep.add(f"rounds sum to {sum(sup.rounds)}, the plan has {len(sup.plan)} events")
        return
    k = 0
    plan = sup.plan
    for n_r, r in enumerate(sup.rounds):
        if r > 1 and len({e // 10 for e in plan[k : k + r]}) != r:
            rep.add(f"round {n_r} moves a robot twice")
        k += r
