"""iSupCon against the monolithic supremal supervisor (libFAUDES) on small random warehouses."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from fleet.automaton import build_models
from fleet.errors import BudgetExceededError, FleetError, NoSupervisorError
from fleet.isupcon import isupcon
from fleet.layout import AISLE, SHELF, WALL, Layout
from fleet.monolithic import included_in, monolithic_supervisor
from fleet.tasks import pickable_items
from fleet.types import Task
from fleet.verify import verify_supervisor


@st.composite
def instances(draw):
    rows = draw(st.integers(3, 5))
    cols = draw(st.integers(2, 5))
    kinds = np.zeros(rows * cols, dtype=np.int8)
    for r in range(1, rows - 1):
        for c in range(cols):
            kinds[r * cols + c] = draw(st.sampled_from([AISLE, AISLE, SHELF, WALL]))
    anywhere = draw(st.booleans())  # MAPF-like: robots cross in every direction
    if anywhere:
        starts = goals = frozenset(i + 1 for i in range(rows * cols) if kinds[i] == AISLE)
    else:
        starts = frozenset(range(1, cols + 1))
        goals = frozenset(range((rows - 1) * cols + 1, rows * cols + 1))
    lay = Layout(rows, cols, kinds, starts, goals)
    aisles = lay.aisle_cells()
    items = pickable_items(lay)
    n = draw(st.integers(2, 3))
    tasks, used = [], set()
    for k in range(1, n + 1):
        item = draw(st.sampled_from(items)) if items and draw(st.booleans()) else None
        on_grid = draw(st.sampled_from([True, True, False]))
        pos = draw(st.sampled_from(aisles)) if on_grid else None
        if pos is not None:
            if pos in used:
                pos = None
            else:
                used.add(pos)
        carrying = item is not None and pos is not None and draw(st.booleans())
        tasks.append(Task(k, draw(st.sampled_from(sorted(starts))), draw(st.sampled_from(sorted(goals))),
                          item=item, position=pos, carrying=carrying))
    return lay, tasks


def _models(lay, tasks):
    try:
        return build_models(lay, tasks)
    except FleetError:
        assume(False)
        raise


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances())
def test_default_mode_agrees_with_libfaudes(inst):
    lay, tasks = inst
    models = _models(lay, tasks)
    mono = monolithic_supervisor(models)
    try:
        sup = isupcon(models)
    except NoSupervisorError as exc:
        event("infeasible")
        assert mono.empty, f"iSupCon says infeasible ({exc}) but libFAUDES found {mono.states} states"
        return
    assert not mono.empty, "iSupCon found a supervisor where libFAUDES's is empty"
    event("feasible, core search" if sup.stats.core else "feasible, certified from the start")
    rep = verify_supervisor(sup, layout=lay)
    assert rep.ok, rep.problems
    assert included_in(sup, mono)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances())
def test_faithful_mode_is_included_in_libfaudes(inst):
    lay, tasks = inst
    models = _models(lay, tasks)
    mono = monolithic_supervisor(models)
    for scope in ("global", "local"):
        try:
            sup = isupcon(models, mode="faithful", d_scope=scope, max_states=50_000)
        except NoSupervisorError as exc:
            # The local reading is exhaustive: its "no supervisor" is a proof.
            if scope == "local":
                assert mono.empty, str(exc)
            continue
        except BudgetExceededError:
            continue
        assert not mono.empty
        assert verify_supervisor(sup, layout=lay).ok
        assert included_in(sup, mono)


def test_libfaudes_is_maximally_permissive(case_layout):
    tasks = [Task(1, 7, 70, 32), Task(2, 3, 64, 12)]
    models = build_models(case_layout, tasks)
    mono = monolithic_supervisor(models)
    sup = isupcon(models)
    assert included_in(sup, mono)
    assert mono.states > sup.num_states  # the monolithic supervisor allows every safe order
    assert mono.plant_states >= mono.states
