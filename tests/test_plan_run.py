"""Executing a plan a piece at a time (fleet.physical.plan_run) and reusing schedules across replans.

Oracles: running the plan in one go (a look at the fleet must change nothing), and a fresh
schedule of the same plan (a reused schedule must be identical to it).
"""

from __future__ import annotations

import dataclasses
import math
import sys

import pytest

from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.operations.control import Controller, RobotStatus
from fleet.operations.world import simulate, world_from_dict
from fleet.physical.dynamics import PointMass
from fleet.physical.executor import schedule

CASE = load_scenario(SCENARIO_DIR / "case_study.yaml")


def _controller(policy: str, delay: float = 0.0) -> Controller:
    return Controller(CASE, policy, "default", 3,
                      PointMass(CASE.dynamics.gain, CASE.dynamics.stop_distance), delay_mean=delay)


def _timings(moves):
    return sorted((mv.command, mv.robot, mv.event, mv.start, mv.report) for mv in moves)


@pytest.mark.parametrize("policy", ["rounds", "dependency"])
def test_looking_at_the_fleet_does_not_cut_the_plan(policy):
    """advance() to intermediate times, with no change, gives exactly the moves of one run."""
    once = _controller(policy, delay=0.4)
    once.dispatch(list(CASE.batches[0].tasks), 0.0)
    once.advance(math.inf)
    looked = _controller(policy, delay=0.4)
    looked.dispatch(list(CASE.batches[0].tasks), 0.0)
    for t in (0.5, 3.0, 3.1, 17.0, 40.0):
        looked.advance(t)
        assert looked.sup is not None
    looked.advance(math.inf)
    assert _timings(looked.records.moves) == _timings(once.records.moves)
    assert looked.sup is None
    assert all(rb.status is RobotStatus.DELIVERED for rb in looked.state.robots.values())


def test_a_change_cuts_the_plan_and_the_moves_under_way_carry_on():
    """Under the dependency policy a change at t does not wait for the moves under way: none of
    the next plan's moves is commanded before t, and every robot's moves stay in sequence."""
    c = _controller("dependency")
    tasks = CASE.tasks()
    c.dispatch(tasks[:15], 0.0)
    c.advance(9.0)
    under_way = [mv for mv in c.records.moves if mv.report > 9.0]
    assert under_way  # some robots are between cells at the cut
    c.dispatch(tasks[15:], 9.0)
    assert c.now == 9.0
    n = len(c.records.moves)
    c.advance(math.inf)
    later = c.records.moves[n:]
    assert min(mv.command for mv in later) >= 9.0
    last = {}
    for mv in sorted(c.records.moves, key=lambda m: m.command):
        assert mv.command >= last.get(mv.robot, -1.0) - 1e-9
        last[mv.robot] = mv.report
    res = c.result("cut")
    assert res.summary()["collisions"] == 0 and res.summary()["deliveries"] == 30


def test_reused_schedules_equal_fresh_ones(monkeypatch):
    """Every schedule a world run computes with reuse equals a fresh schedule of the same plan
    (busy, vacate, positions and delays as the controller gives them)."""
    ctl = sys.modules["fleet.operations.control.controller"]
    seen = {"reused": 0}
    real = ctl.schedule

    def checked(sup, layout, pm, **kw):
        moves = real(sup, layout, pm, **kw)
        if kw.get("previous"):
            fresh = real(sup, layout, pm, **{**kw, "previous": None})
            assert _timings(moves) == _timings(fresh)
            seen["reused"] += sum(mv.position != p for p, mv in enumerate(moves))
        return moves

    monkeypatch.setattr(ctl, "schedule", checked)
    sc = load_scenario(SCENARIO_DIR / "large_warehouse.yaml")
    cfg = dataclasses.replace(world_from_dict(dict(sc.world or {})), fleet=40, horizon=240,
                              arrival_rate=400)
    res = simulate(sc, cfg, seed=2, check=False)
    assert seen["reused"] > 0  # the reuse path was taken
    assert res.totals()["deadlocks"] == 0 and res.accounted()


def test_schedule_rejects_moves_under_way_for_the_rounds_policy():
    from fleet.errors import ScenarioError
    from fleet.models.batch import build_models
    from fleet.supervision.isupcon import isupcon

    models = build_models(CASE.layout, list(CASE.batches[0].tasks[:3]))
    sup = isupcon(models)
    pm = PointMass(CASE.dynamics.gain, CASE.dynamics.stop_distance)
    with pytest.raises(ScenarioError, match="rounds policy"):
        schedule(sup, CASE.layout, pm, policy="rounds", busy={1: 3.0})
