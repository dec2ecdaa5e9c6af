"""Safety on the large MovingAI warehouse with boxes and failures: seeded runs keep every invariant.

Fault rates are raised far above the scenario's so that short runs see boxes, clears, failures,
rescues and reassignments: 10 runs in the default test run, 200 with ``pytest -m slow``.
"""

from __future__ import annotations

import dataclasses

import pytest

from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.operations.world import simulate, world_from_dict

SC = load_scenario(SCENARIO_DIR / "large_warehouse.yaml")
CFG = dataclasses.replace(
    world_from_dict(dict(SC.world or {})), fleet=30, arrival_rate=600.0, horizon=100.0,
    box_rate=240.0, clear_mean=30.0, failure_rate=30.0,
)


def _check(seed: int) -> dict:
    res = simulate(SC, CFG, seed=seed)
    t = res.totals()
    assert t["collisions"] == 0 and t["cell_order_violations"] == 0, (seed, t)
    assert t["deadlocks"] == 0 and t["rejected_plans"] == 0, (seed, t)
    assert res.accounted(), seed
    assert t["generated"] == res.total_arrivals
    return t


def test_ten_faulty_runs_on_the_large_map():
    seen = [_check(seed) for seed in range(10)]
    assert sum(t["boxes"] for t in seen) > 0 and sum(t["failures"] for t in seen) > 0


@pytest.mark.slow
def test_two_hundred_faulty_runs_on_the_large_map():
    seen = [_check(seed) for seed in range(10, 210)]
    assert sum(t["failures"] for t in seen) >= 200


@pytest.mark.slow
def test_a_thousand_robots_keep_their_plans_incremental():
    """1,000 robots on the large map for 1,500 s (the scenario's faults): every recomputation
    finds a plan, and hardly any falls back to replanning the whole fleet. (Since a change of the
    space-time search, retries of new robots used up the incremental replans' budget at this
    scale: from t = 1,265 s the whole fleet was replanned with hundreds of robots backing off,
    and at t = 1,370 s a search gave up and the fleet held to the end of the run.)"""
    cfg = dataclasses.replace(world_from_dict(dict(SC.world or {})), fleet=1000,
                              arrival_rate=10_000.0, horizon=1500.0)
    res = simulate(SC, cfg, seed=0)
    t = res.totals()
    assert t["collisions"] == 0 and t["deadlocks"] == 0 and res.accounted(), t
    outcomes = [r.outcome for r in res.run.recomputations]
    assert not [o for o in outcomes if "gave up" in o or "no supervisor" in o]
    assert sum("by PIBT" in o for o in outcomes) <= 3, [o for o in outcomes if "by PIBT" in o]
