"""A failed robot's cell as an obstacle until its rescuer docks: the verifier's check 6, the
space-time planner's hold, and the controller using both (robots wait for the rescue instead of
getting new automata)."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.config.scenario import scenario_from_dict
from fleet.errors import FleetError
from fleet.models.automaton import TO_GOAL, build_model
from fleet.models.batch import build_models
from fleet.models.layout import parse_ascii
from fleet.operations.control import FleetState
from fleet.operations.run import run_scenario
from fleet.supervision.rescue import rescue_ends, rescue_plan
from fleet.supervision.spacetime import StuckError, prioritized_plan
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.timed import timed_events
from fleet.supervision.verify import verify_supervisor
from fleet.supervision.weave import weave
from fleet.types import Task
from tests.strategies import instances

# 3 x 3, all aisle: a robot has failed in the centre cell 5.
LAYOUT = parse_ascii(["..."] * 3)
FAILED = 5
X, R = 1, 2  # X on the grid above the failed robot; R its rescuer, from the waiting area


def _models():
    x = build_model(LAYOUT, Task(X, 2, 8, position=2))  # 2 -> 5 -> 8: only through the centre
    r = build_model(LAYOUT, Task(R, 1, 7, item=FAILED, rescue=True))
    return [x, r]


def _events(m, cells):
    """The events of model ``m`` along grid ``cells`` (from its initial state, then leaving)."""
    out, s = [], m.initial
    for c in [*cells, m.delivery]:
        e, s = next((e, b) for e, b in m.succ[s] if m.cells[b] == c)
        out.append(e)
    return out


def _linear(models, plan):
    return Supervisor.from_plan(models, [m.initial for m in models], plan, [1] * len(plan))


def _renumbered(sup):
    """The same supervisor with states 1 and 2 swapped: not linear, checked by the general
    breadth-first replay."""
    swap = {1: 2, 2: 1}
    edges = [(swap.get(s, s), e, swap.get(t, t)) for s, e, t in sup.edges]
    marked = swap.get(sup.marked, sup.marked)
    return Supervisor(sup.models, sup.initial, edges, sup.num_states, marked, sup.plan, sup.rounds)


@pytest.mark.parametrize("shape", [_linear, lambda ms, p: _renumbered(_linear(ms, p))])
def test_verifier_rejects_entering_before_the_rescuer_docks(shape):
    x, r = _models()
    rescue = _events(r, [1, 4, FAILED, 4, 7])
    x_go = _events(x, [5, 8])
    early = shape([x, r], x_go + rescue)  # x through 5 while the failed robot is there
    late = shape([x, r], rescue + x_go)  # x through 5 after the rescuer has carried it off
    waiting = {FAILED: R}
    bad = verify_supervisor(early, layout=LAYOUT, until_docked=waiting)
    assert not bad.ok and "before its rescuer has docked" in bad.problems[0]
    assert verify_supervisor(late, layout=LAYOUT, until_docked=waiting).ok
    # Without the rule the early plan passes (a plain grid); as a permanent obstacle both fail.
    assert verify_supervisor(early, layout=LAYOUT).ok
    assert not verify_supervisor(late, layout=LAYOUT, blocked={FAILED}).ok
    # A rescuer missing from the supervisor never docks: the cell stays an obstacle.
    alone = shape([x], x_go)
    assert not verify_supervisor(alone, layout=LAYOUT, until_docked=waiting).ok


def test_planner_holds_the_cell_until_the_rescuer_docks():
    x, r = _models()
    models = [x, r]
    plan, rounds = prioritized_plan(models, rescues={1: FAILED})
    sup = Supervisor.from_plan(models, [m.initial for m in models], plan, rounds)
    rep = verify_supervisor(sup, layout=LAYOUT, until_docked={FAILED: R})
    assert rep.ok, rep.problems
    # X, whose only way is through the failed robot's cell, waits for the rescue.
    into = [k for k, e in enumerate(plan) if e // 10 == X and _dst(x, plan, k) == FAILED]
    dock = [k for k, e in enumerate(plan) if e // 10 == R and _dst(r, plan, k) == FAILED]
    assert into and dock and dock[0] < into[0], plan


def _dst(m, plan, k):
    """Cell robot ``m`` reaches by its event ``plan[k]`` (replaying its earlier events)."""
    s = m.initial
    for e in plan[: k + 1]:
        if e // 10 == m.robot:
            s = next(b for ee, b in m.succ[s] if ee == e)
    return m.cells[s]


def test_without_the_hold_the_planner_drives_through_the_failed_robot():
    """The hold is what keeps X out: planned without it, X crosses the cell at once (so the test
    above can fail)."""
    x, r = _models()
    plan, rounds = prioritized_plan([x, r])
    sup = Supervisor.from_plan([x, r], [x.initial, r.initial], plan, rounds)
    assert not verify_supervisor(sup, layout=LAYOUT, until_docked={FAILED: R}).ok


def test_robot_failure_scenario_still_clean_under_both_policies():
    sc = load_scenario(SCENARIO_DIR / "robot_failure.yaml")
    for policy in ("rounds", "dependency"):
        s = run_scenario(sc, policy=policy).summary()
        assert (s["collisions"], s["deadlocks"], s["deliveries"]) == (0, 0, 10)


# A one-cell-wide corridor (column 2) between the top row, where robots enter and leave, and the
# bottom row. Robot 1 fails at once in the corridor; robot 2, below it, can only leave through
# its cell. The rescuer comes from the top, so robot 2 need not move out of its way.
CORRIDOR = {
    "name": "corridor-failure",
    "layout": {"map": "...\n@.@\n@.@\n@.@\n...", "start_cells": [1, 2, 3],
               "goal_cells": [1, 2, 3]},
    "dynamics": {"gain": [1.0, 1.0], "stop_distance": 0.1},
    "batches": [{"at": 0.0, "tasks": [
        {"robot": 1, "start": 2, "goal": 2, "position": 8},
        {"robot": 2, "start": 2, "goal": 2, "position": 14},
    ]}],
    "events": [{"at": 0.0, "failure": 1}],
}


def _corridor(ahead: bool) -> dict:
    """The corridor; with ``ahead``, robot 3 stands in the rescuer's way (above the failed
    robot, leaving upwards), so the rescuer cannot go first and is planned around it."""
    sc = {**CORRIDOR, "batches": [{"at": 0.0, "tasks": list(CORRIDOR["batches"][0]["tasks"])}]}
    if ahead:
        sc["batches"][0]["tasks"].append({"robot": 3, "start": 2, "goal": 2, "position": 5})
    return sc


@pytest.mark.parametrize("policy", ["rounds", "dependency"])
@pytest.mark.parametrize("ahead", [False, True])
def test_robot_behind_a_failed_one_waits_for_the_rescue(policy, ahead):
    sc = scenario_from_dict(_corridor(ahead))
    res = run_scenario(sc, policy=policy)
    (fail,) = res.failures
    assert fail["cell"] == 8
    s = res.summary()
    assert (s["collisions"], s["deadlocks"], s["deliveries"]) == (0, 0, 3 if ahead else 2), s
    # Robot 2 kept its only route and passed the failed robot's cell once it was carried off.
    through = [mv for mv in res.moves if mv.robot == 2 and mv.dst == 8]
    assert through and through[0].start >= res.removed[1]
    (rec,) = [r for r in res.recomputations if r.cause.startswith("robot 1 failed")]
    assert "rescuer woven into the plan" in rec.outcome, rec.outcome
    assert "detour" not in rec.outcome


def test_without_waiting_for_the_rescue_the_corridor_is_cut(monkeypatch):
    """With the failed robot's cell an obstacle for good, robot 2 has no way out: its order is
    reported impossible (what the waiting above avoids)."""
    monkeypatch.setattr(FleetState, "awaiting_rescue", lambda self: {})
    res = run_scenario(scenario_from_dict(CORRIDOR), policy="rounds")
    assert res.orders[2].status == "impossible"


def _cut_plan(lay, tasks, data):
    """A space-time plan of ``tasks`` cut at a drawn round: ``(models, states there, plan, rounds,
    round cut, events before it)``; the example is rejected if there is no plan."""
    try:
        models = build_models(lay, tasks)
        plan, rounds = prioritized_plan(models)
    except (FleetError, StuckError):
        assume(False)
        raise  # pragma: no cover - assume(False) does not return
    cut = data.draw(st.integers(0, len(rounds) - 1))
    k = sum(rounds[:cut])
    state = [m.initial for m in models]
    index = {m.robot: i for i, m in enumerate(models)}
    for e in plan[:k]:
        i = index[e // 10]
        state[i] = next(b for ee, b in models[i].succ[state[i]] if ee == e)
    return models, state, plan, rounds, cut, k


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(instances(anywhere=True, on_grid_weight=3, robots=(2, 4)), st.data())
def test_rescue_plans_pass_the_verifier(inst, data):
    """Property, checked by the independent verifier: cut a plan at a round, fail a robot on the
    grid there and rescue it; the rescuer-first plan (when it exists) and the space-time plan
    with the failed robot's hold are both safe and complete."""
    lay, tasks = inst
    models, state, plan, rounds, cut, k = _cut_plan(lay, tasks, data)
    delivery = lay.delivery
    on = [i for i, m in enumerate(models) if 0 < m.cells[state[i]] < delivery]
    assume(on)
    f = data.draw(st.sampled_from(on))
    cell = models[f].cells[state[f]]
    occupied = {models[i].cells[state[i]] for i in on}
    start, goal = rescue_ends(lay, cell, set(), occupied)
    try:
        rm = build_model(lay, Task(9, start, goal, item=cell, rescue=True), blocked={cell})
    except FleetError:
        assume(False)
        return
    prev = Supervisor.from_plan(models, state, plan[k:], rounds[cut:])
    ms = [m for i, m in enumerate(models) if i != f] + [rm]
    init = [q for i, q in enumerate(state) if i != f] + [rm.initial]
    waiting = {cell: 9}
    first = rescue_plan(prev, ms, init, len(ms) - 1, set())
    event("rescuer woven in" if first is not None else "no way for the rescuer")
    if first is not None:
        rep = verify_supervisor(Supervisor.from_plan(ms, init, *first), layout=lay,
                                until_docked=waiting)
        assert rep.ok, rep.problems
    try:
        plan2, rounds2 = prioritized_plan(ms, init, rescues={len(ms) - 1: cell})
    except StuckError:
        event("space-time plan with the hold: stuck")
        return
    event("space-time plan with the hold")
    rep = verify_supervisor(Supervisor.from_plan(ms, init, plan2, rounds2), layout=lay,
                            until_docked=waiting)
    assert rep.ok, rep.problems


def test_rescue_plan_waits_for_the_rescue_and_needs_a_way():
    """X, planned through the failed robot's cell, waits where it stands while the rescuer
    docks; with the rescuer's ways cut there is no such plan."""
    x, r = _models()
    prev = Supervisor.from_plan([x], [x.initial], _events(x, [5, 8]), [1, 1, 1])
    got = rescue_plan(prev, [x, r], [x.initial, r.initial], 1, set())
    assert got is not None
    sup = Supervisor.from_plan([x, r], [x.initial, r.initial], *got)
    assert verify_supervisor(sup, layout=LAYOUT, until_docked={FAILED: R}).ok
    into = [k for k, e in enumerate(got[0]) if e // 10 == X and _dst(x, got[0], k) == FAILED]
    dock = [k for k, e in enumerate(got[0]) if e // 10 == R and _dst(r, got[0], k) == FAILED]
    assert dock[0] < into[0]
    assert rescue_plan(prev, [x, r], [x.initial, r.initial], 1, {4, 6}) is None


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(instances(anywhere=True, on_grid_weight=3, robots=(2, 5)), st.data())
def test_robots_given_new_routes_woven_into_a_plan_pass_the_verifier(inst, data):
    """Property, checked by the independent verifier: cut a plan at a round, put a box on a free
    cell, rebuild the automata of the robots whose moves cross it and weave them back in one by
    one (the others keep their moves); the plan is safe and complete."""
    lay, tasks = inst
    models, state, plan, rounds, cut, k = _cut_plan(lay, tasks, data)
    index = {m.robot: i for i, m in enumerate(models)}
    prev = Supervisor.from_plan(models, state, plan[k:], rounds[cut:])
    here = {models[i].cells[state[i]] for i in range(len(models))}
    timed = timed_events(prev.models, prev.initial, prev.rounds, prev.plan)
    ahead = sorted({models[index[r]].cells[b] for r, tm in timed.items() for _, _, b in tm}
                   - here - {0, lay.delivery})
    assume(ahead)
    box = data.draw(st.sampled_from(ahead))  # on some robot's way
    ms, init, todo = list(models), list(state), []
    for i, m in enumerate(models):
        if any(m.cells[b] == box for _, _, b in timed.get(m.robot, [])):
            t = tasks[i]
            cell = m.cells[state[i]]
            on = 0 < cell < lay.delivery
            # (position only while on the grid, carrying once past the item)
            task = Task(t.robot, t.start, t.goal, item=t.item,
                        position=cell if on else None,
                        carrying=on and t.item is not None and m.phases[state[i]] >= TO_GOAL)
            try:
                ms[i] = build_model(lay, task, blocked={box})
            except FleetError:
                assume(False)
                return
            assume(box not in ms[i].cell_set())  # (a box on its goal: not this test's concern)
            init[i] = ms[i].initial
            todo.append(i)
    assume(todo)
    todo.sort(key=lambda i: (not 0 < ms[i].cells[init[i]] < lay.delivery, i))
    cur = prev
    for n, i in enumerate(todo):
        c = ms[i].cells[init[i]]
        got = weave(cur, ms, init, i, {c} if 0 < c < lay.delivery else set(),
                    frozen=todo[n + 1:])
        if got is None:
            event("a robot found no way")
            return
        cur = Supervisor.from_plan(ms, init, *got)
    event(f"{len(todo)} robot(s) woven in")
    rep = verify_supervisor(cur, layout=lay, blocked={box})
    assert rep.ok, rep.problems


def test_a_rescuer_that_may_pass_the_cell_again_counts_as_docked_once_it_has():
    """A detour automaton of a rescuer can pass the failed robot's cell again after docking;
    the verifier's check 6 must count it as docked from its first visit (it once rejected safe
    plans of robots following such a rescuer into the cell)."""
    from fleet.models.detour import build_detour_model
    from fleet.supervision.verify import _docks

    lay = parse_ascii(["...."] * 4, default_ends=False)
    r = build_detour_model(lay, Task(9, 1, 16, item=6, rescue=True), blocked={6}, slack=4)
    (index, before), = _docks([r], {6: 9}).values()
    after = [s for s in range(r.num_states) if r.phases[s] >= TO_GOAL]  # on the goal leg: docked
    again = [s for s in after if r.cells[s] != 6
             and any(r.cells[t] == 6 for _, t in r.succ[s])]
    assert again, "the detour automaton never comes back to the cell: the test shows nothing"
    assert index == 0 and not before & set(after)
