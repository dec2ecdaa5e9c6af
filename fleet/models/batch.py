"""Many robots' automata at once: the models of :func:`~fleet.models.automaton.build_model`,
state for state, with every robot's legs expanded together by numpy.

The distances to every leg's target come from one batched breadth-first search
(:meth:`~fleet.models.paths.GridPaths.prefetch`), the DAGs of all shortest paths of all legs
from :func:`~fleet.models.paths.shortest_path_layers`, and the states and moves of every
automaton are laid out in flat arrays before they become each model's lists and tuples (the
tests compare the two builders).
"""

from __future__ import annotations

import gc
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager

import numpy as np

from fleet.errors import LayoutError, ModelSizeError, ScenarioError, UnreachableError
from fleet.models.automaton import (
    _ABOVE_BELOW,
    _ADJACENT,
    _CARRY,
    AT_ITEM,
    DELIVERED,
    MAX_MODEL_STATES,
    TO_GOAL,
    TO_ITEM,
    RobotModel,
    _Plan,
    _plan,
    build_model,
    validate_task,
)
from fleet.models.layout import Layout
from fleet.models.paths import DIRECTIONS, GridPaths, shortest_path_layers
from fleet.types import SOUTH, Cell, Event, RobotId, Task

__all__ = ["build_models"]

_MAX_BATCH_ROBOT = 2**59  # (10 x id + 7 within int64)
_ROW_BYTES = 2**28
"""The distance rows a build reads at once: 256 MB of them (at least the cache's size), so
that a wide map's rows, megabytes each, come a group of robots at a time (16 rows of the
largest layout); 6,600 rows of the MovingAI warehouse."""


def build_models(
    layout: Layout, tasks: Sequence[Task], *, blocked: Iterable[Cell] = (),
    paths: GridPaths | None = None, max_states: int | None = None,
) -> list[RobotModel]:
    """Build the models of many robots: the automata of :func:`build_model`, state for state.

    Distances to every leg's target come from one batched breadth-first search, and the legs of
    all robots are expanded together (1,000 robots on the 161 x 63 MovingAI warehouse:
    0.5-0.7 s, 0.25-0.35 s with the distance rows already in ``paths``, where one model at a
    time took 2-2.5 s; BENCHMARKS.md). When the rows the robots read are more than 256 MB (a
    wide map's rows are megabytes each), the robots are built a group at a time, each
    group's rows in the cache of ``paths`` (read in place when one prefetch computed them all,
    otherwise copied together for the expansion: :meth:`GridPaths.stacked`).

    ``paths``: a :class:`GridPaths` of the same layout and blocked cells to share (its cached
    distances serve later searches too, such as PIBT's). ``max_states``: the most states all
    the automata may hold together (default ``MAX_MODEL_STATES`` as this module reads it,
    :data:`~fleet.models.automaton.MAX_MODEL_STATES`).

    Raises :class:`ScenarioError` on duplicate robot ids, :class:`ModelSizeError` past
    ``max_states``, and the error :func:`build_model` raises for a task that does not fit.
    """
    seen: set[RobotId] = set()
    for t in tasks:
        if t.robot in seen:
            raise ScenarioError(f"duplicate robot id {t.robot}")
        seen.add(t.robot)
    if max_states is None:
        max_states = MAX_MODEL_STATES
    blocked_set = frozenset(int(c) for c in blocked)
    if paths is None:
        paths = GridPaths(layout, blocked_set)
    elif paths.blocked != blocked_set or paths.layout is not layout:
        raise LayoutError("build_models: 'paths' was built for another layout or blocked cells")
    # The common shapes are built together (:func:`_build_many`); a rescue and a robot standing
    # in its item cell one by one (:func:`build_model`: the same models, as the tests check).
    # (events are 10 x the robot id in int64 arrays: larger ids are built one by one)
    together = all(t.robot < _MAX_BATCH_ROBOT for t in tasks)
    alone = [not together or t.rescue or (
        t.position is not None and t.position == t.item and not t.carrying) for t in tasks]
    groups = _by_rows(layout, [t for t, a in zip(tasks, alone, strict=True) if not a],
                      max(paths.max_rows, _ROW_BYTES // (4 * len(paths.passable))))
    groups = groups or [([], set())]  # (robots built alone only)
    built: dict[RobotId, RobotModel] = {}
    spent = 0

    def count(m: RobotModel) -> None:
        nonlocal spent
        built[m.robot] = m
        spent += m.num_states
        if spent > max_states:
            raise ModelSizeError.of(spent, max_states, m.robot, m.num_states)

    def past(e: ModelSizeError) -> ModelSizeError:
        """``e``, of a build given what was left of the cap, counting the states spent."""
        return ModelSizeError.of(spent + e.states, max_states, e.robot, e.largest)

    def alone_model(t: Task) -> RobotModel:
        try:
            return build_model(layout, t, blocked=paths.blocked,
                               paths=None if t.rescue else paths, max_states=max_states - spent)
        except ModelSizeError as e:
            raise past(e) from None

    # (one group, as the rows mostly fit: every task in order, so that the first task that
    # does not fit raises; more groups: a group at a time, by goal, then the robots built
    # alone, so that the error of another bad task may come first)
    single = len(groups) == 1
    for group, sources in groups:
        paths.prefetch(c for c in sources if 1 <= c <= layout.size)
        planned: list[tuple[Task, _Plan]] = []
        for t, a in zip(tasks, alone, strict=True) if single else ((t, False) for t in group):
            if a:
                count(alone_model(t))
                continue
            validate_task(layout, t, paths.blocked)
            entry = t.position if t.position is not None else t.start
            if entry in paths.blocked:
                raise UnreachableError(f"robot {t.robot}: start cell {entry} is blocked")
            planned.append((t, _plan(layout, t, paths, entry)))
        try:
            with _collector_paused():
                models = _build_many(layout, paths, planned, max_states - spent)
        except ModelSizeError as e:
            raise past(e) from None
        for m in models:
            count(m)
    if not single:
        for t, a in zip(tasks, alone, strict=True):
            if a:
                count(alone_model(t))
    return [built[t.robot] for t in tasks]


def _sources(layout: Layout, t: Task) -> set[Cell]:
    """The cells whose distance rows the model of ``t`` reads: its legs' targets."""
    out = {t.goal}
    if t.item is not None and layout.is_shelf(t.item):
        if layout.access == "above-below":
            out.add(layout.above(t.item))
        else:
            out.update(layout.access_cells(t.item))
    return out


def _by_rows(layout: Layout, tasks: Sequence[Task], rows: int
             ) -> list[tuple[list[Task], set[Cell]]]:
    """``tasks`` in groups whose models read at most ``rows`` distance rows each (a task that
    alone reads more makes a group of its own), with the rows' cells; all of them, in order,
    when they fit at once. Otherwise the tasks go by goal, so that the robots sharing a goal
    share its row."""
    need = {t.robot: _sources(layout, t) for t in tasks}
    every = set().union(*need.values())
    if len(every) <= rows:
        return [(list(tasks), every)] if tasks else []
    groups: list[tuple[list[Task], set[Cell]]] = []
    group: list[Task] = []
    held: set[Cell] = set()
    for t in sorted(tasks, key=lambda t: (t.goal, t.robot)):
        if group and len(held | need[t.robot]) > rows:
            groups.append((group, held))
            group, held = [], set()
        group.append(t)
        held |= need[t.robot]
    groups.append((group, held))
    return groups


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector while the models' million tuples are created: they
    hold no cycles, yet each burst of allocations set off collections that walk the objects
    alive (BENCHMARKS.md, the 1,000 automata's build). The collector's previous state is
    restored."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _build_many(
    layout: Layout, paths: GridPaths, planned: Sequence[tuple[Task, _Plan]], max_states: int,
) -> list[RobotModel]:
    """The models of ``planned``, numbered exactly as :func:`~fleet.models.automaton.build_model` numbers them, with every
    leg expanded together by :func:`~fleet.models.paths.shortest_path_layers`.

    A model is laid out as: the waiting area (if the robot is off the grid), leg 1's states,
    the item cell (above-below), leg 3's states (adjacent: less its first, which is leg 1's
    last, its phase that of leg 3), the delivered state.
    """
    if not planned:
        return []
    n = len(planned)
    kind = np.array([p.kind for _, p in planned])
    wait = np.array([t.position is None for t, _ in planned], dtype=np.int64)
    robot = np.array([t.robot for t, _ in planned], dtype=np.int64)
    len3 = np.array([p.length3 for _, p in planned], dtype=np.int64)
    has1 = kind != _CARRY
    # legs: leg 1 of the models that pick, then leg 3 of every model
    owner = np.concatenate([np.flatnonzero(has1), np.arange(n)])
    is3 = np.arange(len(owner)) >= int(has1.sum())
    src = np.array([p.entry for _, p in planned if p.kind != _CARRY]
                   + [p.resume for _, p in planned], dtype=np.int64)
    dst = [p.target for _, p in planned if p.kind != _CARRY] + [p.goal for _, p in planned]
    targets = sorted(set(dst))
    rows, row_at = paths.stacked(targets)
    row_of = row_at[np.searchsorted(np.array(targets), np.array(dst))]
    robots = np.array([t.robot for t, _ in planned], dtype=np.int64)
    L = shortest_path_layers(layout.neighbour_table, rows, row_of, src, max_states=max_states,
                             owners=robots[owner])
    size_leg = np.bincount(L.state_leg, minlength=len(owner))
    n1 = np.zeros(n, dtype=np.int64)
    n1[owner[~is3]] = size_leg[~is3]
    n3 = size_leg[is3]
    ab, adj = kind == _ABOVE_BELOW, kind == _ADJACENT
    base3 = wait + n1 + ab - adj  # leg 3's first state (adjacent: leg 1's last)
    size = base3 + n3 + 1
    offset = np.concatenate([[0], np.cumsum(size)[:-1]])
    base = np.where(is3, base3[owner], wait[owner]) + offset[owner]  # per leg, global
    total = int(size.sum())
    cells = np.zeros(total, dtype=np.int64)
    phases = np.zeros(total, dtype=np.int64)
    remaining = np.zeros(total, dtype=np.int64)
    # leg states (an adjacent model's leg-3 start is its leg-1 end, written once)
    keep = ~(is3[L.state_leg] & adj[owner[L.state_leg]] & (L.state_local == 0))
    g = base[L.state_leg] + L.state_local
    leg_phase = np.where(is3, TO_GOAL, TO_ITEM)
    leg_offset = np.where(is3, 1, len3[owner] + np.where(ab[owner], 3, 1))
    cells[g[keep]] = L.state_cell[keep]
    phases[g[keep]] = leg_phase[L.state_leg[keep]]
    remaining[g[keep]] = L.state_level[keep] + leg_offset[L.state_leg[keep]]
    phases[(offset + wait + n1 - 1)[adj]] = TO_GOAL  # the access cell ends leg 1, starts leg 3
    item_at = (offset + wait + n1)[ab]
    cells[item_at] = [t.item or 0 for t, p in planned if p.kind == _ABOVE_BELOW]
    phases[item_at] = AT_ITEM
    remaining[item_at] = len3[ab] + 2
    done = offset + size - 1
    cells[done], phases[done] = layout.delivery, DELIVERED
    first = offset + wait
    s0 = offset[wait == 1]
    remaining[s0] = remaining[first[wait == 1]] + 1  # (cells and phases of s0 are 0 already)
    # edges: the legs', then the south moves joining the pieces. An event is written as its
    # direction's index, a target as its state's number in its own model.
    e_src = [base[L.edge_leg] + L.edge_from]
    e_dst = [base[L.edge_leg] - offset[owner[L.edge_leg]] + L.edge_to]
    e_dir = [L.edge_dir]
    goal_at = offset + base3 + n3 - 1
    south = DIRECTIONS.index(SOUTH)
    joins = [(s0, (first - offset)[wait == 1]),
             (item_at - 1, item_at - offset[ab]),
             (item_at, item_at + 1 - offset[ab]),
             (goal_at, size - 1)]
    for frm, to in joins:
        e_src.append(frm)
        e_dst.append(to)
        e_dir.append(np.full(len(frm), south))
    src_all, dst_all, dir_all = (np.concatenate(x) for x in (e_src, e_dst, e_dir))
    # (targets as Python ints from one shared table, as the states' cells, phases and
    # remaining counts share it)
    numbers = np.array(range(max(int(size.max()), layout.delivery + 1, int(remaining.max()) + 1)),
                       dtype=object)
    next_events, next_states = _moves(robot, np.repeat(np.arange(n), size), src_all, dir_all,
                                      dst_all, numbers)
    cells_l, phases_l, remaining_l = (numbers[x].tolist() for x in (cells, phases, remaining))
    out = []
    for k, (t, _) in enumerate(planned):
        a, b = int(offset[k]), int(offset[k] + size[k])
        out.append(RobotModel(
            robot=t.robot, task=t, cells=cells_l[a:b], phases=phases_l[a:b],
            next_events=next_events[a:b], next_states=next_states[a:b],
            remaining=remaining_l[a:b], initial=0, marked=b - a - 1, delivery=layout.delivery))
    return out


def _moves(robot: np.ndarray, model_of: np.ndarray, src: np.ndarray, dirs: np.ndarray,
           dst: np.ndarray, numbers: np.ndarray
           ) -> tuple[list[tuple[Event, ...]], list[tuple[int, ...]]]:
    """Each state's ``next_events`` and ``next_states`` from the moves ``src[i] -> dst[i]``
    in direction ``dirs[i]`` (an index into :data:`DIRECTIONS`); a target is written as
    ``numbers[dst[i]]`` (shared Python ints). A state has one move per direction, in direction
    order, as :func:`~fleet.models.automaton.build_model` lists them.

    The states are taken a set of directions at a time (at most 16 sets): their targets are a
    column of a (state, direction) table per direction, zipped into tuples in C, and a model's
    states with the same set share one events tuple, and all states of one move share the
    one-tuples of a table. No sort of the moves, and no object per move (a tuple per state
    built in Python took half the time of building all the models).
    """
    states = len(model_of)
    table = np.zeros((len(DIRECTIONS), states),  # (targets: numbers within a model)
                     dtype=np.int32 if len(numbers) < 2**31 else np.int64)
    table[dirs, src] = dst
    # (each state's set of directions as a bit mask: a sum, as a state has each at most once)
    mask = np.bincount(src, weights=(1 << dirs).astype(np.float64),
                       minlength=states).astype(np.int64)
    events = np.empty(states, dtype=object)
    targets = np.empty(states, dtype=object)
    events.fill(())  # (an array from a list of empty tuples would be 2-d)
    targets.fill(())
    per_dir = [(10 * robot + d).tolist() for d in DIRECTIONS]
    # (a state of one move, two in three of them, takes its one-tuple from a table that every
    # model shares; fromiter keeps each tuple one object, where a list would make a 2-d array)
    singles = np.fromiter(zip(numbers.tolist()), dtype=object, count=len(numbers))
    present = np.flatnonzero(np.bincount(mask))
    for m in present[present > 0].tolist():  # (0: no moves)
        at = np.flatnonzero(mask == m)
        ds = [d for d in range(len(DIRECTIONS)) if m >> d & 1]
        if len(ds) == 1:
            targets[at] = singles[table[ds[0], at]]
        else:
            targets[at] = np.fromiter(zip(*(numbers[table[d, at]].tolist() for d in ds),
                                          strict=True), dtype=object, count=len(at))
        shared = np.fromiter(zip(*(per_dir[d] for d in ds), strict=True), dtype=object,
                             count=len(robot))
        events[at] = shared[model_of[at]]
    return events.tolist(), targets.tolist()
