"""Robots backing off so that others can pass (fleet.supervision.yielding): the pieces, the
planner with them, checked by the independent verifier, and the controller using it."""

from __future__ import annotations

from dataclasses import replace

import pytest
from hypothesis import HealthCheck, event, given, settings

from fleet.errors import BudgetExceededError, FleetError, NoSupervisorError
from fleet.models.automaton import GridPaths, build_model
from fleet.models.batch import build_models
from fleet.models.layout import parse_ascii
from fleet.supervision.budget import Budget
from fleet.supervision.isupcon import isupcon
from fleet.supervision.reservations import Reservations
from fleet.supervision.spacetime import StuckError, prioritized_plan, yielding_plan
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.verify import verify_supervisor
from fleet.supervision.yielding import (
    grid_sidings,
    reach_and_hold,
    siding_chains,
    yield_model,
)
from fleet.types import Task
from tests.strategies import head_on, instances

# A corridor 1..6 with side pockets 8 and 11 below cells 2 and 5.
CORRIDOR = parse_ascii(["......", "#.##.#"], start_cells=[2, 5], goal_cells=[2, 5])
HEAD_ON = [Task(1, 2, 5, position=2), Task(2, 5, 2, position=5)]


def _sidings(lay, blocked=()):
    return grid_sidings(lay, GridPaths(lay, blocked))


def _reverses(m, states):
    """Whether the cells of ``states`` go back to the cell they came from at some step."""
    cells = [m.cells[s] for s in states]
    moves = [c for k, c in enumerate(cells) if k == 0 or c != cells[k - 1]]
    return any(moves[k] == moves[k - 2] for k in range(2, len(moves)))


def _states(m, q, plan):
    out = [q]
    for e in plan:
        if e // 10 == m.robot:
            out.append(next(b for ee, b in m.succ[out[-1]] if ee == e))
    return out


def test_siding_chains_are_nearest_first_and_end_off_the_path():
    sd = _sidings(CORRIDOR)
    chains = list(siding_chains(sd, 5, walls={2}, avoid={2, 3, 4, 5}))
    assert chains[0] == [5, 6]  # east of 5, the nearest free cell off the path
    assert [5, 11] in chains
    assert all(c[-1] not in {2, 3, 4, 5} for c in chains)
    assert all(len(a) <= len(b) for a, b in zip(chains, chains[1:], strict=False))
    assert all(2 not in c for c in chains)  # never through a wall
    assert list(siding_chains(sd, 5, walls={4, 6, 11}, avoid=set())) == []  # boxed in


def test_yield_model_is_the_chain_then_the_model_from_the_siding():
    m = build_model(CORRIDOR, HEAD_ON[1])
    rest = build_model(CORRIDOR, replace(HEAD_ON[1], position=6))
    ym = yield_model(m, m.initial, [5, 6], rest, CORRIDOR.neighbour_table)
    assert ym.initial == 0 and ym.cells[0] == 5
    assert ym.succ[0] == ((23, 1 + rest.initial),)  # east: 10 * robot + 3
    path = [ym.initial]
    while path[-1] != ym.marked:
        path.append(ym.succ[path[-1]][0][1])
    assert [ym.cells[s] for s in path][:-1] == [5, 6, 5, 4, 3, 2]
    assert ym.remaining[0] == rest.remaining[rest.initial] + 1
    assert all(ym.remaining[a] == ym.remaining[b] + 1 for a, b in zip(path, path[1:], strict=False))


def test_reach_and_hold_waits_and_arrives_when_the_siding_stays_free():
    res = Reservations(CORRIDOR.delivery)
    res.reserve(7, [6, 6, 6, 6])  # someone holds the siding until round 3
    track = reach_and_hold([5, 6], res, 20)
    assert track == [5, 5, 5, 5, 6]  # moves in once it has left (following it out)
    res.reserve(8, [4, 5])  # and someone enters cell 5 in round 1: no way to wait there
    assert reach_and_hold([5, 6], res, 20) is None


def test_a_head_on_pair_proven_infeasible_with_shortest_paths_backs_off():
    models = build_models(CORRIDOR, HEAD_ON)
    with pytest.raises(StuckError):
        prioritized_plan(models)
    with pytest.raises(NoSupervisorError):  # the proof holds for these models
        isupcon(models)
    sup = isupcon(models, sidings=_sidings(CORRIDOR), pibt=False)
    assert sup.stats.method == "spacetime-yielding"
    assert verify_supervisor(sup, layout=CORRIDOR).ok
    backed = [m for m, m0 in zip(sup.models, models, strict=True) if m is not m0]
    assert len(backed) == 1
    m = backed[0]
    assert _reverses(m, _states(m, m.initial, sup.plan))
    # By default PIBT comes first (both robots stand on the grid): one robot pushed into a
    # side pocket, a verified plan too.
    sup = isupcon(models, sidings=_sidings(CORRIDOR))
    assert sup.stats.method == "pibt"
    assert verify_supervisor(sup, layout=CORRIDOR).ok
    assert sum(m is not m0 for m, m0 in zip(sup.models, models, strict=True)) >= 1


@settings(deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(head_on(robots=(2, 3)))
def test_plans_with_robots_backing_off_pass_the_verifier(inst):
    """Robots facing each other in a lane: every plan the yielding planner returns is complete
    and collision-free (the verifier), its automata are the robots' own or yield models, and a
    robot reverses only if it backed off."""
    lay, tasks = inst
    models = build_models(lay, tasks)
    try:
        plain = prioritized_plan(models)
    except StuckError:
        plain = None
    try:
        plan, rounds, ms, qs = yielding_plan(models, sidings=_sidings(lay),
                                             budget=Budget(200_000))
    except (StuckError, BudgetExceededError):
        event("no plan")
        assert plain is None  # backing off is only tried when the plain planner is stuck
        return
    if plain is not None:
        event("no back-off needed")
        assert (plan, rounds) == plain and all(a is b for a, b in zip(ms, models, strict=True))
        return
    event("robots backed off")
    sup = Supervisor.from_plan(ms, qs, plan, rounds)
    rep = verify_supervisor(sup, layout=lay)
    assert rep.ok, rep.problems
    for m, m0 in zip(ms, models, strict=True):
        if m is m0:
            assert not _reverses(m, _states(m, m.initial, plan))
        else:
            assert m.task == m0.task and m.initial == 0


def test_the_controller_lets_a_robot_back_off_in_a_head_on_meeting():
    """fleet run on the corridor: both robots delivered, one backs off, no collision."""
    from fleet.config.scenario import scenario_from_dict
    from fleet.operations.run import run_scenario

    sc = scenario_from_dict({
        "name": "head-on",
        "layout": {"map": "......\n#.##.#", "start_cells": [2, 5], "goal_cells": [2, 5]},
        "tasks": [{"robot": 1, "start": 2, "goal": 5, "position": 2},
                  {"robot": 2, "start": 5, "goal": 2, "position": 5}],
    })
    for policy in ("rounds", "dependency"):
        res = run_scenario(sc, policy=policy)
        s = res.summary()
        assert (s["collisions"], s["deadlocks"], s["deliveries"]) == (0, 0, 2)
        assert "1 robots back off" in res.recomputations[0].outcome


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(instances(anywhere=True, on_grid_weight=3, robots=(2, 5),
                 access=("above-below", "adjacent")))
def test_robots_on_their_way_to_an_item_back_off_too(inst):
    """Small warehouses with items: robots backing off before or after their pick still plan
    complete, verified supervisors (the chain keeps the robot's phase)."""
    lay, tasks = inst
    try:
        models = build_models(lay, tasks)
        sup = isupcon(models, sidings=_sidings(lay), max_states=50_000)
    except FleetError:
        event("no plan")
        return
    event("robots backed off" if sup.stats.method == "spacetime-yielding" else "not needed")
    rep = verify_supervisor(sup, layout=lay)
    assert rep.ok, rep.problems
