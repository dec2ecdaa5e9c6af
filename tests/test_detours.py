"""Detour models against the oracles: libFAUDES's monolithic supervisor and the verifier.

Reconfiguration gives robots that shortest paths cannot get past each other detour models (paths up
to ``slack`` events longer, never reversing). The soundness claim must hold for those models too:
iSupCon finds a supervisor exactly when libFAUDES's supremal supervisor is non-empty, and every
supervisor it returns passes the independent verifier and is included in libFAUDES's.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from fleet.config.movingai import read_map, read_scen, scen_tasks
from fleet.errors import FleetError, NoSupervisorError
from fleet.models.automaton import build_model, split_moves
from fleet.models.batch import build_models
from fleet.models.detour import build_detour_model
from fleet.models.layout import parse_ascii
from fleet.supervision.detours import supervise_with_detours
from fleet.supervision.isupcon import isupcon
from fleet.supervision.monolithic import included_in, monolithic_supervisor
from fleet.supervision.verify import verify_supervisor
from fleet.types import Task
from tests.conftest import movingai_file
from tests.oracle import agrees_with_libfaudes
from tests.strategies import head_on, instances

PRODUCT_LIMIT = 30_000
"""Largest product of model sizes handed to libFAUDES (about a second at most per example)."""


def _mixed_models(lay, tasks, slacks):
    """Each robot a shortest-path model (slack None) or a detour model with its slack."""
    try:
        return [
            build_model(lay, t) if k is None else build_detour_model(lay, t, slack=k)
            for t, k in zip(tasks, slacks, strict=False)
        ]
    except FleetError:
        assume(False)
        raise


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(
    st.one_of(
        instances(on_grid_weight=3, access=("above-below", "adjacent")),
        # MAPF-like: every robot on the grid, starts and goals anywhere (most cores and verdicts)
        instances(anywhere=True, on_grid_weight=20, access=("adjacent",)),
        head_on(),  # robots facing each other in a lane: verdicts of the core search
    ),
    st.lists(st.one_of(st.none(), st.integers(0, 8)), min_size=3, max_size=3),
)
def test_detour_models_agree_with_libfaudes(inst, slacks):
    lay, tasks = inst
    models = _mixed_models(lay, tasks, slacks)
    if len(models) > 2 and math.prod(m.num_states for m in models) > PRODUCT_LIMIT:
        models = models[:2]  # large detour models: keep the pair (libFAUDES grows with the product)
    assume(math.prod(m.num_states for m in models) <= PRODUCT_LIMIT)
    for m in models:  # every event has one target: a plan's event is one move
        for out in m.succ:
            assert len({e for e, _ in out}) == len(out), m.robot
    agrees_with_libfaudes(models, lay)
    event("with detours" if any(k for k in slacks[: len(models)] if k) else "shortest paths only")

def test_detour_model_delivers_at_its_goal_only():
    """A detour through the goal cell would give the goal two 'south' events (the bug of issue 14):
    at its goal the robot's one event is the delivery."""
    lay = parse_ascii(["....", "....", "...."])
    lay = type(lay)(lay.rows, lay.cols, lay.kinds, None, None, access="adjacent")
    m = build_detour_model(lay, Task(1, 2, 6, position=2), slack=8)
    goal_states = [s for s in range(m.num_states) if m.cells[s] == 6 and m.phases[s] == 3]
    assert goal_states
    for s in goal_states:
        assert [m.cells[t] for _, t in m.succ[s]] == [m.delivery]


def test_verifier_rejects_a_nondeterministic_model():
    lay = parse_ascii(["...", "...", "..."])
    (m,) = build_models(lay, [Task(1, 2, 8)])
    sup = isupcon([m])
    assert verify_supervisor(sup, layout=lay).ok
    # Give the start cell a second target for its first event: the verifier must notice.
    s = m.initial
    (e, t), *_ = m.succ[s]
    bad = dataclasses.replace(m, **split_moves(
        [out + ((e, m.marked),) if k == s else out for k, out in enumerate(m.succ)]))
    sup_bad = type(sup).from_plan([bad], sup.initial, sup.plan, sup.rounds)
    problems = verify_supervisor(sup_bad, layout=lay).problems
    assert any("nondeterministic" in p for p in problems), problems


@pytest.mark.parametrize("slack", [4, 8])
def test_detour_models_of_a_head_on_pair(slack):
    """Two robots head-on in a corridor with a side loop: shortest paths are proven infeasible,
    detours pass, and the supervisor passes the verifier and libFAUDES."""
    lay = parse_ascii(["......", ".#..#.", "......"])
    lay = type(lay)(lay.rows, lay.cols, lay.kinds, None, None, access="adjacent")
    tasks = [Task(1, 13, 18, position=13), Task(2, 18, 13, position=18)]
    with pytest.raises(NoSupervisorError):
        isupcon(build_models(lay, tasks))
    models = [build_detour_model(lay, t, slack=slack) for t in tasks]
    sup = isupcon(models)
    assert verify_supervisor(sup, layout=lay).ok
    assert included_in(sup, monolithic_supervisor(models))


def _sound_or_proven(n: int, scen: str) -> None:
    """The issue's reproduction: robots on their start cells, the robots of each uncertified core
    given detours +4, then +8 (as the controller escalates)."""
    lay = read_map(movingai_file("warehouse-10-20-10-2-1.map"))
    tasks = scen_tasks(lay, read_scen(movingai_file(scen)), n, on_grid=True)
    try:
        res = supervise_with_detours(lay, tasks)
    except NoSupervisorError as exc:  # a verdict of the exhaustive core search is a proof
        assert exc.robots
        return
    assert res.slack, "this instance needs detours: it no longer exercises them"
    rep = verify_supervisor(res.supervisor, layout=lay)
    assert rep.ok, rep.problems


def test_issue_14_reproduction_200_robots():
    _sound_or_proven(200, "warehouse-10-20-10-2-1-random-3.scen")


@pytest.mark.slow
@pytest.mark.parametrize("scen", ["warehouse-10-20-10-2-1-random-1.scen",
                                  "warehouse-10-20-10-2-1-random-3.scen"])
def test_issue_14_reproduction_500_robots(scen):
    _sound_or_proven(500, scen)


def _same_model(a, b):
    return (a.cells, list(a.succ), a.remaining, a.phases, a.initial, a.marked) == (
        b.cells, list(b.succ), b.remaining, b.phases, b.initial, b.marked)


def _build_or_error(*args, **kw):
    try:
        return build_detour_model(*args, **kw)
    except FleetError as exc:
        return type(exc), str(exc)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(instances(on_grid_weight=3, access=("above-below", "adjacent"), rows=(3, 7), cols=(2, 7),
                 robots=(1, 1)),
       st.integers(0, 8), st.sampled_from([0, 1, 3, 5, 7]), st.data())
def test_detour_models_explore_only_what_they_keep(monkeypatch, inst, slack, heading, data):
    """The detour graph explored within a lower bound of the walks kept (grid distances) gives
    the very model that exploring all of it gives (a bound of 0: every node is explored)."""
    lay, (task,) = inst
    blocked = data.draw(st.sets(st.sampled_from(lay.aisle_cells()), max_size=2)) - {
        task.start, task.goal, task.position, task.item}
    pruned = _build_or_error(lay, task, blocked=blocked, slack=slack, heading=heading)
    import fleet.models.detour as detour
    with monkeypatch.context() as mp:
        mp.setattr(detour, "_detour_lower_bound", lambda *a: (lambda x: 0.0))
        full = _build_or_error(lay, task, blocked=blocked, slack=slack, heading=heading)
    if isinstance(full, tuple) or isinstance(pruned, tuple):
        assert pruned == full
        event("no model")
    else:
        assert _same_model(pruned, full)
        event("model")


@pytest.mark.parametrize("seed", range(3))
def test_detour_models_on_the_movingai_map_explore_only_what_they_keep(monkeypatch, seed):
    """The same on the large map, for robots on their way with boxes about (where the bound
    saves most: the whole map's graph against the walks near the shortest)."""
    import random

    import fleet.models.detour as detour
    lay = read_map(movingai_file("warehouse-10-20-10-2-1.map"))
    rng = random.Random(seed)
    aisles = lay.aisle_cells()
    done = 0
    for _ in range(40):  # (bounded: a draw may be a task with no model)
        if done == 4:
            break
        start, goal, here = rng.sample(aisles, 3)
        task = Task(1, start, goal, position=here)
        blocked = set(rng.sample(aisles, 3)) - {start, goal, here}
        kw = dict(blocked=blocked, slack=rng.choice([2, 8]), heading=rng.choice([0, 1, 3, 5, 7]))
        pruned = _build_or_error(lay, task, **kw)
        with monkeypatch.context() as mp:
            mp.setattr(detour, "_detour_lower_bound", lambda *a: (lambda x: 0.0))
            full = _build_or_error(lay, task, **kw)
        if isinstance(pruned, tuple) or isinstance(full, tuple):
            assert pruned == full
            continue
        assert _same_model(pruned, full)
        done += 1
    assert done == 4, "too few of the drawn tasks have a detour model"
