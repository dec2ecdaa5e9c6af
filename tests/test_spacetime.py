"""Prioritized space-time planning (fleet.supervision.spacetime) against independent oracles.

The verifier replays every plan (collisions, legal moves, all delivered); libFAUDES's monolithic
supervisor decides small instances; the clearance peel decides whether a sequential-clearance
order of the robots on the grid exists, which is exactly when the planner must not get stuck.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from fleet.errors import FleetError
from fleet.models.batch import build_models
from fleet.models.layout import parse_ascii
from fleet.supervision.core import peel
from fleet.supervision.isupcon import isupcon, lower_bound
from fleet.supervision.spacetime import StuckError, prioritized_plan
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.timed import timed_events
from fleet.supervision.verify import verify_supervisor
from fleet.types import Task
from tests.strategies import instances

SETTINGS = settings(max_examples=200, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def _models(lay, tasks):
    try:
        return build_models(lay, tasks)
    except FleetError:
        assume(False)


def _check(lay, models, start, plan, rounds):
    sup = Supervisor.from_plan(models, start, plan, rounds)
    rep = verify_supervisor(sup, layout=lay)
    assert rep.ok, rep.problems
    return sup


@SETTINGS
@given(instances(robots=(2, 4)))
def test_plans_are_verified_and_stuck_only_without_a_clearance_order(inst):
    lay, tasks = inst
    models = _models(lay, tasks)
    start = [m.initial for m in models]
    on_grid = [i for i, m in enumerate(models) if 0 < m.cells[start[i]] < m.delivery]
    try:
        plan, rounds = prioritized_plan(models, start)
    except StuckError:
        _, _, core = peel(models, start, on_grid, models[0].delivery)
        assert core, "stuck although a sequential-clearance order exists"
        return
    _check(lay, models, start, plan, rounds)
    assert len(rounds) >= lower_bound(models)


@SETTINGS
@given(instances(robots=(2, 5), on_grid_weight=0))
def test_robots_from_the_waiting_area_always_get_a_plan(inst):
    """Completeness: with every robot waiting off the grid a plan always exists and is found."""
    lay, tasks = inst
    models = _models(lay, tasks)
    plan, rounds = prioritized_plan(models)
    _check(lay, models, [m.initial for m in models], plan, rounds)


@SETTINGS
@given(instances(robots=(2, 4), on_grid_weight=1), st.integers(0, 30), st.data())
def test_incremental_plans_keep_the_kept_robots_moves(inst, cut, data):
    """A plan cut after some rounds, new robots added in the waiting area: the kept robots keep
    every remaining move in its round, and each cell its order of kept occupants; the new ones are
    planned around them, and the merged plan passes the verifier."""
    lay, tasks = inst
    models = _models(lay, tasks)
    start = [m.initial for m in models]
    try:
        plan, rounds = prioritized_plan(models, start)
    except StuckError:
        assume(False)
    cut = min(cut, len(rounds))
    k = sum(rounds[:cut])
    state = list(start)
    index = {m.robot: i for i, m in enumerate(models)}
    for e in plan[:k]:
        i = index[e // 10]
        state[i] = next(b for ee, b in models[i].succ[state[i]] if ee == e)
    rest_plan, rest_rounds = plan[k:], rounds[cut:]
    extra = data.draw(st.integers(1, 2))
    new_tasks = []
    for j in range(extra):
        src = tasks[j % len(tasks)]
        new_tasks.append(Task(100 + j, src.start, src.goal, item=src.item))
    new_models = _models(lay, new_tasks)
    all_models = models + new_models
    all_start = state + [m.initial for m in new_models]
    timed = timed_events(models, state, rest_rounds, rest_plan)
    keep = {index[r]: ev for r, ev in timed.items()}
    plan2, rounds2 = prioritized_plan(all_models, all_start, keep=keep,
                                      base=(rest_plan, rest_rounds))
    _check(lay, all_models, all_start, plan2, rounds2)
    old_robots = {m.robot for m in models}
    assert (_entries(all_models, all_start, plan2, old_robots)
            == _entries(models, state, rest_plan, old_robots))
    timed2 = timed_events(all_models, all_start, rounds2, plan2)
    for r, ev in timed.items():
        assert [(t, e) for t, e, _ in timed2[r]] == [(t, e) for t, e, _ in ev]


def _entries(models, start, plan, robots):
    """Each cell's sequence of entering robots among ``robots`` (what the dependency policy
    executes in order)."""
    index = {m.robot: i for i, m in enumerate(models)}
    state = list(start)
    out: dict[int, list[int]] = {}
    for e in plan:
        i = index[e // 10]
        state[i] = next(b for ee, b in models[i].succ[state[i]] if ee == e)
        if e // 10 in robots:
            out.setdefault(models[i].cells[state[i]], []).append(e // 10)
    return out


def test_a_follower_moves_in_the_same_round_as_its_leader():
    """Two robots going the same way move together, the follower entering the cell its leader
    leaves in the same round (the plan's rounds meet the lower bound)."""
    lay = parse_ascii(["....", "....", "...."])
    same = build_models(lay, [Task(1, 1, 9, position=5), Task(2, 1, 9, position=1)])
    plan, rounds = prioritized_plan(same)
    sup = _check(lay, same, [m.initial for m in same], plan, rounds)
    assert sup.makespan_rounds == lower_bound(same)  # robot 2 follows robot 1 down column 1


def test_space_time_beats_the_clearance_search_on_a_crowded_warehouse():
    """The reason for the default: on 40 robots entering a 7 x 10 warehouse the space-time plan
    is shorter in rounds than the sequential-clearance plan (both verified)."""
    from fleet.config.io import SCENARIO_DIR, load_scenario
    from fleet.models.tasks import random_tasks

    lay = load_scenario(SCENARIO_DIR / "case_study.yaml").layout
    tasks = random_tasks(lay, 40, seed=3)
    models = build_models(lay, tasks)
    st_sup = isupcon(models, search="spacetime")
    cl_sup = isupcon(models, search="clearance")
    for sup in (st_sup, cl_sup):
        assert verify_supervisor(sup, layout=lay).ok
    assert st_sup.stats.method == "spacetime"
    assert st_sup.makespan_rounds < cl_sup.makespan_rounds


@pytest.mark.parametrize("search", ["auto", "spacetime", "clearance"])
def test_every_search_agrees_with_the_verifier_on_the_case_study(search):
    from fleet.config.io import SCENARIO_DIR, load_scenario

    sc = load_scenario(SCENARIO_DIR / "case_study.yaml")
    models = build_models(sc.layout, sc.tasks(1))
    sup = isupcon(models, search=search)
    assert verify_supervisor(sup, layout=sc.layout).ok
    assert sup.makespan_rounds >= lower_bound(models)


def test_a_robot_with_a_prefix_follows_it_as_far_as_it_fits():
    """A robot planned again with a given start of its plan (``prefix``: here its old first
    moves, four rounds late) follows it where it fits the others' reservations and plans on from
    there; where it does not fit it is cut, and every plan still verifies."""
    from fleet.config.io import SCENARIO_DIR, load_scenario

    case = load_scenario(SCENARIO_DIR / "case_study.yaml")
    models = build_models(case.layout, case.tasks()[:10])
    initial = [m.initial for m in models]
    plan, rounds = prioritized_plan(models, initial)
    timed = timed_events(models, initial, rounds, plan)
    followed = 0
    for robot, m in enumerate(models):
        keep = {i: timed[mm.robot] for i, mm in enumerate(models) if i != robot}
        late = [(t + 4, e, b) for t, e, b in timed[m.robot][:3]]
        plan2, rounds2 = prioritized_plan(models, initial, keep=keep, base=(plan, rounds),
                                          prefix={robot: late})
        again = timed_events(models, initial, rounds2, plan2)[m.robot]
        followed += again[:3] == late
        sup = Supervisor.from_plan(models, initial, plan2, rounds2)
        assert verify_supervisor(sup, layout=case.layout).ok
    assert followed >= 3  # the search alone never starts four rounds late


@settings(max_examples=300, deadline=None)
@given(robots=st.integers(1, 4), data=st.data())
def test_reserve_kept_equals_reserve_of_each_track(robots, data):
    """Kept robots' reservations, laid out all at once, equal those of their tracks written
    one robot after another (robots that wait, that never move, that leave the grid)."""
    from fleet.supervision.reservations import Reservations
    from fleet.supervision.timed import track

    class _Cells:  # an automaton's cells are all track reads
        def __init__(self, cells):
            self.cells = cells

    kept = []
    for i in range(robots):
        cells = data.draw(st.lists(st.integers(0, 30), min_size=1, max_size=10))
        start = data.draw(st.integers(0, len(cells) - 1))
        gaps = data.draw(st.lists(st.integers(1, 5), max_size=8))
        rounds = [sum(gaps[: k + 1]) - 1 for k in range(len(gaps))]
        timed = [(t, 0, data.draw(st.integers(0, len(cells) - 1))) for t in rounds]
        kept.append((3 * i + 1, cells, start, timed))
    a, b = Reservations(30), Reservations(30)
    a.reserve(99, [5, 6])  # reservations made before are kept
    b.reserve(99, [5, 6])
    for i, cells, start, timed in kept:
        a.reserve(i, track(_Cells(cells), start, timed))
    b.reserve_kept(kept)
    assert (a.occ, a.track, a.horizon) == (b.occ, b.track, b.horizon)


@SETTINGS
@given(instances(robots=(3, 6), on_grid_weight=0), st.integers(1, 40))
def test_a_search_that_gives_up_bounds_every_plan_from_below(inst, cap):
    """``plan_robot``'s last priority when its expansions run out is a lower bound: the last
    robot's optimal plan (uncapped A*, the oracle) ends no earlier."""
    from fleet.supervision.reservations import Reservations, plan_robot

    lay, tasks = inst
    models = _models(lay, tasks)
    res = Reservations(models[0].delivery)
    for i, m in enumerate(models[:-1]):  # the others' tracks: any plan that fits
        states, _, _ = plan_robot(m, m.initial, res)
        assert states is not None
        res.reserve(i, [m.cells[s] for s in states])
    last = models[-1]
    best, _, end = plan_robot(last, last.initial, res)
    assert best is not None and end == len(best) - 1
    got, used, floor = plan_robot(last, last.initial, res, max_expansions=cap)
    if got is None:
        event("gave up")
        assert used == cap and floor <= end  # (it expanded its cap of states, no more)
    else:
        assert len(got) == len(best)


@SETTINGS
@given(instances(robots=(3, 6), on_grid_weight=0))
def test_waiting_robots_whose_search_gives_up_are_searched_again_later(inst):
    """With searches that give up almost at once, every plan is still complete and verified
    (the delayed searches, then wait-then-go). (Shorter than with wait-then-go alone in a few
    per cent of the examples; not always, as one robot's earlier plan can delay later ones.)"""
    import fleet.supervision.spacetime as sp

    lay, tasks = inst
    models = _models(lay, tasks)
    start = [m.initial for m in models]
    saved = sp.EXPANSIONS_PER_EVENT, sp.DELAYED_ENTRY_TRIES
    try:
        sp.EXPANSIONS_PER_EVENT = 1  # (a cap of the trip plus the rounds reserved)
        plan, rounds = prioritized_plan(models)
        sp.DELAYED_ENTRY_TRIES = 0
        _, rounds0 = prioritized_plan(models)
    finally:
        sp.EXPANSIONS_PER_EVENT, sp.DELAYED_ENTRY_TRIES = saved
    _check(lay, models, start, plan, rounds)
    event("shorter than wait-then-go" if len(rounds) < len(rounds0) else "not shorter")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances(on_grid_weight=0, robots=(4, 6)), st.integers(50, 3000))
def test_delayed_searches_spend_at_most_their_share_of_the_budget(inst, states):
    """The delayed searches are optional work: they start only while they fit, with the ones
    before them, in OPTIONAL_SHARE of the state budget (so trying to do better leaves the
    searches every robot needs most of it); whatever the outcome, they never spent more."""
    import fleet.supervision.spacetime as sp
    from fleet.errors import BudgetExceededError
    from fleet.supervision.budget import Budget

    lay, tasks = inst
    models = _models(lay, tasks)
    saved = sp.EXPANSIONS_PER_EVENT
    budget = Budget(states)
    try:
        sp.EXPANSIONS_PER_EVENT = 1  # searches that give up, so that delayed ones are tried
        prioritized_plan(models, budget=budget)
        event("plan")
    except BudgetExceededError:
        event("budget exhausted")
    finally:
        sp.EXPANSIONS_PER_EVENT = saved
    assert budget.optional <= sp.OPTIONAL_SHARE * states
    event("delayed searches tried" if budget.optional else "none tried")
