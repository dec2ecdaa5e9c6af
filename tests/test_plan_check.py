"""The controller's check before any plan is executed: an unsafe plan is never driven."""

from __future__ import annotations

import pytest

import fleet.controller as controller
from fleet.errors import VerificationError
from fleet.io import SCENARIO_DIR, load_scenario
from fleet.isupcon import isupcon
from fleet.run import run_scenario
from fleet.supervisor import Supervisor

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
