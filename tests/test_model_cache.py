"""The controller keeps a robot's automaton across a cleared box only when a rebuild would not
change it (``fleet.supervision.replan.clears_off_paths``), checked against rebuilding by brute force."""

from __future__ import annotations

from hypothesis import assume, given, settings
from hypothesis import strategies as st
from strategies import instances

from fleet.errors import UnreachableError
from fleet.models.automaton import AT_ITEM, TO_GOAL, GridPaths, build_model
from fleet.models.detour import build_detour_model
from fleet.supervision.replan import clears_off_paths
from fleet.types import Task


def _paths(m, q):
    """Every event string from local state ``q`` to delivery, with the cells it visits."""
    out = []

    def walk(s, events, cells):
        if s == m.marked:
            out.append((tuple(events), frozenset(cells)))
            return
        for e, t in m.succ[s]:
            walk(t, events + [e], cells + [m.cells[t]])

    walk(q, [], [m.cells[q]])
    return out


def _build(lay, task, blocked, slack):
    if slack:
        return build_detour_model(lay, task, blocked=blocked, slack=slack)
    return build_model(lay, task, blocked=blocked)


@settings(deadline=None)
@given(instances(robots=(1, 1), rows=(3, 6), cols=(3, 6), access=("above-below", "adjacent")),
       st.data())
def test_a_kept_model_is_the_one_a_rebuild_gives(inst, data):
    lay, [task] = inst
    ends = {task.start, task.goal, task.position, task.item}
    free = [c for c in lay.aisle_cells() if c not in ends]
    assume(free)
    x = data.draw(st.sampled_from(free), label="box cell, then cleared")
    slack = data.draw(st.sampled_from([0, 0, 2, 4]), label="slack")
    try:
        old = _build(lay, task, frozenset({x}), slack)
    except UnreachableError:
        assume(False)
    q = old.initial
    for _ in range(data.draw(st.integers(0, 8), label="moves taken")):
        nxt = [t for _, t in old.succ[q] if t != old.marked]
        if not nxt:
            break
        q = data.draw(st.sampled_from(nxt))
    c, phase = old.cells[q], old.phases[q]
    assume(0 < c < lay.delivery or c == 0)
    now = Task(task.robot, task.start, task.goal, item=task.item,
               position=c if c else None, carrying=bool(c) and phase >= TO_GOAL)
    if c and phase < AT_ITEM and task.item is not None and c == task.item:
        assume(False)  # reaching an aisle item cell counts as picked: not a state to resume in
    paths = GridPaths(lay, frozenset())
    kept = clears_off_paths(old, q, frozenset({x}), slack, paths)
    try:
        new = _build(lay, now, frozenset(), slack)
    except UnreachableError:  # a detour model that may not reverse can lose its way back
        assume(False)
    allowed = old.remaining[q] + slack
    through_x = [ev for ev, cells in _paths(new, new.initial) if x in cells and len(ev) <= allowed]
    if kept:
        # No path through the cleared cell fits the allowance.
        assert through_x == []
        if slack == 0:
            # Shortest paths: the rebuilt model is the kept one, path for path. (A detour model
            # rebuilt from the cell forgets the robot's heading and may reverse: it differs for
            # that reason alone, clear or no clear.)
            assert new.remaining[new.initial] == old.remaining[q]
            assert {ev for ev, _ in _paths(new, new.initial)} == {ev for ev, _ in _paths(old, q)}
    elif slack == 0 and c and (phase >= TO_GOAL or task.item is None):
        # The bound is tight up to the item's detour: a path through x of at most the model's
        # length exists whenever the test rebuilds a robot with no item left to pick.
        assert through_x


def test_a_robot_on_a_chain_keeps_it_unless_a_cleared_cell_is_on_a_shortest_path():
    """A robot that backed off drives a chain longer than its shortest paths; a cleared cell
    matters to it only if it lies on a path as short as its shortest route (else it keeps the
    chain, still valid: rebuilding every such robot at a clear cost 20 s at 1,000 robots)."""
    from fleet.models.layout import Layout, parse_ascii
    from fleet.supervision.pibt import chain_model

    g = parse_ascii([".......", ".#####.", "......."])  # a loop: 1-7 on top, 15-21 below
    lay = Layout(g.rows, g.cols, g.kinds, None, None, access="adjacent")
    base = build_model(lay, Task(1, 1, 6, position=2), blocked={19})
    rest = build_model(lay, Task(1, 1, 6, position=16), blocked={19})
    # From 2 it backed off west and down to 16 (events 10 * robot + W, S, S, E).
    m = chain_model(base, [(17, 1, TO_GOAL), (15, 8, TO_GOAL), (15, 15, TO_GOAL),
                           (13, 16, TO_GOAL)], (2, TO_GOAL), rest)
    assert m.remaining[m.initial] == 4 + rest.remaining[rest.initial] == 13
    # 19 cleared: a path through it (13 events) fits the chain's length but not the shortest
    # route from 2 (5 events): the chain stays.
    assert clears_off_paths(m, m.initial, frozenset({19}), 0, GridPaths(lay))
    # Had the straight way east been blocked at 4, clearing it opens a shortest path: rebuilt.
    assert not clears_off_paths(m, m.initial, frozenset({4}), 0, GridPaths(lay))


def test_automata_built_together_are_those_built_one_by_one():
    """A recomputation builds its robots' new automata in one ``build_models``
    (``remodel.build_together``): the same automata ``build_model`` gives each robot on its
    own, state for state; robots with a detour allowance, a rescue, or a valid automaton are
    left to ``model_for``, and a task that does not fit leaves everything to it."""
    from fleet.config.io import load_scenario
    from fleet.operations.control import FleetState
    from fleet.operations.control.remodel import TOGETHER, PathCache, build_together, model_for
    from tests.conftest import ROOT

    sc = load_scenario(ROOT / "scenarios" / "warehouse_shelves.yaml")
    lay = sc.layout
    state = FleetState(lay, lambda: 1.0)
    items = sorted(lay.shelf_cells())[::37][:TOGETHER + 3]
    starts, goals = lay.allowed_starts(), lay.allowed_goals()
    for r, item in enumerate(items, start=1):
        state.add_robot(Task(r, starts[r % len(starts)], goals[-r % len(goals)], item=item), 0.0)
    paths = PathCache(lay)(frozenset())
    state.slack[2] = 3  # (a detour allowance: model_for builds a detour automaton)
    model_for(state, 3, paths)  # (valid now: kept)
    got, _ = build_together(state, state.active(), paths)
    assert sorted(got) == [1, *range(4, TOGETHER + 4)]
    for r, m in got.items():
        one = build_model(lay, state.current_task(r), paths=paths)
        assert (m.cells, m.phases, m.succ, m.remaining, m.initial, m.marked) == (
            one.cells, one.phases, one.succ, one.remaining, one.initial, one.marked)
    few = [1, 3, *range(4, TOGETHER + 2)]  # (one fewer to build than TOGETHER)
    assert build_together(state, few, paths)[0] == {}
    walled = PathCache(lay)(frozenset({lay.below(items[0]), lay.above(items[0])}
                                      if lay.access == "above-below" else
                                      set(lay.access_cells(items[0]))))
    assert len(build_together(state, state.active(), paths)[0]) == TOGETHER + 1
    assert build_together(state, state.active(), walled)[0] == {}
