"""The controller's check before any plan is executed: an unsafe plan is never driven."""

from __future__ import annotations

import pytest

import fleet.operations.control.reconfigure as controller
from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.errors import VerificationError
from fleet.models.automaton import split_moves
from fleet.operations.run import run_scenario
from fleet.supervision.isupcon import isupcon
from fleet.supervision.supervisor import Supervisor

CASE = load_scenario(SCENARIO_DIR / "case_study.yaml")


def _truncating(models, **kw):
    """iSupCon with its plan cut short: the last state is not all-delivered (issue 14's symptom)."""
    sup = isupcon(models, **kw)
    plan = sup.plan[:-3]
    return Supervisor.from_plan(sup.models, sup.initial, plan, [1] * len(plan), sup.stats)


def _colliding(models, **kw):
    """iSupCon with two robots' first moves into the same start cell (a collision)."""
    sup = isupcon(models, **kw)
    first = {}
    for e in sup.plan:
        first.setdefault(e // 10, e)
    same = {}
    for m in sup.models:  # robots entering the grid at the same start cell
        same.setdefault(m.task.start, []).append(m.robot)
    a, b = next(rs for rs in same.values() if len(rs) > 1)[:2]
    plan = [first[a], first[b]] + [e for e in sup.plan if e not in (first[a], first[b])]
    return Supervisor.from_plan(sup.models, sup.initial, plan, [1] * len(plan), sup.stats)


@pytest.mark.parametrize("bad", [_truncating, _colliding])
def test_unsafe_plan_is_not_executed_and_robots_hold(monkeypatch, bad):
    monkeypatch.delenv("FLEET_STRICT", raising=False)
    monkeypatch.setattr(controller, "isupcon", bad)
    res = run_scenario(CASE)
    assert res.rejected_plans, "the unsafe plan was not caught"
    assert not res.moves, "robots moved on a rejected plan"
    assert res.deadlocks > 0  # the held robots never finish: the run is reported as failed
    assert res.summary()["rejected_plans"] == len(res.rejected_plans)
    problem = str(res.rejected_plans[0]["problem"])
    assert ("all-delivered" in problem) if bad is _truncating else ("collision" in problem)


def test_unsafe_plan_fails_loudly_in_strict_mode(monkeypatch):
    monkeypatch.setenv("FLEET_STRICT", "1")
    monkeypatch.setattr(controller, "isupcon", _truncating)
    with pytest.raises(VerificationError, match="pre-execution check"):
        run_scenario(CASE)


def test_safe_plans_pass_the_check():
    res = run_scenario(CASE)
    assert res.rejected_plans == [] and res.deadlocks == 0 and res.deliveries == 30


def _tampered(model, state, new_event=None, new_target=None):
    """``model`` with the first transition at ``state`` relabelled or redirected."""
    import dataclasses

    succ = list(model.succ)
    (e, b), *others = succ[state]
    succ[state] = ((new_event if new_event is not None else e,
                    new_target if new_target is not None else b), *others)
    return dataclasses.replace(model, **split_moves(succ))


@pytest.mark.parametrize("problem", ["direction", "shelf", "blocked"])
def test_the_verifier_checks_every_move_on_the_grid(problem):
    """Moves the layout forbids are caught whatever the model says: a move labelled with the
    wrong direction, a move into a shelf that is not the robot's item, a move onto a box."""
    from fleet.models.automaton import build_model
    from fleet.supervision.verify import verify_supervisor
    from fleet.types import Task

    lay = CASE.layout
    m = build_model(lay, Task(1, 2, 62, item=12))  # in at 2, south into shelf 12, on to 62
    plan, s = [], m.initial
    while s != m.marked:
        e, s = m.succ[s][0]
        plan.append(e)
    sup = Supervisor.from_plan([m], [m.initial], plan, [1] * len(plan))
    assert verify_supervisor(sup, layout=lay).ok
    # the state in the start cell (entered from the waiting area) and its first move
    s1 = m.succ[m.initial][0][1]
    e1, b1 = m.succ[s1][0]
    blocked: set[int] = set()
    if problem == "direction":
        bad = _tampered(m, s1, new_event=10 + (3 if e1 % 10 != 3 else 5))
        plan = [plan[0], bad.succ[s1][0][0]] + plan[2:]
        want = "is not a move in direction"
    elif problem == "shelf":
        import dataclasses

        assert m.cells[b1] == 12 and lay.kinds[11] == 1  # the move into the shelf cell 12
        bad = dataclasses.replace(m, task=Task(1, 2, 62, item=32))  # whose item is elsewhere
        want = "may not enter"
    else:
        bad, blocked, want = m, {m.cells[b1]}, "blocked cell"
    sup = Supervisor.from_plan([bad], [bad.initial], plan, [1] * len(plan))
    rep = verify_supervisor(sup, layout=lay, blocked=blocked)
    assert not rep.ok and any(want in p for p in rep.problems), rep.problems
