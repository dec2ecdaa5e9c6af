import pytest
from hypothesis import assume, given, settings

from fleet.config.io import builtin_scenario, load_scenario
from fleet.errors import BudgetExceededError, NoSupervisorError, ScenarioError, UnreachableError
from fleet.models.batch import build_models
from fleet.models.layout import parse_ascii
from fleet.models.tasks import random_tasks
from fleet.supervision.isupcon import isupcon, lower_bound, split_rounds
from fleet.supervision.verify import verify_supervisor
from fleet.types import Task
from tests.strategies import instances


def _check(sup, layout):
    rep = verify_supervisor(sup, layout=layout)
    assert rep.ok, rep.problems
    return rep


def test_case_study_30_robots():
    sc = load_scenario(builtin_scenario("case_study"))
    models = build_models(sc.layout, sc.tasks())
    sup = isupcon(models)
    _check(sup, sc.layout)
    assert len(models) == 30
    assert lower_bound(models) <= sup.makespan_rounds < sum(m.trip_length() for m in models)
    # Time efficiency: rounds move many robots together.
    assert max(sup.rounds) > 10


@pytest.mark.parametrize("n", [10, 20, 30, 50])
@pytest.mark.parametrize("seed", range(5))
def test_random_case_study_instances(case_layout, n, seed):
    models = build_models(case_layout, random_tasks(case_layout, n, seed))
    sup = isupcon(models, seed=seed)
    _check(sup, case_layout)
    assert sup.makespan_rounds >= lower_bound(models)


def test_same_seed_same_supervisor(case_layout):
    models = build_models(case_layout, random_tasks(case_layout, 20, 3))
    a, b = isupcon(models, seed=7), isupcon(models, seed=7)
    assert a.plan == b.plan and a.rounds == b.rounds


def test_head_on_in_corridor_is_proven_infeasible():
    lay = parse_ascii(["......", "#.##.#"], start_cells=[2, 5], goal_cells=[2, 5])
    tasks = [
        Task(robot=1, start=2, goal=5, position=2),
        Task(robot=2, start=5, goal=2, position=5),
    ]
    models = build_models(lay, tasks)
    with pytest.raises(NoSupervisorError, match="robots 1 and 2") as err:
        isupcon(models)
    assert err.value.robots == (1, 2)


def test_core_search_resolves_a_crossing():
    # Robot 1 must pass robot 2's cell, which can step aside into its own route first.
    lay = parse_ascii(["...", "...", "..."], start_cells=[1, 3], goal_cells=[7, 9])
    tasks = [
        Task(robot=1, start=1, goal=9, position=1),
        Task(robot=2, start=3, goal=7, position=2),
    ]
    models = build_models(lay, tasks)
    sup = isupcon(models)
    _check(sup, lay)


def test_budget_is_a_different_outcome(case_layout):
    models = build_models(case_layout, random_tasks(case_layout, 10, 0))
    with pytest.raises(BudgetExceededError, match="budget"):
        isupcon(models, max_states=5)


def test_starts_from_any_joint_state(case_layout):
    models = build_models(case_layout, random_tasks(case_layout, 10, 2))
    sup = isupcon(models)
    mid = sup.joint_state(sum(sup.rounds[:5]))
    again = isupcon(models, initial=mid)
    _check(again, case_layout)
    assert again.makespan_rounds <= sup.makespan_rounds + 5


@pytest.mark.parametrize("d_scope", ["global", "local"])
def test_faithful_mode_small_instances(case_layout, d_scope):
    solved = 0
    for seed in range(15):
        models = build_models(case_layout, random_tasks(case_layout, 3, seed))
        try:
            sup = isupcon(models, mode="faithful", d_scope=d_scope, max_states=20_000)
        except (NoSupervisorError, BudgetExceededError):
            continue
        solved += 1
        _check(sup, case_layout)
        assert sup.stats.mode.startswith("faithful")
    assert solved >= 5


def test_faithful_follows_round_robin(case_layout):
    models = build_models(case_layout, [Task(1, 1, 61, 12), Task(2, 10, 70, 19)])
    sup = isupcon(models, mode="faithful")
    # R = {1, 2}: robot 1, then robot 2, then robot 1 again, ...
    assert [e // 10 for e in sup.plan[:4]] == [1, 2, 1, 2]
    _check(sup, case_layout)


def test_unknown_mode(case_layout):
    models = build_models(case_layout, random_tasks(case_layout, 2, 0))
    with pytest.raises(ScenarioError, match="mode 'fast'"):
        isupcon(models, mode="fast")


def test_split_rounds():
    assert split_rounds([], [15, 25, 13, 15, 25]) == [2, 1, 2]


def test_verifier_catches_a_collision(case_layout):
    models = build_models(case_layout, [Task(1, 1, 61, 12), Task(2, 1, 62, 12)])
    sup = isupcon(models)
    assert verify_supervisor(sup).ok
    # Both robots enter start cell 1 one after the other: a collision, and no delivery.
    bad = type(sup).from_plan(models, sup.initial, [15, 25], [1, 1])
    rep = verify_supervisor(bad, layout=case_layout)
    assert "state 2: collision of robots 1 and 2 in cell 1" in rep.problems
    assert "the last state of the plan is not the all-delivered state" in rep.problems
    # A move the robot's automaton does not have (robot 1 west from the waiting area).
    rep = verify_supervisor(type(sup).from_plan(models, sup.initial, [17], [1]))
    assert any("not defined in robot 1's automaton" in p for p in rep.problems)
    # A round that moves a robot twice.
    twice = type(sup).from_plan(models, sup.initial, sup.plan, [len(sup.plan)])
    assert any("moves a robot twice" in p for p in verify_supervisor(twice).problems)


@settings(deadline=None, max_examples=100)
@given(instances())
def test_state_names_in_one_pass_equal_replayed_names(inst):
    """The .gen/.dot export names every state in one pass; each name must be the one a replay
    from the initial state gives (the exported file is read by libFAUDES and by people)."""
    lay, tasks = inst
    try:
        sup = isupcon(build_models(lay, tasks))
    except (NoSupervisorError, UnreachableError):
        assume(False)
    assert sup.state_names() == [sup.state_name(s) for s in range(sup.num_states)]
    gen = sup.to_gen()
    assert all(f'"{n}"' in gen for n in sup.state_names())
