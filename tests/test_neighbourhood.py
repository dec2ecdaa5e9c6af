"""Plans improved by replanning neighbourhoods (fleet/supervision/neighbourhood.py), checked by
the independent verifier: never longer, always complete and collision-free."""

from __future__ import annotations

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fleet.config.io import builtin_scenario, load_scenario
from fleet.errors import FleetError
from fleet.models.batch import build_models
from fleet.models.tasks import random_tasks
from fleet.supervision.budget import Budget
from fleet.supervision.compact import compact_plan
from fleet.supervision.neighbourhood import SHARE, improve, neighbourhood
from fleet.supervision.spacetime import EXPANSIONS_PER_EVENT, prioritized_plan
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.timed import timed_events
from fleet.supervision.verify import verify_supervisor
from tests.strategies import instances, models_or_reject


def _first_plan(models, start):
    budget = Budget(None)
    plan, rounds = prioritized_plan(models, start, budget=budget)
    plan, rounds = compact_plan(models, start, plan, budget=budget, rounds=rounds)
    return plan, rounds, budget


def _verified(lay, models, start, plan, rounds):
    rep = verify_supervisor(Supervisor.from_plan(models, start, plan, rounds), layout=lay)
    assert rep.ok, rep.problems


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(instances(robots=(2, 6), rows=(3, 6), cols=(3, 6)))
def test_improved_plans_are_verified_and_never_longer(inst):
    lay, tasks = inst
    models = models_or_reject(lay, tasks)
    start = [m.initial for m in models]
    try:
        plan, rounds, budget = _first_plan(models, start)
    except FleetError:
        assume(False)  # (robots on the grid without a clearance order: not this module's)
    better, brounds = improve(models, start, plan, rounds, budget, 10 * budget.used + 100)
    _verified(lay, models, start, better, brounds)
    assert len(brounds) <= len(rounds)


@settings(max_examples=40, deadline=None)
@given(st.integers(20, 60), st.integers(0, 10**6))
def test_case_study_layout_random_fleets(n, seed):
    """Many robots from the waiting area on the case-study layout: verified, never longer, and
    the neighbourhood is the latest robots first, then robots that held cells they waited for."""
    lay = load_scenario(builtin_scenario()).layout
    models = build_models(lay, random_tasks(lay, n, seed))
    start = [m.initial for m in models]
    plan, rounds, budget = _first_plan(models, start)
    timed = timed_events(models, start, rounds, plan)
    again = neighbourhood(models, start, timed, len(rounds), 0.1, 10)
    last = {m.robot: timed[m.robot][-1][0] for m in models if m.robot in timed}
    tail = [i for i in again if last[models[i].robot] >= len(rounds) - max(1, len(rounds) // 10)]
    assert again[: len(tail)] == tail and tail  # the latest robots lead
    assert len(set(again)) == len(again) <= 10
    first, before = budget.used, budget.used
    better, brounds = improve(models, start, plan, rounds, budget, first)
    _verified(lay, models, start, better, brounds)
    assert len(brounds) <= len(rounds)
    # All candidates within the allowance, but for the one robot's search under way at the end.
    one_search = EXPANSIONS_PER_EVENT * (max(m.trip_length() for m in models) + 2 * len(rounds) + 1)
    assert budget.used - before <= int(SHARE * first) + one_search


def test_it_shortens_a_plan_whose_order_hurt_its_latest_robots():
    """An instance (found by a seed search) where the first plan's order is bad."""
    lay = load_scenario(builtin_scenario()).layout
    found = 0
    for seed in range(40):
        models = build_models(lay, random_tasks(lay, 40, seed))
        start = [m.initial for m in models]
        plan, rounds, budget = _first_plan(models, start)
        # (an allowance of the first plan's states: small fleets' candidates cost as much)
        better, brounds = improve(models, start, plan, rounds, budget, 3 * budget.used)
        _verified(lay, models, start, better, brounds)
        found += len(brounds) < len(rounds)
    assert found >= 1


def test_no_work_without_the_states_for_it():
    lay = load_scenario(builtin_scenario()).layout
    models = build_models(lay, random_tasks(lay, 30, 1))
    start = [m.initial for m in models]
    plan, rounds, _ = _first_plan(models, start)
    budget = Budget(10)
    assert improve(models, start, plan, rounds, budget, 1000) == (plan, rounds)
    assert budget.used == 0
