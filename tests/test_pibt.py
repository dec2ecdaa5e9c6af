"""PIBT over the robots' automata (fleet.supervision.pibt): plans checked by the verifier."""

from __future__ import annotations

from dataclasses import replace

from hypothesis import HealthCheck, event, given, settings

from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.errors import FleetError
from fleet.models.automaton import GridPaths, build_model
from fleet.models.batch import build_models
from fleet.models.layout import Layout, parse_ascii
from fleet.supervision.budget import Budget
from fleet.supervision.isupcon import isupcon
from fleet.supervision.pibt import chain_model, descent_model, pibt_plan
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.verify import verify_supervisor
from fleet.supervision.yielding import grid_sidings
from fleet.types import Task
from tests.conftest import MOVINGAI
from tests.strategies import head_on, instances


def _open(rows: list[str]) -> Layout:
    g = parse_ascii(rows)
    return Layout(g.rows, g.cols, g.kinds, None, None, access="adjacent")


def _sidings(lay, blocked=()):
    return grid_sidings(lay, GridPaths(lay, blocked))


def _states(m, q, plan):
    out = [q]
    for e in plan:
        if e // 10 == m.robot:
            out.append(dict(m.succ[out[-1]])[e])
    return out


def _check_pibt(lay, models, states):
    """PIBT's plan, if any, passes the verifier, delivers every robot along its automaton, and
    robots that backed off (new automata) keep their task."""
    got = pibt_plan(models, sidings=_sidings(lay), budget=Budget(states))
    if got is None:
        event("no plan (no verdict)")
        return
    plan, rounds, ms, qs = got
    event("robots backed off" if any(a is not b for a, b in zip(ms, models, strict=True))
          else "no back-off")
    rep = verify_supervisor(Supervisor.from_plan(ms, qs, plan, rounds), layout=lay)
    assert rep.ok, rep.problems
    assert sum(rounds) == len(plan)
    for m, m0, q in zip(ms, models, qs, strict=True):
        assert m.task == m0.task
        assert _states(m, q, plan)[-1] == m.marked


def _paths(m, q):
    """Every path of cells from state ``q`` to the marked state."""
    if q == m.marked:
        return {(m.cells[q],)}
    return {(m.cells[q],) + p for _, t in m.succ[q] for p in _paths(m, t)}


def test_descent_model_has_the_paths_of_build_model():
    """The automaton of a robot that backed off, read off its goal's distances, is the one the
    model builder makes from that cell (the builder is the oracle)."""
    lay = _open(["......", ".#..#.", "......", ".#.#.."])
    paths = GridPaths(lay)
    task = Task(1, 1, 24, position=3)
    for cell in (3, 7, 15, 21):
        built = build_model(lay, replace(task, position=cell), paths=paths)
        row = list(paths.dist(24))
        got = descent_model(built, cell, row, lay.neighbour_table.T.tolist())
        assert _paths(got, got.initial) == _paths(built, built.initial)
        assert got.remaining[got.initial] == built.remaining[built.initial]


def test_chain_model_is_the_chain_then_its_model():
    lay = _open([".....", ".###.", "....."])
    paths = GridPaths(lay)
    m = build_model(lay, Task(2, 5, 2, position=4), paths=paths)
    rest = build_model(lay, Task(2, 5, 2, position=5), paths=paths)
    cm = chain_model(m, [(23, 5, rest.phases[rest.initial])], (4, m.phases[m.initial]), rest)
    assert cm.cells[0] == 4 and cm.succ[0] == ((23, 1 + rest.initial),)
    assert _paths(cm, 0) == {(4,) + p for p in _paths(rest, rest.initial)}
    assert cm.remaining[0] == rest.remaining[rest.initial] + 1


def test_head_on_in_a_loop_is_solved_and_verified():
    lay = _open([".....", ".###.", "....."])
    models = build_models(lay, [Task(1, 1, 4, position=2), Task(2, 5, 2, position=4)])
    plan, rounds, ms, qs = pibt_plan(models, sidings=_sidings(lay))
    sup = Supervisor.from_plan(ms, qs, plan, rounds)
    assert verify_supervisor(sup, layout=lay).ok
    assert ms[0] is models[0]  # robot 1 never left its automaton
    assert ms[1] is not models[1] and ms[1].cells[:2] == [4, 5]  # robot 2 backed off


def test_gives_up_without_a_way_round_and_within_its_budget():
    lay = _open([".....", "##.##"])
    models = build_models(lay, [Task(1, 1, 5, position=2), Task(2, 5, 1, position=4)])
    assert pibt_plan(models, sidings=_sidings(lay)) is None
    lay = _open([".....", ".###.", "....."])
    models = build_models(lay, [Task(1, 1, 4, position=2), Task(2, 5, 2, position=4)])
    assert pibt_plan(models, sidings=_sidings(lay), budget=Budget(1)) is None
    assert pibt_plan(models, sidings=_sidings(lay), max_rounds=1) is None


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(head_on(robots=(2, 3)))
def test_pibt_plans_pass_the_verifier(inst):
    """Robots facing each other in a lane (the clearance search proves that their shortest
    paths cannot get them past): every PIBT plan is complete and collision-free by the
    independent verifier, a robot's events are a path of its automaton, and only robots that
    backed off have new automata, which keep their task."""
    lay, tasks = inst
    _check_pibt(lay, build_models(lay, tasks), 100_000)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(instances(anywhere=True, on_grid_weight=3, robots=(2, 5),
                 access=("above-below", "adjacent")))
def test_pibt_with_items_shelves_and_waiting_robots(inst):
    """Small warehouses with items (in shelves or in aisles), robots on the grid and in the
    waiting area, robots backing off before or after their pick: every PIBT plan passes the
    verifier and delivers every robot."""
    lay, tasks = inst
    try:
        models = build_models(lay, tasks)
    except FleetError:
        return
    _check_pibt(lay, models, 50_000)


def test_mapf_instance_proven_infeasible_for_shortest_paths_is_solved():
    """200 robots on their start cells of the MovingAI warehouse (random-1): the clearance
    search proves that shortest-path automata that never back off admit no supervisor; with
    robots backing off, isupcon returns a verified plan delivering all of them."""
    lay = read_map(MOVINGAI / "warehouse-10-20-10-2-1.map")
    ents = read_scen(MOVINGAI / "warehouse-10-20-10-2-1-random-1.scen")
    models = build_models(lay, scen_tasks(lay, ents, 200, on_grid=True))
    sup = isupcon(models, sidings=grid_sidings(lay))
    assert sup.stats.method == "pibt"
    rep = verify_supervisor(sup, layout=lay)
    assert rep.ok, rep.problems
    assert len(sup.models) == 200


def test_a_plan_leaves_no_reference_cycles_behind():
    """A round's recursive ``decide`` is released when the round ends: the plan's fleet state
    is freed by reference counting, not left for the garbage collector (which, at 1,000
    robots, walked a million tuples of it at every collection)."""
    import gc

    lay = _open([".....", ".###.", "....."])
    models = build_models(lay, [Task(1, 1, 4, position=2), Task(2, 5, 2, position=4)])
    gc.collect()
    gc.disable()
    try:
        assert pibt_plan(models, sidings=_sidings(lay)) is not None
        assert gc.collect() == 0
    finally:
        gc.enable()
