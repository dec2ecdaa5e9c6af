"""Continuation automata (fleet.supervision.reroute): a robot carries on along its old route, then takes the
shortest paths from there. Oracles: brute-force path enumeration over the automaton, grid
distances, and the independent verifier on a plan that follows the automaton."""

from __future__ import annotations

from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fleet.errors import UnreachableError
from fleet.models.automaton import GridPaths, build_model
from fleet.models.layout import Layout, parse_ascii
from fleet.supervision.reroute import continuation_model, turn_points
from fleet.supervision.supervisor import SearchStats, Supervisor
from fleet.supervision.verify import verify_supervisor
from fleet.types import Task

_G = parse_ascii([
    "......",
    ".##.#.",
    "......",
    ".#.##.",
    "......",
])
# MAPF-like: every aisle cell may be a start or a goal.
GRID = Layout(_G.rows, _G.cols, _G.kinds, frozenset(_G.aisle_cells()),
              frozenset(_G.aisle_cells()))


def _walk(m):
    """Every event string from the initial state to delivery, with the cells visited."""
    out = []

    def rec(s, ev, cells):
        if s == m.marked:
            out.append((ev, cells))
            return
        for e, t in m.succ[s]:
            rec(t, ev + (e,), cells + (m.cells[t],))

    rec(m.initial, (), (m.cells[m.initial],))
    return out


@settings(deadline=None)
@given(st.data())
def test_a_continuation_follows_the_route_then_takes_only_shortest_paths(data):
    aisles = GRID.aisle_cells()
    here, other, goal = (data.draw(st.sampled_from(aisles)) for _ in range(3))
    assume(len({here, other, goal}) == 3)
    # The old route: a shortest path from here towards another goal (the robot was heading
    # elsewhere, or round an obstacle that is gone).
    old = build_model(GRID, Task(1, 1, other, position=here, carrying=True))
    route, events, s = [here], [], old.initial
    while old.cells[s] != other:
        e, s = data.draw(st.sampled_from(old.succ[s]))
        route.append(old.cells[s])
        events.append(e)
    k = data.draw(st.integers(1, len(route) - 1))
    task = Task(1, 1, goal, position=here, carrying=True)
    m = continuation_model(GRID, task, route, events, k, blocked=frozenset())
    dist = GridPaths(GRID).dist(route[k])
    paths = _walk(m)
    assert paths
    for ev, cells in paths:
        assert list(ev[:k]) == events[:k]
        assert list(cells[: k + 1]) == route[: k + 1]
        # from route[k]: one move per grid step, then the delivery event
        assert len(ev) - k == int(dist[goal]) + 1
        assert cells[-2] == goal
    # every state has at most one transition per event (deterministic)
    for out in m.succ:
        assert len({e for e, _ in out}) == len(out)
    assert m.remaining[m.initial] == k + int(dist[goal]) + 1
    # a plan along it passes the independent verifier
    ev, _ = paths[0]
    sup = Supervisor.from_plan([m], [m.initial], list(ev), [1] * len(ev), SearchStats())
    assert verify_supervisor(sup, layout=GRID).ok


def test_turn_points_stop_before_the_obstacle():
    # 13 -> 14 -> 15 (east), 15 -> 21 (south, a turn after move 2), 21 -> 27 (south)
    assert turn_points([13, 14, 15, 21, 27], {27}, GRID.delivery) == [2]
    assert turn_points([13, 14, 15], {14}, GRID.delivery) == []   # blocked at once: no move
    assert turn_points([13, 14, 15, 16], set(), GRID.delivery) == [3]  # straight: the last move


def test_an_unreachable_goal_is_an_unreachable_error():
    g = parse_ascii(["...", "###", "..."])
    lay = Layout(g.rows, g.cols, g.kinds, frozenset(g.aisle_cells()), frozenset(g.aisle_cells()))
    try:
        continuation_model(lay, Task(1, 1, 8, position=1, carrying=True), [1, 2], [13], 1,
                           blocked=frozenset())
    except UnreachableError:
        pass
    else:
        raise AssertionError("expected UnreachableError")
