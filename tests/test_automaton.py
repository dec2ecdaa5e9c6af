import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fleet.errors import ScenarioError, UnreachableError
from fleet.models.automaton import AT_ITEM, TO_GOAL, TO_ITEM, build_model
from fleet.models.batch import build_models
from fleet.models.layout import parse_ascii
from fleet.types import Task


def _grid_graph(lay, blocked=()):
    """Independent oracle: networkx grid graph of the passable aisle cells."""
    g = nx.Graph()
    cells = [c for c in lay.aisle_cells() if c not in blocked]
    g.add_nodes_from(cells)
    for c in cells:
        r, k = lay.rc(c)
        for d in (lay.cell(r, k + 1) if k < lay.cols else 0, lay.cell(r + 1, k) if r < lay.rows else 0):
            if d and d in g:
                g.add_edge(c, d)
    return g


def _shortest_edges(g, a, b):
    edges = set()
    for p in nx.all_shortest_paths(g, a, b):
        edges |= set(zip(p, p[1:], strict=False))
    return edges


def test_paper_figure_5_model(case_layout):
    """Robot 1 (start 7, item 32, goal 70): all shortest paths 7 -> 22 and 42 -> 70 (Fig. 5)."""
    m = build_model(case_layout, Task(robot=1, start=7, item=32, goal=70))
    g = _grid_graph(case_layout)
    expected = _shortest_edges(g, 7, 22) | _shortest_edges(g, 42, 70)
    expected |= {(0, 7), (22, 32), (32, 42), (70, 71)}
    got = {(m.cells[s], m.cells[t]) for s, _, t in m.transitions()}
    assert got == expected
    assert set(m.cells) == {c for e in expected for c in e}
    # Events 10k+1/3/5/7 by direction; entering, the item and leaving are south (eq. (2)).
    for s, e, t in m.transitions():
        a, b = m.cells[s], m.cells[t]
        if a == 0 or b == 71 or b - a == 10:
            assert e == 15
        elif a - b == 10:
            assert e == 11
        elif b - a == 1:
            assert e == 13
        else:
            assert e == 17
    assert m.trip_length() == nx.shortest_path_length(g, 7, 22) + 2 + nx.shortest_path_length(g, 42, 70) + 2
    assert m.remaining[m.marked] == 0


def test_every_path_has_trip_length(case_layout):
    m = build_model(case_layout, Task(robot=3, start=1, item=59, goal=61))
    lengths = {m.marked: {0}}
    for s in sorted(range(m.num_states), key=lambda s: m.remaining[s]):
        for _, t in m.succ[s]:
            lengths.setdefault(s, set()).update(x + 1 for x in lengths[t])
    assert all(lengths[s] == {m.remaining[s]} for s in range(m.num_states))


def test_phase_keeps_legs_apart():
    """A cell on both legs is two states: the robot cannot skip its item."""
    lay = parse_ascii(["...", ".#.", "..."], start_cells=[4], goal_cells=[6])
    m = build_model(lay, Task(robot=1, start=4, item=5, goal=6))
    # 4 -> 1 -> 2 -> (5) -> 8 -> 9 -> 6: no cell repeats, but check phases are consistent.
    assert {m.phases[s] for s in range(m.num_states) if m.cells[s] == 5} == {AT_ITEM}
    lay2 = parse_ascii(["....", ".#..", "...."], start_cells=[7], goal_cells=[3])
    m2 = build_model(lay2, Task(robot=1, start=7, item=6, goal=3))
    dup = [c for c in set(m2.cells) if m2.cells.count(c) > 1]
    for c in dup:
        assert {m2.phases[s] for s in range(m2.num_states) if m2.cells[s] == c} == {TO_ITEM, TO_GOAL}


def test_rebuilt_from_current_cell_with_obstacle(case_layout):
    g = _grid_graph(case_layout, blocked={54})
    m = build_model(
        case_layout, Task(robot=1, start=7, item=32, goal=70, position=43, carrying=True), blocked={54}
    )
    assert m.cells[m.initial] == 43 and 54 not in m.cells
    got = {(m.cells[s], m.cells[t]) for s, _, t in m.transitions()}
    assert got == _shortest_edges(g, 43, 70) | {(70, 71)}


def test_robot_in_item_cell_leaves_south(case_layout):
    m = build_model(case_layout, Task(robot=2, start=1, item=32, goal=61, position=32))
    assert m.cells[m.initial] == 32 and [m.cells[t] for _, t in m.succ[m.initial]] == [42]


def test_no_item_task(case_layout):
    m = build_model(case_layout, Task(robot=4, start=1, goal=61))
    assert m.trip_length() == 1 + nx.shortest_path_length(_grid_graph(case_layout), 1, 61) + 1


def test_adjacent_access_rule():
    lay = parse_ascii(["...", "@#@", "..."], access="adjacent", default_ends=False)
    with pytest.raises(UnreachableError, match="item cell 5 has no reachable access cell"):
        build_model(lay, Task(robot=1, start=1, item=5, goal=8))
    lay = parse_ascii([".....", "..#..", "....."], access="adjacent", default_ends=False)
    m = build_model(lay, Task(robot=1, start=1, item=8, goal=15))
    assert 8 not in m.cells  # picked from an adjacent aisle cell, not entered
    assert m.trip_length() == 1 + 6 + 1


def test_unreachable_goal_names_robot_and_cells(case_layout):
    # Block every passage of the shelf row 6: no way from row 5 to row 7.
    with pytest.raises(UnreachableError, match=r"robot 9: goal cell 65 cannot be reached from cell 4[0-9]"):
        build_model(case_layout, Task(robot=9, start=1, item=32, goal=65), blocked={51, 54, 57, 60})


@pytest.mark.parametrize(
    ("task", "message"),
    [
        (Task(robot=1, start=12, item=32, goal=70), "start cell 12 is not an aisle cell"),
        (Task(robot=1, start=21, item=32, goal=70), "start cell 21 is not one of the start cells"),
        (Task(robot=1, start=1, item=34, goal=70), "item cell 34 is not a shelf cell"),
        (Task(robot=1, start=1, item=32, goal=52), "goal cell 52 is not an aisle cell"),
        (Task(robot=0, start=1, item=32, goal=70), "robot id 0"),
        (Task(robot=1, start=1, item=32, goal=99), "goal cell 99 is outside"),
    ],
)
def test_bad_tasks(case_layout, task, message):
    with pytest.raises(ScenarioError, match=message):
        build_model(case_layout, task)


def test_item_without_access_cell():
    lay = parse_ascii(["...", ".#.", ".#.", "..."])
    with pytest.raises(ScenarioError, match="item cell 5 has no aisle cell both above and below"):
        build_model(lay, Task(robot=1, start=1, item=5, goal=10))


def test_duplicate_robot_ids(case_layout):
    with pytest.raises(ScenarioError, match="duplicate robot id 3"):
        build_models(case_layout, [Task(3, 1, 61, 32), Task(3, 2, 62, 32)])


def _oracle_edges(g, a, b):
    """Edges on shortest ``a -> b`` paths, from networkx distances: (u, v) is on one exactly
    when d(a, u) + 1 + d(v, b) = d(a, b)."""
    da = nx.single_source_shortest_path_length(g, a)
    db = nx.single_source_shortest_path_length(g, b)
    return {(u, v) for u in g for v in g[u]
            if u in da and v in db and da[u] + 1 + db[v] == da[b]}


@st.composite
def _grid_tasks(draw):
    """A random open grid (rows of '.', '#' shelves), blocked cells, and a task from a cell on
    it, with an item picked from an adjacent aisle or none."""
    rows, cols = draw(st.integers(2, 7)), draw(st.integers(2, 8))
    shelf = draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols))
    lines = ["".join("#" if shelf[r * cols + c] else "." for c in range(cols))
             for r in range(rows)]
    lay = parse_ascii(lines, access="adjacent", default_ends=False)
    aisle = lay.aisle_cells()
    assume(len(aisle) >= 2)
    start, goal = draw(st.sampled_from(aisle)), draw(st.sampled_from(aisle))
    here = draw(st.sampled_from(aisle))
    blocked = set(draw(st.lists(st.sampled_from(aisle), max_size=3))) - {start, goal, here}
    shelves = [c for c in range(1, lay.size + 1) if lay.is_shelf(c) and lay.access_cells(c)]
    item = draw(st.sampled_from(shelves)) if shelves and draw(st.booleans()) else None
    on_grid = draw(st.booleans())
    return lay, Task(1, start, goal, item=item, position=here if on_grid else None), blocked


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(_grid_tasks())
def test_models_have_exactly_the_shortest_paths_networkx_finds(inst):
    """Every transition of a model, and no other, lies on a shortest path of its legs (the
    access cell the one minimising the whole trip, lowest cell on ties), by networkx."""
    lay, task, blocked = inst
    g = _grid_graph(lay, blocked)
    entry = task.start if task.position is None else task.position
    legs = []
    if task.item is None:
        legs.append((entry, task.goal))
    else:
        d = dict(nx.all_pairs_shortest_path_length(g))
        options = [(d[entry][a] + d[a][task.goal], a) for a in lay.access_cells(task.item)
                   if a in g and a in d[entry] and task.goal in d[a]]
        if options:
            access = min(options)[1]
            legs += [(entry, access), (access, task.goal)]
    try:
        m = build_model(lay, task, blocked=blocked)
    except UnreachableError:
        assert not legs or any(b not in nx.node_connected_component(g, a) for a, b in legs)
        return
    expected = set().union(*(_oracle_edges(g, a, b) for a, b in legs))
    expected.add((task.goal, lay.delivery))
    if task.position is None:
        expected.add((0, task.start))
    got = {(m.cells[s], m.cells[t]) for s, _, t in m.transitions()}
    assert got == expected
    # Events name the direction of a move on the grid: 1 N, 3 E, 5 S, 7 W.
    for s, e, t in m.transitions():
        a, b = m.cells[s], m.cells[t]
        if a > 0 and b < lay.delivery:
            assert e % 10 == {-lay.cols: 1, 1: 3, lay.cols: 5, -1: 7}[b - a]
    assert m.trip_length() == sum(nx.shortest_path_length(g, a, b) for a, b in legs) + 1 + (
        task.position is None)


_FIELDS = ("robot", "task", "cells", "phases", "next_events", "next_states", "succ", "remaining",
           "initial", "marked", "delivery")


@st.composite
def _fleet_tasks(draw):
    """A random grid under either access rule, blocked cells, and up to 12 robots with tasks of
    every shape: off or on the grid, carrying, picking, without an item, standing in the item
    cell, rescuing another robot."""
    access = draw(st.sampled_from(["adjacent", "above-below"]))
    rows, cols = draw(st.integers(2, 7)), draw(st.integers(2, 8))
    shelf = draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols))
    lines = ["".join("#" if shelf[r * cols + c] else "." for c in range(cols)) for r in range(rows)]
    lay = parse_ascii(lines, access=access, default_ends=False)
    aisle = lay.aisle_cells()
    assume(len(aisle) >= 2)
    blocked = frozenset(draw(st.lists(st.sampled_from(aisle), max_size=3)))
    shelves = [c for c in range(1, lay.size + 1) if lay.is_shelf(c)]
    tasks = []
    for r in range(1, draw(st.integers(1, 12)) + 1):
        start, goal = draw(st.sampled_from(aisle)), draw(st.sampled_from(aisle))
        item = draw(st.sampled_from(shelves)) if shelves and draw(st.booleans()) else None
        shape = draw(st.sampled_from(["off", "on", "carrying", "in item", "rescue"]))
        here = draw(st.sampled_from(aisle))
        if shape == "rescue":
            tasks.append(Task(r, start, goal, item=draw(st.sampled_from(aisle)), rescue=True,
                              position=None if draw(st.booleans()) else here))
        elif shape == "in item" and item is not None:
            tasks.append(Task(r, start, goal, item=item, position=item))
        else:
            tasks.append(Task(r, start, goal, item=item, position=None if shape == "off" else here,
                              carrying=shape == "carrying"))
    return lay, tasks, blocked


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(_fleet_tasks())
def test_models_built_together_are_the_models_built_one_by_one(inst):
    """build_models expands every robot's legs at once (fleet.models.paths); build_model one
    leg at a time: the same automata, state for state and move for move, or the same error."""
    from fleet.errors import FleetError
    from fleet.models.paths import GridPaths

    lay, tasks, blocked = inst
    paths = GridPaths(lay, blocked)
    one_by_one, errors = [], []
    for t in tasks:
        try:
            one_by_one.append(build_model(lay, t, blocked=blocked, paths=None if t.rescue else paths))
        except FleetError as exc:
            errors.append(str(exc))
    try:
        together = build_models(lay, tasks, blocked=blocked)
    except FleetError as exc:
        assert str(exc) in errors
        return
    assert not errors
    for a, b in zip(together, one_by_one, strict=True):
        assert [getattr(a, f) for f in _FIELDS] == [getattr(b, f) for f in _FIELDS]


def test_a_models_moves_read_as_pairs_by_event_and_by_target(case_layout):
    """``after``, ``event_to``, ``succ`` and ``transitions`` read the same moves; an event not
    defined at a state is a KeyError; states of a model with the same directions share their
    event tuple (the batch builder makes one per model and direction sequence)."""
    tasks = [Task(3, 1, 61, item=59), Task(4, 2, 62, item=33), Task(5, 5, 65, position=25)]
    for m in build_models(case_layout, tasks):
        moves = 0
        for s in range(m.num_states):
            pairs = list(zip(m.next_events[s], m.next_states[s], strict=True))
            assert list(m.succ[s]) == pairs
            assert len({e for e, _ in pairs}) == len(pairs)  # (one move per event)
            for e, t in pairs:
                assert m.after(s, e) == t and m.event_to(s, t) == e
                assert m.cells[t] != m.cells[s] and e // 10 == m.robot
            for e in set(m.events) - set(m.next_events[s]):
                with pytest.raises(KeyError):
                    m.after(s, e)
            moves += len(pairs)
        assert m.transitions() == [(s, e, t) for s, out in enumerate(m.succ) for e, t in out]
        assert len(m.transitions()) == moves
        shared = {}
        for ev in m.next_events:
            assert shared.setdefault(ev, ev) is ev


@settings(max_examples=100, deadline=None)
@given(_fleet_tasks())
def test_distance_rows_are_networkx_shortest_path_lengths(inst):
    from fleet.models.paths import INF, GridPaths

    lay, _, blocked = inst
    g = _grid_graph(lay, blocked)
    together, alone = GridPaths(lay, blocked), GridPaths(lay, blocked)
    sources = sorted(g)[:9]
    together.prefetch(sources)  # (level by level, for a batch; Dijkstra for a few sources)
    for s in sources:
        want = nx.single_source_shortest_path_length(g, s)
        for row in (together.dist(s), alone.dist(s)):
            assert row.dtype == np.int32
            assert {c: int(row[c]) for c in range(len(row)) if row[c] < INF} == want


def test_stacked_rows_are_the_rows_read_in_place_when_one_request_computed_them(case_layout):
    from fleet.models.paths import GridPaths

    paths = GridPaths(case_layout)
    cells = [c for c in range(1, case_layout.size + 1) if case_layout.is_aisle(c)]
    paths.prefetch(cells[:20])
    want = sorted(cells[3:15], reverse=True)
    rows, at = paths.stacked(want)
    assert np.shares_memory(rows, paths.dist(cells[0]))  # (one block: no copy)
    for c, i in zip(want, at.tolist(), strict=True):
        assert np.array_equal(rows[i], GridPaths(case_layout).dist(c))
    paths.prefetch(cells[20:22])  # (another request: another block, so a stack)
    rows, at = paths.stacked([cells[0], cells[21]])
    assert not np.shares_memory(rows, paths.dist(cells[0])) and at.tolist() == [0, 1]
    assert np.array_equal(rows[1], GridPaths(case_layout).dist(cells[21]))
    # A request larger than the cache stays whole until the next miss trims the cache; the
    # rows kept then are copied out of their block, so that the block is freed.
    small = GridPaths(case_layout, max_rows=4)
    small.prefetch(cells[:10])
    block = small.dist(cells[0]).base
    assert all(small.dist(c).base is block for c in cells[:10])
    small.prefetch(cells[10:11])
    kept = list(small._rows)
    assert len(kept) == 4 and cells[10] in kept
    for c in kept:
        assert not np.shares_memory(small.dist(c), block)
        assert np.array_equal(small.dist(c), GridPaths(case_layout).dist(c))


def test_the_distance_cache_keeps_the_rows_asked_for(case_layout, monkeypatch):
    """A request larger than the cache keeps all its rows, and asking again computes nothing
    (the cache had dropped the oldest rows of a request as soon as it held more than its
    cap, and its caller then computed them again one by one); new rows push out the rows
    asked for least recently, never those of the request itself. Rows against networkx."""
    import fleet.models.paths as P

    computed: list[int] = []
    bfs = P._bfs_rows
    monkeypatch.setattr(P, "_bfs_rows", lambda g, src, out=None: computed.extend(src) or bfs(g, src, out))
    paths = P.GridPaths(case_layout, max_rows=3)
    a, b, c, d, e, f = 1, 2, 3, 4, 61, 62
    paths.prefetch([a, b, c, d])
    paths.prefetch([a, b, c, d])
    assert sorted(computed) == [a, b, c, d] and len(paths._rows) == 4
    paths.prefetch([a])  # a is now the row asked for most recently
    paths.prefetch([e])  # b and c, asked for least recently, make room
    assert list(paths._rows) == [d, a, e] and computed[-1] == e
    paths.prefetch([a, e, f])  # over the cap by one: none of the request's rows goes
    assert sorted(paths._rows) == [a, e, f]
    g = _grid_graph(case_layout, frozenset())
    for s in (a, e, f):
        want = nx.single_source_shortest_path_length(g, s)
        row = paths.dist(s)
        assert {x: int(row[x]) for x in range(len(row)) if row[x] < P.INF} == want
    assert sorted(computed) == [a, b, c, d, e, f]
    with pytest.raises(ValueError, match="max_rows 0 must be at least 1"):
        P.GridPaths(case_layout, max_rows=0)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(_fleet_tasks(), st.integers(1, 3), st.data())
def test_models_built_a_group_at_a_time_and_within_a_cap_on_states(inst, rows, data):
    """With a budget of rows for a build (here: the cache's size) too small for every row the
    robots read, build_models builds them a group at a time (the same automata, the cache
    never past its size or one robot's rows); ``max_states`` below the automata's states
    raises ModelSizeError (one line, with the count past the cap and a robot of the build), at
    or above it builds them."""
    import fleet.models.batch as batch
    from fleet.errors import FleetError, ModelSizeError
    from fleet.models.batch import _sources
    from fleet.models.paths import GridPaths

    lay, tasks, blocked = inst
    try:
        want = build_models(lay, tasks, blocked=blocked)
    except FleetError:
        assume(False)
    small = GridPaths(lay, blocked, max_rows=rows)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(batch, "_ROW_BYTES", 0)  # (a build's budget of rows: the cache's size)
        got = build_models(lay, tasks, blocked=blocked, paths=small)
    for a, b in zip(got, want, strict=True):
        assert [getattr(a, f) for f in _FIELDS] == [getattr(b, f) for f in _FIELDS]
    assert len(small._rows) <= max(rows, *(len(_sources(lay, t)) for t in tasks))
    total = sum(m.num_states for m in want)
    cap = data.draw(st.integers(0, total + 1))
    if total <= cap:
        assert [m.cells for m in build_models(lay, tasks, blocked=blocked, max_states=cap)] == [
            m.cells for m in want]
        return
    with pytest.raises(ModelSizeError) as err:
        build_models(lay, tasks, blocked=blocked, max_states=cap)
    e = err.value
    assert e.limit == cap and e.states > cap and e.robot in {t.robot for t in tasks}
    assert 0 < e.largest <= e.states and "\n" not in str(e) and f"more than {cap:,} states" in str(e)


def test_build_model_stops_past_its_cap_on_states(case_layout):
    """Exactly: every cap below the automaton's states raises (the states added after the
    legs' layers count too), every cap at or above it builds it."""
    from fleet.errors import ModelSizeError

    task = Task(7, 1, 70, 32)
    m = build_model(case_layout, task)
    for cap in range(m.num_states + 2):
        if cap >= m.num_states:
            assert build_model(case_layout, task, max_states=cap).cells == m.cells
            continue
        with pytest.raises(ModelSizeError, match="robot 7") as err:
            build_model(case_layout, task, max_states=cap)
        assert err.value.robot == 7 and err.value.states > cap == err.value.limit


def test_robots_built_alone_get_what_is_left_of_the_cap(case_layout):
    """A robot in its item cell is built alone, with the states the robots before it left
    (not the whole cap), and the error counts theirs too."""
    from fleet.errors import ModelSizeError

    first, second = Task(2, 1, 61, item=12, position=12), Task(1, 1, 70, item=12, position=12)
    sizes = [m.num_states for m in build_models(case_layout, [first, second])]
    cap = sizes[0] + sizes[1] // 2
    with pytest.raises(ModelSizeError) as err:
        build_models(case_layout, [first, second], max_states=cap)
    e = err.value
    with pytest.raises(ModelSizeError) as alone:
        build_model(case_layout, second, max_states=cap - sizes[0])
    assert e.robot == 1 and e.largest == alone.value.largest  # (stopped where what was left ran out)
    assert e.states == sizes[0] + e.largest and cap < e.states


def test_the_cap_error_can_be_made_again_from_its_args():
    """simpy re-raises a process's error as ``type(e)(*e.args)``, worker processes pickle it:
    the same message and fields either way."""
    import pickle

    from fleet.errors import ModelSizeError

    e = ModelSizeError.of(10, 5, 3, 7)
    for again in (type(e)(*e.args), pickle.loads(pickle.dumps(e))):
        assert str(again) == str(e) and "\n" not in str(e)
        assert (again.states, again.limit, again.robot, again.largest) == (10, 5, 3, 7)


def test_build_models_shares_the_distances_it_is_given(case_layout):
    from fleet.errors import LayoutError
    from fleet.models.paths import GridPaths

    paths = GridPaths(case_layout, {54})
    tasks = [Task(1, 1, 61, 32), Task(2, 2, 62, 33)]
    assert [m.cells for m in build_models(case_layout, tasks, blocked={54}, paths=paths)] == [
        m.cells for m in build_models(case_layout, tasks, blocked={54})]
    assert 61 in paths._rows  # the goal's row is now cached for later searches
    with pytest.raises(LayoutError, match="another layout or blocked cells"):
        build_models(case_layout, tasks, paths=paths)


@settings(max_examples=60, deadline=None)
@given(_fleet_tasks())
def test_grid_graph_is_the_oracle_graph(inst):
    """fleet.grid_graph (for users' own analyses) has the nodes and edges of the tests'
    independent grid graph, with each cell's row and column."""
    from fleet import grid_graph

    lay, _, blocked = inst
    g, oracle = grid_graph(lay, blocked), _grid_graph(lay, blocked)
    assert set(g.nodes) == set(oracle.nodes)
    assert {frozenset(e) for e in g.edges} == {frozenset(e) for e in oracle.edges}
    assert all(lay.rc(c) == (d["row"], d["col"]) for c, d in g.nodes(data=True))
