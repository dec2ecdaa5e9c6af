from __future__ import annotations

import pytest

from fleet.automaton import build_models
from fleet.errors import BudgetExceededError, NoSupervisorError, ScenarioError
from fleet.isupcon import isupcon, lower_bound
from fleet.movingai import parse_map, parse_scen, read_map, read_scen, scen_tasks
from fleet.verify import verify_supervisor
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
