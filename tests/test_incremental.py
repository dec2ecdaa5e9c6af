"""Incremental reconfiguration keeps the plans a change does not touch (fleet.operations.control).

Oracles: the plan cut at the change (its rest, read off the run), the independent verifier
(every plan passes it before execution; the suite runs with FLEET_STRICT=1, so a plan that fails
raises), and the search's own count of expansions (zero when nobody is planned again).
"""

from __future__ import annotations

import math

import pytest

from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.config.scenario import TimedEvent
from fleet.operations.control import Controller, RobotStatus
from fleet.physical.dynamics import PointMass
from fleet.supervision.timed import timed_events

CASE = load_scenario(SCENARIO_DIR / "case_study.yaml")


def _controller(policy: str) -> Controller:
    return Controller(CASE, policy, "default", 0,
                      PointMass(CASE.dynamics.gain, CASE.dynamics.stop_distance))


def _plans(sup):
    """Robot -> its ``(round, event)`` moves in ``sup``."""
    return {r: [(t, e) for t, e, _ in tm]
            for r, tm in timed_events(sup.models, sup.initial, sup.rounds, sup.plan).items()}


@pytest.mark.parametrize("policy", ["rounds", "dependency"])
@pytest.mark.parametrize("at", [6.0, 12.0, 20.0])
@pytest.mark.parametrize("robots", [4, 8])
def test_a_box_beside_every_route_keeps_every_plan(policy, at, robots):
    """A box on a cell that some robots' automata contain but no robot's planned route uses:
    those automata are rebuilt, yet every robot keeps its moves and rounds, and nobody is
    searched for (zero expansions)."""
    c = _controller(policy)
    c.dispatch(CASE.tasks()[:robots], 0.0)
    c.advance(at)
    assert c.sup is not None
    run = c._run()
    rest, _, _ = run.rest()
    before = _plans(rest)
    route = {rest.models[i].cells[s] for i, m in enumerate(rest.models)
             for s in _states(m, rest.initial[i], rest.plan)}
    held = {rb.cell for rb in c.state.robots.values() if rb.status is RobotStatus.ACTIVE}
    lay = CASE.layout
    candidates = sorted(
        x for m in rest.models for x in m.cell_set()
        if x not in route and x not in held and x not in lay.allowed_starts()
        and x not in lay.allowed_goals()
    )
    if not candidates:
        pytest.skip("every cell of every automaton is on a planned route")
    x = candidates[0]
    old_models = {m.robot: m for m in rest.models if x in m.cell_set()}
    c.apply(TimedEvent(at, "box", x, "immediate"), at)
    after = _plans(c.sup)
    assert after == before
    assert c.sup.stats.expanded == 0
    rebuilt = [m for m in c.sup.models if m.robot in old_models]
    assert rebuilt and all(m is not old_models[m.robot] and x not in m.cell_set()
                           for m in rebuilt)
    c.advance(math.inf)
    assert all(rb.status is RobotStatus.DELIVERED for rb in c.state.robots.values())


def _states(m, q, plan):
    """States robot ``m`` passes from ``q`` along its events in ``plan``."""
    out = [q]
    for e in plan:
        if e // 10 == m.robot:
            q = next(b for ee, b in m.succ[q] if ee == e)
            out.append(q)
    return out


def test_a_search_out_of_budget_is_no_verdict_and_the_robots_hold(monkeypatch):
    """When every search runs out of budget nobody's order is reported impossible: the robots
    hold with no plan, and a later change that leaves the grid as it was does not search again."""
    import fleet.operations.control.reconfigure as fc
    from fleet.errors import BudgetExceededError
    from fleet.operations.records import OrderStatus

    calls = []

    def out_of_budget(models, **kw):
        calls.append(len(models))
        raise BudgetExceededError("search budget exhausted (test)", (models[0].robot,))

    monkeypatch.setattr(fc, "isupcon", out_of_budget)
    monkeypatch.setattr(fc, "yielding_supervisor", lambda *a: None)  # gives up too
    monkeypatch.setattr(fc, "pibt_supervisor", lambda *a: None)  # and PIBT
    c = _controller("rounds")
    tasks = CASE.tasks()
    c.dispatch(tasks[:5], 0.0)
    assert c.sup is None
    assert calls  # searched (extended budget, then detours for the one robot named)
    assert all(o.status is OrderStatus.OPEN for o in c.state.orders.values())
    assert c.records.recomputations[-1].outcome.startswith("gave up (no verdict)")
    assert all(rb.status is RobotStatus.ACTIVE for rb in c.state.robots.values())
    searched = len(calls)
    c.dispatch(tasks[5:7], 1.0)  # new robots wait off the grid: the grid is unchanged
    assert len(calls) == searched
    assert "the grid is as when the last search gave up" in c.records.recomputations[-1].outcome
    assert all(o.status is OrderStatus.OPEN for o in c.state.orders.values())


def test_faithful_algorithm_giving_up_reports_no_order_impossible(monkeypatch):
    """Algorithm 1 as printed can give up without proving anything (``proven`` false): the run
    must not report orders impossible on that; the robots hold, as after a budget give-up."""
    import fleet.operations.control.reconfigure as fc
    from fleet.errors import NoSupervisorError
    from fleet.operations.records import OrderStatus

    def gives_up(models, **kw):
        exc = NoSupervisorError("faithful iSupCon gave up (test)", (models[0].robot,))
        exc.proven = False  # type: ignore[attr-defined]
        raise exc

    monkeypatch.setattr(fc, "isupcon", gives_up)
    monkeypatch.setattr(fc, "yielding_supervisor", lambda *a: None)  # gives up too
    monkeypatch.setattr(fc, "pibt_supervisor", lambda *a: None)  # and PIBT
    c = _controller("rounds")
    c.dispatch(CASE.tasks()[:5], 0.0)
    assert c.sup is None
    assert all(o.status is OrderStatus.OPEN for o in c.state.orders.values())
    assert c.records.recomputations[-1].outcome.startswith("gave up (no verdict)")
