"""OR-Tools baselines: validated plans, bound ordering, and CP-SAT against brute force."""

from __future__ import annotations

import itertools
from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cli import main
from fleet.errors import FleetError, NoSupervisorError
from fleet.models.batch import build_models
from fleet.models.layout import AISLE, SHELF, WALL, Layout
from fleet.models.tasks import pickable_items, random_tasks
from fleet.supervision.baselines import (
    lower_bound,
    optimal_makespan,
    prioritized_plan,
    schedule_paths,
)
from fleet.supervision.isupcon import isupcon
from fleet.supervision.retime import plan_paths
from fleet.supervision.verify import verify_supervisor
from fleet.types import Task


def brute_force_makespan(models):
    """Fewest steps by breadth-first search over joint states; a step moves any subset of
    robots one move each, if some order of those moves is collision-free one after another."""
    D = models[0].delivery
    start = tuple(m.initial for m in models)
    goal = tuple(m.marked for m in models)
    dist = {start: 0}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        if s == goal:
            return dist[s]
        options = [[None] + [t for _, t in m.succ[q]] for m, q in zip(models, s, strict=True)]
        for choice in itertools.product(*options):
            movers = [i for i, c in enumerate(choice) if c is not None]
            if not movers:
                continue
            for perm in itertools.permutations(movers):
                cur = list(s)
                ok = True
                for i in perm:
                    c = models[i].cells[choice[i]]
                    if 0 < c < D and any(models[j].cells[cur[j]] == c for j in range(len(cur)) if j != i):
                        ok = False
                        break
                    cur[i] = choice[i]
                if ok:
                    nxt = tuple(cur)
                    if nxt not in dist:
                        dist[nxt] = dist[s] + 1
                        queue.append(nxt)
                    break
    return None


@st.composite
def small_instances(draw):
    rows, cols = draw(st.integers(3, 4)), draw(st.integers(2, 4))
    kinds = np.zeros(rows * cols, dtype=np.int8)
    for r in range(1, rows - 1):
        for c in range(cols):
            kinds[r * cols + c] = draw(st.sampled_from([AISLE, AISLE, SHELF, WALL]))
    lay = Layout(rows, cols, kinds, frozenset(range(1, cols + 1)),
                 frozenset(range((rows - 1) * cols + 1, rows * cols + 1)))
    items = pickable_items(lay)
    tasks = []
    for k in range(1, draw(st.integers(2, 3)) + 1):
        item = draw(st.sampled_from(items)) if items and draw(st.booleans()) else None
        tasks.append(Task(k, draw(st.sampled_from(sorted(lay.start_cells))),
                          draw(st.sampled_from(sorted(lay.goal_cells))), item=item))
    return lay, tasks


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_instances())
def test_cp_sat_optimum_matches_brute_force(inst):
    lay, tasks = inst
    try:
        models = build_models(lay, tasks)
    except FleetError:
        assume(False)
        return
    best = brute_force_makespan(models)
    opt = optimal_makespan(models, time_limit=20)
    assert opt.status == "optimal"
    assert opt.makespan == best
    assert verify_supervisor(opt.supervisor(models), layout=lay).ok
    assert lower_bound(models) <= opt.makespan <= isupcon(models).makespan_rounds


@pytest.mark.parametrize("n", [3, 6, 9])
@pytest.mark.parametrize("seed", range(3))
def test_baselines_are_valid_and_ordered(case_layout, n, seed):
    models = build_models(case_layout, random_tasks(case_layout, n, seed))
    sup = isupcon(models)
    opt = optimal_makespan(models, time_limit=20, hint=sup.round_events(),
                           horizon=sup.makespan_rounds)
    ps = schedule_paths(models, plan_paths(models, sup.plan), time_limit=20,
                        hint_steps=sup.round_events())
    pp = prioritized_plan(models)
    for b in (opt, ps, pp):
        assert b.steps, b
        rep = verify_supervisor(b.supervisor(models), layout=case_layout)
        assert rep.ok, (b.name, rep.problems)
        assert b.supervisor(models).makespan_rounds == b.makespan
    lb = lower_bound(models)
    assert opt.status == "optimal"
    assert lb <= opt.makespan <= min(ps.makespan, pp.makespan, sup.makespan_rounds)
    assert ps.makespan <= sup.makespan_rounds  # iSupCon's own paths, best timing
    try:
        faithful = isupcon(models, mode="faithful", max_states=20_000)
        assert opt.makespan <= faithful.makespan_rounds
    except (NoSupervisorError, FleetError):
        pass


def test_swaps_are_not_steps():
    """Two robots that must cross each other's cells in one aisle cannot swap in one step."""
    from fleet.models.layout import parse_ascii

    lay = parse_ascii(["...", "..."], start_cells=[1, 3], goal_cells=[4, 6])
    models = build_models(lay, [Task(1, 1, 6, position=1), Task(2, 3, 4, position=3)])
    opt = optimal_makespan(models, time_limit=10, horizon=8, hint=[])
    assert opt.status == "optimal" and opt.makespan == brute_force_makespan(models)
    assert verify_supervisor(opt.supervisor(models), layout=lay).ok


def test_fleet_baseline_prints_ratios(capsys):
    assert main(["baseline", "--time-limit", "10"]) == 0
    out = capsys.readouterr().out
    for name in ("iSupCon default", "cp-sat optimum", "path schedule", "prioritized planning",
                 "lower bound"):
        assert name in out
    assert "PLAN FAILED" not in out
    assert main(["baseline", "--time-limit", "0"]) == 2


def test_a_cp_sat_model_too_large_to_build_is_not_built(monkeypatch):
    """Beyond MAX_CPSAT_PAIRS (state, step) pairs the baseline says "too large" at once (one
    robot on a 1000 x 1000 map took minutes to build in `fleet report`); just below it solves."""
    import fleet.supervision.baselines as bl
    from fleet.models.layout import parse_ascii

    lay = parse_ascii(["...", "..."], start_cells=[1, 3], goal_cells=[4, 6])
    models = build_models(lay, [Task(1, 1, 6, position=1), Task(2, 3, 4, position=3)])
    pairs = sum((8 - m.remaining[m.initial] + 1) * m.num_states for m in models)
    monkeypatch.setattr(bl, "MAX_CPSAT_PAIRS", pairs - 1)
    got = optimal_makespan(models, time_limit=10, horizon=8, hint=[])
    assert got.status == "too large" and got.makespan is None and not got.steps
    monkeypatch.setattr(bl, "MAX_CPSAT_PAIRS", pairs)
    assert optimal_makespan(models, time_limit=10, horizon=8, hint=[]).status == "optimal"


def test_prioritized_planning_too_large_to_run_is_not_run(monkeypatch):
    """Beyond MAX_PRIORITIZED_PAIRS the prioritized-planning baseline says "too large" at once;
    at the limit it plans."""
    import fleet.supervision.baselines as bl
    from fleet.models.layout import parse_ascii

    lay = parse_ascii(["...", "..."], start_cells=[1, 3], goal_cells=[4, 6])
    models = build_models(lay, [Task(1, 1, 6, position=1), Task(2, 3, 4, position=3)])
    pairs = sum(m.num_states * m.trip_length() for m in models)
    monkeypatch.setattr(bl, "MAX_PRIORITIZED_PAIRS", pairs - 1)
    got = bl.prioritized_plan(models)
    assert got.status == "too large" and got.makespan is None and not got.steps
    monkeypatch.setattr(bl, "MAX_PRIORITIZED_PAIRS", pairs)
    assert bl.prioritized_plan(models).status != "too large"
