"""Time limits that hold: work that spends no states still reads the clock (issue 10, item 5).

Whether limits hold in wall time is measured in ``benchmarks/bench_budget.py``; here, with a
budget whose time is already up, each step gives up before doing its work."""

from __future__ import annotations

import time

import pytest

import fleet.supervision.core as core
from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.errors import BudgetExceededError, ScenarioError
from fleet.models.batch import build_models
from fleet.models.tasks import random_tasks
from fleet.supervision.budget import Budget
from fleet.supervision.core import peel
from fleet.supervision.isupcon import SEARCHES, compact_plan, isupcon
from fleet.supervision.pibt import pibt_plan
from fleet.supervision.spacetime import prioritized_plan
from fleet.supervision.yielding import grid_sidings


def _expired() -> Budget:
    b = Budget(None, 1e-6)
    time.sleep(0.001)
    return b


@pytest.fixture(scope="module")
def fleet30():
    lay = load_scenario(SCENARIO_DIR / "case_study.yaml").layout
    return lay, build_models(lay, random_tasks(lay, 30, seed=1))


def test_check_raises_once_the_time_is_up_and_names_the_budget():
    Budget(None, 60.0).check("now")  # not yet
    with pytest.raises(BudgetExceededError, match=r"budget \(1e-06 s\) exhausted checking"):
        _expired().check("checking")


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_invalid_time_limits_are_refused(bad):
    with pytest.raises(ScenarioError, match="time budget"):
        Budget(None, bad)


def test_peel_gives_up_before_its_first_path(monkeypatch, fleet30):
    lay, models = fleet30
    calls = []
    monkeypatch.setattr(core, "find_path", lambda *a: calls.append(a))
    on = list(range(len(models)))
    with pytest.raises(BudgetExceededError):
        peel(models, [m.initial for m in models], on, lay.delivery, _expired())
    assert calls == []


def test_an_expired_compaction_returns_the_plan_as_it_was(fleet30):
    _, models = fleet30
    plan, rounds = prioritized_plan(models)
    assert compact_plan(models, [m.initial for m in models], plan, budget=_expired(),
                        rounds=rounds) == (plan, rounds)
    with pytest.raises(BudgetExceededError, match="compacting"):
        compact_plan(models, [m.initial for m in models], plan, budget=_expired())


def test_pibt_gives_up_before_computing_distances(monkeypatch, fleet30):
    lay, models = fleet30
    sd = grid_sidings(lay)
    calls = []
    monkeypatch.setattr(sd.paths, "prefetch", lambda *a: calls.append(a))
    assert pibt_plan(models, sidings=sd, budget=_expired()) is None
    assert calls == []


@pytest.mark.parametrize("search", SEARCHES)
def test_every_search_gives_up_on_a_limit_already_passed(search, fleet30):
    lay, models = fleet30
    with pytest.raises(BudgetExceededError):
        isupcon(models, time_limit=1e-9, search=search, sidings=grid_sidings(lay))
