"""Per-robot automaton models G_k from all shortest paths (paper 3.1.1, equations (1)-(3)).

A robot's model contains every cell on every shortest path from its start (or current cell) to the
cell above its item, the item cell, every cell on every shortest path from the cell below the item
to its goal, the waiting area 0 and the delivery state. Transitions follow the shortest paths; the
waiting area enters the start cell, and the goal leaves to delivery, by a south event (eq. (2)).

Design decision (DESIGN.md is silent): a model state is a pair ``(phase, cell)``, not a bare cell.
On most layouts the two legs share no cell and the states are exactly the paper's cell numbers, but
on a general layout a cell may lie on both legs; keying states by cell alone would then create a
shortcut that skips the item. Phases: 0 waiting, 1 heading to the item, 2 in the item cell,
3 heading to the goal, 4 delivered. Collisions are judged on cells, never on phases.

Under the ``adjacent`` access rule (MovingAI maps, whose shelves cannot be crossed) the robot picks
from the aisle cell next to the shelf that minimises its whole trip (ties: lowest cell number),
without entering the shelf; that cell ends phase 1 and starts phase 3.

:func:`build_model` builds one automaton a leg at a time;
:func:`fleet.models.batch.build_models` builds many at once, expanding every robot's legs
together with numpy into the same automata, state for state (the tests compare the two). :class:`~fleet.models.paths.GridPaths` is re-exported here.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property

from fleet.errors import LayoutError, ModelSizeError, ScenarioError, UnreachableError
from fleet.models.layout import Layout
from fleet.models.paths import DIRECTIONS, INF, GridPaths
from fleet.types import SOUTH, Cell, Event, RobotId, Task

__all__ = [
    "REVERSE",
    "without_reversing",
    "WAITING",
    "TO_ITEM",
    "AT_ITEM",
    "TO_GOAL",
    "DELIVERED",
    "MAX_MODEL_STATES",
    "RobotModel",
    "split_moves",
    "picks",
    "GridPaths",
    "build_model",
    "validate_task",
]

WAITING, TO_ITEM, AT_ITEM, TO_GOAL, DELIVERED = 0, 1, 2, 3, 4



def picks(before: int, after: int) -> bool:
    """Whether a move from phase ``before`` to phase ``after`` picks the item: into the item
    cell, or (the adjacent rule) onto the goal leg from the access cell, before delivery."""
    return before < AT_ITEM <= after or before < TO_GOAL <= after < DELIVERED


MAX_MODEL_STATES = 8_000_000
"""The most states the automata of one build may hold, together (:func:`build_model`: one
automaton; :func:`fleet.models.batch.build_models`: all of them). Every cell of every shortest
path of a trip is a state: the 1,000 robots of the MovingAI warehouse take 640,000, while 340
robots crossing a 500 x 500 open floor took 6.9 million, and their build a process of 2.3 GB
(BENCHMARKS.md, ``benchmarks/bench_open_floor.py``)."""


@dataclass(frozen=True, eq=False)
class RobotModel:
    """The automaton ``G_k = (Q_k, Sigma_k, delta_k, q_0, q_inf)`` of one robot.

    States are indices ``0..len(cells)-1``. Plain lists keep the search's inner loop fast.

    Attributes
    ----------
    robot
        Robot number k; its events are ``10k + 1/3/5/7``.
    task
        The task the model was built from.
    cells, phases
        Cell (0 waiting, ``delivery`` for delivered) and phase of each state.
    next_events, next_states
        The transitions defined at state ``s``: their events ``next_events[s]`` and the states
        they lead to ``next_states[s]``, in the same order (a state has one transition per
        event). Two tuples per state rather than one pair per transition: a build makes no
        object per transition, and the states of a model with the same directions may share
        one ``next_events`` tuple (BENCHMARKS.md, the 1,000 automata's build). :attr:`succ`
        pairs them.
    remaining
        Number of events from each state to the marked state (the same on every path, since all
        paths are shortest).
    initial, marked
        Initial state (waiting area or current cell) and the marked (delivered) state.
    """

    robot: RobotId
    task: Task
    cells: list[Cell]
    phases: list[int]
    next_events: list[tuple[Event, ...]]
    next_states: list[tuple[int, ...]]
    remaining: list[int]
    initial: int
    marked: int
    delivery: Cell

    def __post_init__(self) -> None:
        # (one entry per state in each list: the readers zip them; a state's own two tuples
        # are zipped with strict=True where they are read together)
        n = len(self.cells)
        if not (len(self.phases) == len(self.next_events) == len(self.next_states)
                == len(self.remaining) == n):
            raise ValueError(f"robot {self.robot}: the model's per-state lists differ in length")

    @property
    def events(self) -> tuple[Event, ...]:
        """The event set ``Sigma_k``."""
        return tuple(10 * self.robot + d for d in (1, 3, 5, 7))

    @property
    def num_states(self) -> int:
        return len(self.cells)

    @cached_property
    def succ(self) -> list[tuple[tuple[Event, int], ...]]:
        """``succ[s]``: the ``(event, next_state)`` pairs of the transitions defined at ``s``
        (made on first use: the planners read :attr:`next_states` and :meth:`after`)."""
        return [tuple(zip(e, t, strict=True))
                for e, t in zip(self.next_events, self.next_states, strict=True)]

    def after(self, state: int, event: Event) -> int:
        """The state ``event`` leads to from ``state``.

        Raises
        ------
        KeyError
            ``event`` is not defined at ``state``.
        """
        try:
            return self.next_states[state][self.next_events[state].index(event)]
        except ValueError:
            raise KeyError(event) from None

    def after_or_none(self, state: int, event: Event) -> int | None:
        """:meth:`after`, or None where ``event`` is not defined at ``state``."""
        events = self.next_events[state]
        return self.next_states[state][events.index(event)] if event in events else None

    def event_to(self, state: int, target: int) -> Event:
        """The event of the transition from ``state`` to ``target`` (which must be one)."""
        return self.next_events[state][self.next_states[state].index(target)]

    def transitions(self) -> list[tuple[int, Event, int]]:
        """All transitions ``(state, event, next_state)``."""
        return [(s, e, t) for s, (es, ts) in enumerate(zip(self.next_events, self.next_states,
                                                           strict=True))
                for e, t in zip(es, ts, strict=True)]

    def label(self, state: int) -> str:
        """Readable state name: the cell number, primed in phase 3 if the cell is also in phase 1."""
        c, p = self.cells[state], self.phases[state]
        if p == TO_GOAL and any(
            cc == c and pp == TO_ITEM for cc, pp in zip(self.cells, self.phases, strict=True)
        ):
            return f"{c}'"
        return str(c)

    def cell_set(self) -> set[Cell]:
        """Grid cells this model can occupy."""
        return {c for c in self.cells if 0 < c < self.delivery}

    @cached_property
    def required_cells(self) -> list[tuple[int, Cell]]:
        """``(remaining, cell)`` of the grid states every path crosses, nearest delivery first.

        A state whose ``remaining`` no other state shares is on every path from a state with
        more remaining events: one event lowers ``remaining`` by at most one (it is a distance
        to delivery), so every value down to 0 is met. Computed once per model.
        """
        count: dict[int, int] = {}
        for r in self.remaining:
            count[r] = count.get(r, 0) + 1
        return sorted(
            (r, c)
            for r, c in zip(self.remaining, self.cells, strict=True)
            if count[r] == 1 and 0 < c < self.delivery
        )

    def trip_length(self) -> int:
        """Events from the initial state to delivery."""
        return self.remaining[self.initial]


def split_moves(succ: Iterable[Iterable[tuple[Event, int]]]
                ) -> dict[str, list[tuple[int, ...]]]:
    """The ``next_events`` and ``next_states`` of :class:`RobotModel` (keyword arguments)
    from each state's ``(event, next_state)`` pairs.

    >>> split_moves([[(15, 1)], [(13, 2), (15, 3)], []])
    {'next_events': [(15,), (13, 15), ()], 'next_states': [(1,), (2, 3), ()]}
    """
    events: list[tuple[int, ...]] = []
    states: list[tuple[int, ...]] = []
    for out in succ:
        pairs = tuple(out)
        events.append(tuple(e for e, _ in pairs))
        states.append(tuple(t for _, t in pairs))
    return {"next_events": events, "next_states": states}


def validate_task(layout: Layout, task: Task, blocked: frozenset[Cell] = frozenset()) -> None:
    """Raise a :class:`ScenarioError` naming the field if ``task`` does not fit ``layout``."""
    r = task.robot
    if r < 1:
        raise ScenarioError(f"robot id {r} must be a positive integer")
    for field, c in (("start", task.start), ("goal", task.goal)):
        if not (1 <= c <= layout.size):
            raise ScenarioError(f"robot {r}: {field} cell {c} is outside 1..{layout.size}")
        if not layout.is_aisle(c):
            raise ScenarioError(f"robot {r}: {field} cell {c} is not an aisle cell")
    if not layout.is_start(task.start):
        raise ScenarioError(f"robot {r}: start cell {task.start} is not one of the start cells")
    if not layout.is_goal(task.goal):
        raise ScenarioError(f"robot {r}: goal cell {task.goal} is not one of the goal cells")
    if task.rescue:
        # The failed robot stands in an aisle cell, or in a shelf cell it was picking from.
        if task.item is None or not (layout.is_aisle(task.item) or layout.is_shelf(task.item)):
            raise ScenarioError(f"robot {r}: rescue target {task.item} is not an aisle or shelf cell")
    elif task.item is not None:
        it = task.item
        if not layout.is_shelf(it):
            raise ScenarioError(f"robot {r}: item cell {it} is not a shelf cell")
        if layout.access == "above-below":
            up, down = layout.above(it), layout.below(it)
            if not (layout.is_aisle(up) and layout.is_aisle(down)):
                raise ScenarioError(
                    f"robot {r}: item cell {it} has no aisle cell both above and below it "
                    f"(access rule above-below); declare access: adjacent"
                )
        elif not layout.access_cells(it):
            raise ScenarioError(f"robot {r}: item cell {it} has no adjacent aisle cell")
    if task.position is not None:
        p = task.position
        at_item = task.item is not None and p == task.item and not task.carrying
        if not (1 <= p <= layout.size) or not (layout.is_aisle(p) or at_item):
            raise ScenarioError(f"robot {r}: position {p} is not an aisle cell")
        if p in blocked and not (task.rescue and p == task.item):
            raise ScenarioError(f"robot {r}: position {p} is a blocked cell")
    if task.carrying and task.position is None:
        raise ScenarioError(f"robot {r}: carrying an item but not on the grid")


class _Builder:
    def __init__(self, robot: RobotId, delivery: Cell, max_states: int) -> None:
        self.robot = robot
        self.delivery = delivery
        self.max_states = max_states
        self.index: dict[tuple[int, Cell], int] = {}
        self.cells: list[Cell] = []
        self.phases: list[int] = []
        self.remaining: list[int] = []
        self.succ: list[list[tuple[Event, int]]] = []

    def node(self, phase: int, cell: Cell, remaining: int) -> int:
        key = (phase, cell)
        i = self.index.get(key)
        if i is None:
            i = len(self.cells)
            self.index[key] = i
            self.cells.append(cell)
            self.phases.append(phase)
            self.remaining.append(remaining)
            self.succ.append([])
        return i

    def edge(self, a: int, direction: int, b: int) -> None:
        e = 10 * self.robot + direction
        # The search, the executor and the verifier read a plan's event as one move: a state
        # with an event of two targets would let them disagree on where the robot is. (Every
        # edge but a shortest-path leg's is added here; a leg's have one direction each.)
        if any(x == e for x, _ in self.succ[a]):  # pragma: no cover - a defect
            raise RuntimeError(
                f"robot {self.robot}: automaton is nondeterministic at cell {self.cells[a]}")
        self.succ[a].append((e, b))


def _segment(
    b: _Builder,
    paths: GridPaths,
    phase: int,
    src: Cell,
    dst: Cell,
    offset: int,
    what: str,
    end_key: tuple[int, Cell] | None = None,
) -> None:
    """Add the DAG of all shortest paths ``src -> dst`` in ``phase``; ``offset`` events follow.

    Only the distances to ``dst`` are read (the grid is undirected): the cells on shortest
    paths from ``src`` are those reached from it by steps that each come one closer to
    ``dst``, found layer by layer, and those steps are the DAG's edges. Distance rows of the
    targets (goals, item access cells) are shared by many robots, so building a robot's model
    from wherever it stands costs no search of the grid from its cell. Each layer's new states
    are numbered in cell order, so index order is topological along the leg.
    """
    db = paths.dist(dst).data  # (a memoryview: indexing it gives Python ints, fast)
    length = db[src]
    if length >= INF:
        raise UnreachableError(
            f"robot {b.robot}: {what} cell {dst} cannot be reached from cell {src}"
        )
    # Only the leg's ends can exist already (the state a previous leg or the caller made), and
    # only they are looked up later (in ``b.index``): the other states are new, numbered a layer
    # at a time (bulk list operations: this runs for every state of every model).
    index, cells, phases, remaining, succ = b.index, b.cells, b.phases, b.remaining, b.succ

    def end(c: Cell) -> int:
        key = end_key if end_key is not None and c == dst else (phase, c)
        i = index.get(key)
        if i is None:
            i = len(cells)
            index[key] = i
            cells.append(key[1])
            phases.append(key[0])
            remaining.append(db[c] + offset)
            succ.append([])
        return i

    nbr = [row.data for row in paths.layout.neighbour_table]
    steps = [(nbr[k], 10 * b.robot + d) for k, d in enumerate(DIRECTIONS)]
    layer = {src: end(src)}
    for level in range(length - 1, -1, -1):
        found = [(i, e, v) for u, i in layer.items() for row, e in steps
                 if db[v := row[u]] == level]
        if level:
            ahead = sorted({v for _, _, v in found})
            first = len(cells)
            ids = dict(zip(ahead, range(first, first + len(ahead)), strict=True))
            cells.extend(ahead)
            phases.extend([phase] * len(ahead))
            remaining.extend([level + offset] * len(ahead))
            succ.extend([] for _ in ahead)
            if len(cells) > b.max_states:
                raise ModelSizeError.of(len(cells), b.max_states, b.robot, len(cells))
        else:
            ids = {dst: end(dst)}
        for i, e, v in found:
            succ[i].append((e, ids[v]))
        layer = ids


def build_model(
    layout: Layout,
    task: Task,
    *,
    blocked: Iterable[Cell] = (),
    paths: GridPaths | None = None,
    max_states: int | None = None,
) -> RobotModel:
    """Build the automaton of one robot from its task and where it is now.

    Parameters
    ----------
    layout
        The warehouse.
    task
        Start, item and goal; ``task.position`` (``None`` = waiting area) and ``task.carrying``
        say which part of the task is left. Only that part is modelled: history is not replanned.
    blocked
        Cells treated as obstacles (fallen boxes, failed robots).
    paths
        A shared :class:`GridPaths` for the same layout and blocked cells (faster for many models).
    max_states
        The most states the automaton may have (default :data:`MAX_MODEL_STATES`).

    Raises
    ------
    ScenarioError
        The task does not fit the layout.
    ModelSizeError
        The automaton would have more than ``max_states`` states.
    UnreachableError
        The item or the goal cannot be reached; names the robot and the cells.

    Examples
    --------
    >>> from fleet.models.layout import parse_ascii
    >>> lay = parse_ascii(["...", ".#.", "..."])
    >>> m = build_model(lay, Task(robot=1, start=2, item=5, goal=8))
    >>> [m.cells[s] for s in range(m.num_states)], m.trip_length()
    ([0, 2, 5, 8, 10], 4)
    """
    blocked_set = frozenset(int(c) for c in blocked)
    validate_task(layout, task, blocked_set)
    if task.rescue and task.item in blocked_set:
        # The failed robot's cell is an obstacle for everyone but its rescuer.
        blocked_set = blocked_set - {task.item}
        paths = None
    if paths is None:
        paths = GridPaths(layout, blocked_set)
    elif paths.blocked != blocked_set:
        raise LayoutError("build_model: 'paths' was built for other blocked cells")
    b = _Builder(task.robot, layout.delivery,
                 MAX_MODEL_STATES if max_states is None else max_states)
    here = task.position
    carrying = task.carrying or task.item is None
    if here is not None and task.item is not None and here == task.item and not task.carrying:
        # In the item cell itself: the only move left in this leg is south, out of the shelf.
        down = layout.below(task.item)
        if down in paths.blocked:
            raise UnreachableError(
                f"robot {task.robot}: cannot leave item cell {task.item}: the cell below it, "
                f"{down}, is blocked")
        length3 = _leg_length(paths, down, task.goal, task.robot, "goal")
        s = b.node(AT_ITEM, task.item, length3 + 2)
        _finish(b, paths, task, s, start_leg=down, length3=length3)
        return _freeze(b, task, initial=s)
    entry = here if here is not None else task.start
    if entry in paths.blocked:
        raise UnreachableError(f"robot {task.robot}: start cell {entry} is blocked")
    if here is None:
        s0 = b.node(WAITING, 0, 0)
    if not carrying and task.item is not None and task.rescue and layout.is_aisle(task.item):
        target = task.item
        length3 = _leg_length(paths, target, task.goal, task.robot, "goal")
        length1 = _leg_length(paths, entry, target, task.robot, "rescue target")
        first_key = (TO_GOAL, entry) if entry == target else (TO_ITEM, entry)
        first = b.node(first_key[0], first_key[1], length1 + length3 + 1)
        _segment(b, paths, TO_ITEM, entry, target, length3 + 1, "rescue target", (TO_GOAL, target))
        _segment(b, paths, TO_GOAL, target, task.goal, 1, "goal")
        _leave(b, task)
    else:
        first = _expand(b, paths, task, _plan(layout, task, paths, entry))
    if here is None:
        b.remaining[s0] = b.remaining[first] + 1
        b.edge(s0, SOUTH, first)
        return _freeze(b, task, initial=s0)
    return _freeze(b, task, initial=first)


_CARRY, _ABOVE_BELOW, _ADJACENT = 0, 1, 2


@dataclass(frozen=True)
class _Plan:
    """The shape of a model from ``entry``: ``kind`` (carrying, or picking by the
    above-below or the adjacent rule), leg 1 from ``entry`` to ``target`` (the cell above the
    item, or the access cell; none when carrying) and leg 3 from ``resume`` (below the item, the
    access cell, or ``entry``) to ``goal``, of ``length1`` and ``length3`` events."""

    kind: int
    entry: Cell
    target: Cell
    resume: Cell
    goal: Cell
    length1: int
    length3: int


def _plan(layout: Layout, task: Task, paths: GridPaths, entry: Cell) -> _Plan:
    """The legs of ``task`` from ``entry`` (not a rescue of a robot in an aisle), or the
    :class:`UnreachableError` that building its model raises."""
    goal = task.goal
    if task.carrying or task.item is None:
        length3 = _leg_length(paths, entry, goal, task.robot, "goal")
        return _Plan(_CARRY, entry, entry, entry, goal, 0, length3)
    if task.item in paths.blocked:
        raise UnreachableError(
            f"robot {task.robot}: item cell {task.item} is blocked (a fallen box or a robot)"
        )
    if layout.access == "above-below":
        up, down = layout.above(task.item), layout.below(task.item)
        if up in paths.blocked or down in paths.blocked:
            cut = up if up in paths.blocked else down
            raise UnreachableError(
                f"robot {task.robot}: item cell {task.item} cannot be reached: its access "
                f"cell {cut} is blocked"
            )
        length3 = _leg_length(paths, down, goal, task.robot, "goal")
        length1 = _leg_length(paths, entry, up, task.robot, "item access")
        return _Plan(_ABOVE_BELOW, entry, up, down, goal, length1, length3)
    access = _best_access(paths, layout, task, entry)
    length3 = _leg_length(paths, access, goal, task.robot, "goal")
    return _Plan(_ADJACENT, entry, access, access, goal, int(paths.dist(access)[entry]), length3)


def _expand(b: _Builder, paths: GridPaths, task: Task, plan: _Plan) -> int:
    """Add the states of ``plan`` to ``b``, one leg at a time; the first state's index."""
    entry, length1, length3 = plan.entry, plan.length1, plan.length3
    if plan.kind == _CARRY:
        first = b.node(TO_GOAL, entry, length3 + 1)
        _segment(b, paths, TO_GOAL, entry, plan.goal, 1, "goal")
    elif plan.kind == _ABOVE_BELOW:
        up, down = plan.target, plan.resume
        first = b.node(TO_ITEM, entry, length1 + length3 + 3)
        _segment(b, paths, TO_ITEM, entry, up, length3 + 3, "item access")
        item = b.node(AT_ITEM, task.item or 0, length3 + 2)
        below = b.node(TO_GOAL, down, length3 + 1)
        b.edge(b.index[(TO_ITEM, up)], SOUTH, item)
        b.edge(item, SOUTH, below)
        _segment(b, paths, TO_GOAL, down, plan.goal, 1, "goal")
    else:
        access = plan.target
        first_key = (TO_GOAL, entry) if entry == access else (TO_ITEM, entry)
        first = b.node(first_key[0], first_key[1], length1 + length3 + 1)
        _segment(b, paths, TO_ITEM, entry, access, length3 + 1, "item access", (TO_GOAL, access))
        _segment(b, paths, TO_GOAL, access, plan.goal, 1, "goal")
    _leave(b, task)
    return first


def _leg_length(paths: GridPaths, src: Cell, dst: Cell, robot: RobotId, what: str) -> int:
    d = int(paths.dist(dst)[src])  # (read from the target's row, shared by many robots)
    if d >= INF:
        raise UnreachableError(f"robot {robot}: {what} cell {dst} cannot be reached from cell {src}")
    return d


def _best_access(paths: GridPaths, layout: Layout, task: Task, entry: Cell) -> Cell:
    item = task.item if task.item is not None else 0
    dg = paths.dist(task.goal)
    options = [
        (int(paths.dist(a)[entry]) + int(dg[a]), a)
        for a in layout.access_cells(item) if paths.passable[a]
    ]
    options = [o for o in options if o[0] < INF]
    if not options:
        raise UnreachableError(
            f"robot {task.robot}: item cell {task.item} has no reachable access cell from {entry}"
        )
    return min(options)[1]


def _finish(
    b: _Builder, paths: GridPaths, task: Task, item_state: int, start_leg: Cell, length3: int
) -> None:
    below = b.node(TO_GOAL, start_leg, length3 + 1)
    b.edge(item_state, SOUTH, below)
    _segment(b, paths, TO_GOAL, start_leg, task.goal, 1, "goal")
    _leave(b, task)


def _leave(b: _Builder, task: Task) -> None:
    done = b.node(DELIVERED, b.delivery, 0)
    b.edge(b.index[(TO_GOAL, task.goal)], SOUTH, done)


def _freeze(b: _Builder, task: Task, initial: int, marked: int | None = None) -> RobotModel:
    if len(b.cells) > b.max_states:  # (the states added after the legs' middle layers)
        raise ModelSizeError.of(len(b.cells), b.max_states, b.robot, len(b.cells))
    return RobotModel(
        robot=task.robot,
        task=task,
        cells=b.cells,
        phases=b.phases,
        **split_moves(b.succ),
        remaining=b.remaining,
        initial=initial,
        marked=b.index[(DELIVERED, b.delivery)] if marked is None else marked,
        delivery=b.delivery,
    )


REVERSE = {1: 5, 5: 1, 3: 7, 7: 3}
"""The opposite of each direction (event code 1, 3, 5, 7: N, E, S, W)."""


def without_reversing(m: RobotModel, heading: int) -> RobotModel:
    """``m`` less its paths that start by reversing a robot heading ``heading`` (the direction
    of its last move): the shortest paths whose first move goes on forward, at the cost of a
    pass over ``m``; ``m`` itself if no first move reverses. For a robot with no item left to
    pick this is the language of :func:`build_detour_model` with ``slack=0`` and that heading
    (which also forbids reversing at an item's access cell later on).

    Raises
    ------
    UnreachableError
        Every first move reverses (the robot faces a dead end).
    """
    bad = REVERSE.get(heading)
    out0 = m.next_events[m.initial]
    first = [(e, t) for e, t in zip(out0, m.next_states[m.initial], strict=True)
             if e % 10 != bad]
    if len(first) == len(out0):
        return m
    if not first:
        raise UnreachableError(
            f"robot {m.robot}: every shortest path from cell {m.cells[m.initial]} starts by "
            f"reversing")
    keep = [False] * m.num_states
    keep[m.initial] = True
    todo = [t for _, t in first]
    for t in todo:
        keep[t] = True
    while todo:
        s = todo.pop()
        for t in m.next_states[s]:
            if not keep[t]:
                keep[t] = True
                todo.append(t)
    new = [-1] * m.num_states
    states = [s for s in range(m.num_states) if keep[s]]
    for i, s in enumerate(states):
        new[s] = i
    moves = [tuple(zip(*first, strict=True)) if s == m.initial
             else (m.next_events[s], m.next_states[s]) for s in states]
    return RobotModel(
        robot=m.robot, task=m.task, cells=[m.cells[s] for s in states],
        phases=[m.phases[s] for s in states], next_events=[e for e, _ in moves],
        next_states=[tuple(new[t] for t in ts) for _, ts in moves],
        remaining=[m.remaining[s] for s in states], initial=new[m.initial],
        marked=new[m.marked], delivery=m.delivery,
    )
