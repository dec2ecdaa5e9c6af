"""The SimPy world: determinism, invariants over many seeded runs with faults, bad input."""

from __future__ import annotations

import dataclasses

import pytest

from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.errors import ScenarioError
from fleet.operations.world import WorldConfig, simulate, world_from_dict

SC = load_scenario(SCENARIO_DIR / "baseline_day.yaml")
BASE = world_from_dict(dict(SC.world or {}))
SHORT = dataclasses.replace(BASE, fleet=10, horizon=300.0, arrival_rate=300, box_rate=30,
                            clear_mean=40, failure_rate=3)


def _records(res):
    return ([(o.order, o.robot, o.item, o.dispatched, o.picked, o.delivered, o.status)
             for o in res.run.orders.values()], res.run.moves, res.arrivals, res.unfinished)


def test_same_seed_same_records():
    a, b = simulate(SC, SHORT, seed=11), simulate(SC, SHORT, seed=11)
    assert _records(a) == _records(b)
    assert _records(a) != _records(simulate(SC, SHORT, seed=12))


@pytest.mark.parametrize("block", range(4))
def test_many_seeded_runs_with_faults_keep_every_invariant(block):
    faults = 0
    for seed in range(50 * block, 50 * block + 50):
        res = simulate(SC, SHORT, seed=seed)
        t = res.totals()
        assert t["collisions"] == 0 and t["cell_order_violations"] == 0, (seed, t)
        assert t["deadlocks"] == 0, (seed, t)
        assert t["min_separation"] is None or t["min_separation"] >= 0.5, (seed, t)
        assert res.accounted(), (seed, t, res.unfinished)
        assert all(u["reason"] for u in res.unfinished)
        faults += t["boxes"] + t["failures"]
    assert faults > 50  # the faults really happen


def test_rates_shape_the_load():
    low = simulate(SC, dataclasses.replace(SHORT, arrival_rate=60, box_rate=0, failure_rate=0), 1)
    high = simulate(SC, dataclasses.replace(SHORT, arrival_rate=600, box_rate=0, failure_rate=0), 1)
    assert high.total_arrivals > 3 * low.total_arrivals
    assert high.totals()["delivered"] > low.totals()["delivered"]


def test_schedule_and_popularity():
    cfg = dataclasses.replace(SHORT, schedule=(1.0, 2.0, 50.0), box_rate=0, failure_rate=0,
                              popularity="zipf", zipf_s=2.0)
    res = simulate(SC, cfg, seed=0)
    assert res.total_arrivals == 3 and res.totals()["delivered"] == 3
    assert sorted(res.arrivals.values()) == [1.0, 2.0, 50.0]


@pytest.mark.parametrize(("raw", "message"), [
    ({"fleet": 0}, "world.fleet: Input should be greater than or equal to 1, got 0"),
    ({"arrival_rate": -1}, "world.arrival_rate: Input should be greater than or equal to 0"),
    ({"colour": 1}, "world: unknown key 'colour'"),
    ({"horizon": "8h"}, "world.horizon: Input should be a valid number.*got '8h'"),
    ({"popularity": "pareto"}, "world.popularity: Input should be 'uniform', 'zipf' or 'abc'"),
    ({"rate_table": [10, -2]}, "world.rate_table.1: Input should be greater than or equal to 0"),
])
def test_bad_world_sections(raw, message):
    with pytest.raises(ScenarioError, match=message):
        world_from_dict(raw, "s.yaml")


def test_dispatch_policies_and_utilisation():
    cfg = dataclasses.replace(SHORT, fleet=3, arrival_rate=900, box_rate=0, failure_rate=0)
    fifo = simulate(SC, cfg, seed=5)
    short = simulate(SC, dataclasses.replace(cfg, dispatch="shortest"), seed=5)
    assert fifo.total_arrivals == short.total_arrivals
    assert [o.item for o in fifo.run.orders.values()] != [o.item for o in short.run.orders.values()]
    for res in (fifo, short):
        u = res.totals()["utilisation_mean"]
        assert 0.3 < u <= 1.0 and res.accounted()
    with pytest.raises(ScenarioError, match="world.dispatch: 'random' is not one of fifo"):
        world_from_dict({"dispatch": "random"})


def test_world_config_defaults_are_valid():
    assert world_from_dict({}) == WorldConfig()


def test_failures_are_per_robot_hour_on_the_grid():
    """Same orders, three times the fleet: robots that wait in the waiting area do not fail, so
    the failures hardly grow (they grew about 2.5 x when drawn per fleet robot)."""
    import dataclasses

    sc = load_scenario(SCENARIO_DIR / "failure_heavy_day.yaml")
    base = dataclasses.replace(world_from_dict(dict(sc.world)), horizon=1800.0, box_rate=0.0,
                               arrival_rate=60.0, failure_rate=20.0)
    count = {}
    for fleet in (10, 30):
        cfg = dataclasses.replace(base, fleet=fleet)
        count[fleet] = sum(simulate(sc, cfg, seed=s).totals()["failures"] for s in range(6))
    assert count[10] > 0
    assert count[30] <= 1.5 * count[10], count


def test_orders_whose_shelf_a_box_cuts_off_wait_for_the_clear():
    """On a one-column aisle every box falls on one of the item's two access cells: an order
    dispatched then used to be impossible at once; it now waits in the queue until the box is
    cleared, and every order is delivered or unfinished with a reason."""
    from fleet.config.scenario import scenario_from_dict
    from fleet.operations.records import OrderStatus
    from fleet.operations.world import simulate, world_from_dict

    sc = scenario_from_dict({"layout": {"map": ".\n#\n.", "start_cells": [1], "goal_cells": [3]},
                             "world": {}})
    cfg = world_from_dict({"fleet": 1, "horizon": 3000, "arrival_rate": 30, "box_rate": 20,
                           "clear_mean": 60, "failure_rate": 0})
    for seed in range(5):
        wr = simulate(sc, cfg, seed=seed)
        assert wr.accounted()
        impossible = [o for o in wr.run.orders.values() if o.status is OrderStatus.IMPOSSIBLE]
        assert not impossible, impossible[0].note
        t = wr.totals()
        assert len(wr.run.boxes) > 10  # (boxes did fall, each on an access cell)
        assert t["delivered"] > 0 and t["collisions"] == 0 and t["deadlocks"] == 0


def test_orders_whose_way_a_box_cuts_elsewhere_wait_for_the_clear():
    """One column: start 1, aisle 2 and 3, the item 4 (a shelf picked from 3 above and 5
    below), goal 6. A box on 2 cuts the way from the start, though it is no access cell: such
    an order was dispatched and found impossible at once; it now waits for the clear."""
    from fleet.config.scenario import scenario_from_dict
    from fleet.operations.records import OrderStatus
    from fleet.operations.world import simulate, world_from_dict

    sc = scenario_from_dict({"layout": {"map": ".\n.\n.\n#\n.\n.", "start_cells": [1],
                                        "goal_cells": [6]}, "world": {}})
    cfg = world_from_dict({"fleet": 1, "horizon": 3000, "arrival_rate": 30, "box_rate": 20,
                           "clear_mean": 60, "failure_rate": 0})
    on_two = 0
    for seed in range(5):
        wr = simulate(sc, cfg, seed=seed)
        assert wr.accounted()
        impossible = [o for o in wr.run.orders.values() if o.status is OrderStatus.IMPOSSIBLE]
        assert not impossible, impossible[0].note
        on_two += sum(1 for b in wr.run.boxes if b.get("cell") == 2)
        t = wr.totals()
        assert t["delivered"] > 0 and t["collisions"] == 0 and t["deadlocks"] == 0
    assert on_two > 5  # (boxes did fall on the corridor cell)


def test_orders_of_robots_cut_off_on_their_way_are_served_again():
    """Row 4 is a wall with two gaps (22 and 28), the left goals lie behind 22. A box on 22
    cuts off a robot on its way to a left goal: it leaves by a right goal, and its order,
    which used to be lost ('impossible' for the rest of the day), goes back to the
    dispatcher. It is queued again only once a cell blocked then is free, and is then served
    again with its arrival: every order that arrived is delivered or unfinished exactly once,
    and none is impossible (an order queued again while its way was still cut would go to a
    robot in the waiting area, which cannot reach it: impossible)."""
    from fleet.config.scenario import scenario_from_dict
    from fleet.operations.records import OrderStatus

    sc = scenario_from_dict({"layout": {"map": ".......\n.#.#.#.\n.......\n.@@@@@.\n...@...",
                                        "access": "above-below"}, "world": {}})
    cfg = world_from_dict({"fleet": 4, "horizon": 600, "arrival_rate": 600, "box_rate": 60,
                           "clear_mean": 20, "failure_rate": 0})
    returned = 0
    for seed in range(4):
        wr = simulate(sc, cfg, seed=seed, check=True)
        t = wr.totals()
        assert wr.accounted() and t["collisions"] == 0 and t["deadlocks"] == 0, (seed, t)
        records = list(wr.run.orders.values())
        assert not [o for o in records if o.status is OrderStatus.IMPOSSIBLE]
        back = [o for o in records if o.status is OrderStatus.RETURNED]
        returned += len(back)
        # Each order once: the arrivals of the records kept and of the unfinished orders
        # never dispatched (again) are distinct, and as many as the orders that arrived.
        kept = [wr.arrivals[o.order] for o in records if o.status is not OrderStatus.RETURNED]
        waiting = [u["arrival"] for u in wr.unfinished if u["order"] is None]
        assert len(set(kept + waiting)) == len(kept) + len(waiting) == t["generated"]
        assert not set(wr.arrivals) & {o.order for o in back}
        for o in back:
            assert "handed back to the dispatcher" in o.note
    assert returned > 3  # (robots were cut off on their way)
