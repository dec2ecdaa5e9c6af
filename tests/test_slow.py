"""Full-size checks, run separately: `pytest -m slow` (about ten minutes)."""

from __future__ import annotations

import pytest

from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.models.batch import build_models
from fleet.operations.world import simulate, world_from_dict
from fleet.supervision.isupcon import isupcon
from fleet.supervision.verify import verify_supervisor
from tests.conftest import movingai_file

pytestmark = pytest.mark.slow


def test_movingai_1000_robots_from_off_the_grid():
    lay = read_map(movingai_file("warehouse-10-20-10-2-1.map"))
    ents = read_scen(movingai_file("warehouse-10-20-10-2-1-random-1.scen"))
    models = build_models(lay, scen_tasks(lay, ents, 1000))
    sup = isupcon(models)
    assert verify_supervisor(sup, layout=lay).ok
    assert sup.makespan_rounds < sum(m.trip_length() for m in models) / 50


def test_the_whole_baseline_day():
    sc = load_scenario(SCENARIO_DIR / "baseline_day.yaml")
    res = simulate(sc, world_from_dict(dict(sc.world or {})), seed=0)
    t = res.totals()
    assert t["collisions"] == 0 and t["deadlocks"] == 0 and res.accounted()
    assert t["delivered"] > 1500


@pytest.mark.parametrize("seed", [0, 1])
def test_large_warehouse_seeds_that_collided_at_entry_and_exit(seed):
    """Issue 8: seeds 0 and 1 of 300 s on the large warehouse had 2 and 4 collisions, robots
    entering and leaving through neighbouring cells; with lifts at interior cells, none."""
    import dataclasses

    sc = load_scenario(SCENARIO_DIR / "large_warehouse.yaml")
    cfg = dataclasses.replace(world_from_dict(dict(sc.world or {})), horizon=300.0)
    res = simulate(sc, cfg, seed=seed)
    t = res.totals()
    assert t["collisions"] == 0 and t["cell_order_violations"] == 0 and t["deadlocks"] == 0
    assert t["rejected_plans"] == 0 and res.accounted()
