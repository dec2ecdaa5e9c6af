from __future__ import annotations

import pytest

from fleet.config.movingai import parse_map, parse_scen, read_map, read_scen, scen_tasks
from fleet.errors import BudgetExceededError, NoSupervisorError, ScenarioError
from fleet.models.batch import build_models
from fleet.supervision.isupcon import isupcon, lower_bound
from fleet.supervision.verify import verify_supervisor
from tests.conftest import movingai_file


def test_parse_small_map():
    lay = parse_map("type octile\nheight 2\nwidth 3\nmap\n.T.\n...\n")
    assert (lay.rows, lay.cols) == (2, 3) and lay.aisle_cells() == [1, 3, 4, 5, 6]
    assert lay.access == "adjacent" and lay.start_cells is None
    with pytest.raises(ScenarioError, match="unknown map character '\\?'"):
        parse_map("type octile\nheight 1\nwidth 2\nmap\n.?\n")
    assert parse_scen("version 1\n0\tm.map\t3\t2\t0\t0\t2\t1\t3.0\n") == [(0, 0, 2, 1)]


def test_warehouse_map_dimensions():
    lay = read_map(movingai_file("warehouse-10-20-10-2-1.map"))
    assert (lay.cols, lay.rows) == (161, 63) and len(lay.aisle_cells()) == 5699


def test_waiting_area_variant_100_robots():
    lay = read_map(movingai_file("warehouse-10-20-10-2-1.map"))
    ents = read_scen(movingai_file("warehouse-10-20-10-2-1-random-1.scen"))
    models = build_models(lay, scen_tasks(lay, ents, 100))
    sup = isupcon(models)
    assert verify_supervisor(sup, layout=lay).ok
    assert lower_bound(models) <= sup.makespan_rounds < sum(m.trip_length() for m in models) / 10


def test_on_grid_variant_gives_a_verdict():
    lay = read_map(movingai_file("warehouse-10-20-10-2-1.map"))
    ents = read_scen(movingai_file("warehouse-10-20-10-2-1-even-1.scen"))
    models = build_models(lay, scen_tasks(lay, ents, 50, on_grid=True))
    try:
        sup = isupcon(models, max_states=200_000)
    except NoSupervisorError as exc:
        assert len(exc.robots) >= 2
    except BudgetExceededError:
        pytest.fail("50 robots should get a verdict within the budget")
    else:
        assert verify_supervisor(sup, layout=lay).ok


def _shelf_scenario(tmp_path, **layout):
    import shutil

    import yaml

    from fleet.config.io import SCENARIO_DIR

    shutil.copy(SCENARIO_DIR / "maps" / "warehouse-10-20-10-2-1.map", tmp_path)
    doc = {"movingai": "warehouse-10-20-10-2-1.map", **layout}

    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({"layout": doc, "world": {"fleet": 5, "horizon": 60}}))
    return p


def test_movingai_shelves_and_side_workstations(tmp_path):
    """Inner obstacle blocks become shelves picked from an adjacent aisle; the border stays
    wall; 'left'/'right' name the aisle cells of the outermost open column."""
    from fleet.config.io import load_scenario
    from fleet.models.layout import SHELF, WALL
    from fleet.models.tasks import pickable_items

    lay = load_scenario(_shelf_scenario(tmp_path, shelves=True, start_cells="left",
                                        goal_cells="right")).layout
    kinds = lay.kinds.reshape(lay.rows, lay.cols)
    assert (kinds[0, :] == WALL).all() and (kinds[:, 0] == WALL).all()
    assert (kinds == SHELF).sum() == 4000 and len(pickable_items(lay)) == 4000
    assert all((c - 1) % lay.cols == 1 for c in lay.allowed_starts())
    assert all((c - 1) % lay.cols == lay.cols - 2 for c in lay.allowed_goals())
    assert len(lay.allowed_starts()) == lay.rows - 2


@pytest.mark.parametrize("layout, message", [
    ({"shelves": "yes"}, "expected true or false"),
    ({"shelves": True, "access": "above-below"}, "access must be adjacent"),
    ({"start_cells": "north"}, "is not a list of cells or one of"),
])
def test_movingai_layout_options_fail_in_one_line(tmp_path, layout, message):
    from fleet.config.io import load_scenario
    from fleet.errors import ScenarioError

    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(_shelf_scenario(tmp_path, **layout))
    assert "\n" not in str(err.value)


def test_shelves_only_on_movingai_maps():
    from fleet.config.scenario import scenario_from_dict
    from fleet.errors import ScenarioError

    with pytest.raises(ScenarioError, match="MovingAI maps only"):
        scenario_from_dict({"layout": {"map": "...\n.#.\n...", "shelves": True}})


def test_shelf_world_sends_robots_from_the_nearest_workstation():
    """In the shelf warehouse every order's trip starts at the left workstation and ends at the
    right one nearest its item (grid distance), and the run is safe and complete."""
    import dataclasses

    from fleet.config.io import SCENARIO_DIR, load_scenario
    from fleet.operations.world import simulate, world_from_dict

    sc = load_scenario(SCENARIO_DIR / "warehouse_shelves.yaml")
    cfg = dataclasses.replace(world_from_dict(dict(sc.world)), fleet=20, horizon=120.0,
                              arrival_rate=600, box_rate=0, failure_rate=0)
    res = simulate(sc, cfg, seed=1)
    lay = sc.layout
    orders = list(res.run.orders.values())
    assert orders and res.accounted() and res.totals()["collisions"] == 0

    def dist(a, b):
        (ra, ca), (rb, cb) = divmod(a - 1, lay.cols), divmod(b - 1, lay.cols)
        return abs(ra - rb) + abs(ca - cb)

    for o in orders:
        assert o.item in set(lay.shelf_cells())
        assert dist(o.start, o.item) == min(dist(s, o.item) for s in lay.allowed_starts())
        assert dist(o.goal, o.item) == min(dist(g, o.item) for g in lay.allowed_goals())
