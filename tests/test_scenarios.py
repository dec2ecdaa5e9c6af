"""Every example scenario in scenarios/ is a tested artifact: it loads and gets a verified supervisor."""

from __future__ import annotations

import pytest

from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.models.batch import build_models
from fleet.supervision.isupcon import isupcon
from fleet.supervision.verify import verify_supervisor

FILES = sorted(SCENARIO_DIR.glob("*.yaml"))


def test_there_are_scenarios():
    assert any(p.name == "case_study.yaml" for p in FILES)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_scenario_loads_and_supervises(path):
    sc = load_scenario(path)
    models = build_models(sc.layout, sc.tasks())
    sup = isupcon(models, seed=0)
    assert verify_supervisor(sup, layout=sc.layout).ok


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_scenario_runs_end_to_end(path):
    from fleet.operations.run import run_scenario

    sc = load_scenario(path)
    res = run_scenario(sc, policy="dependency")
    s = res.summary()
    assert s["collisions"] == 0 and s["cell_order_violations"] == 0 and s["deadlocks"] == 0
    assert s["deliveries"] + s["impossible"] == s["orders"]


@pytest.mark.parametrize("path", [p for p in FILES if "world:" in p.read_text()],
                         ids=lambda p: p.stem)
def test_world_scenario_simulates(path):
    import dataclasses

    from fleet.operations.world import simulate, world_from_dict

    sc = load_scenario(path)
    short = 60.0 if sc.layout.size > 1000 else 600.0  # a few minutes of the big warehouse
    cfg = dataclasses.replace(world_from_dict(dict(sc.world)), horizon=short)
    res = simulate(sc, cfg, seed=0)
    t = res.totals()
    assert t["collisions"] == 0 and t["deadlocks"] == 0 and res.accounted()
    assert res.total_arrivals > 0


def test_case_study_matches_the_paper():
    sc = load_scenario(SCENARIO_DIR / "case_study.yaml")
    assert [len(b.tasks) for b in sc.batches] == [10, 10, 10]
    first = sc.batches[0].tasks[0]
    assert (first.robot, first.start, first.item, first.goal) == (1, 7, 32, 70)
    assert sc.layout.delivery == 71
    assert [(e.kind, e.target) for e in sc.events] == [("box", 54)]
    assert sc.dynamics.gain == (1.0, 1.0) and sc.dynamics.stop_distance == 0.1
