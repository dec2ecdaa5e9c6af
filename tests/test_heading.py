"""Robots rerouted by a change keep going forward (issue: detours that never reverse): a model
built for a robot on its way does not start by reversing it unless it faces a dead end, and the
only other reversals are robots backing off to let others pass."""

from __future__ import annotations

import dataclasses
import random

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.errors import FleetError, UnreachableError
from fleet.models.automaton import build_model, without_reversing
from fleet.models.detour import build_detour_model
from fleet.models.layout import parse_ascii
from fleet.operations.records import OrderStatus
from fleet.operations.run import run_scenario
from fleet.types import Task
from tests.strategies import instances

CASE = load_scenario(SCENARIO_DIR / "case_study.yaml")
EAST, WEST = 3, 7


def test_a_detour_model_with_a_heading_does_not_start_backwards():
    lay = parse_ascii(["....", ".#..", "...."])  # a loop round the wall in cell 6
    task = Task(1, 1, 9, position=2)  # on its way east in cell 2; goal 9 is west of it
    free = build_detour_model(lay, task, slack=0)
    assert {e % 10 for e, _ in free.succ[free.initial]} == {WEST}  # shortest: straight back
    fwd = build_detour_model(lay, task, slack=0, heading=EAST)
    assert WEST not in {e % 10 for e, _ in fwd.succ[fwd.initial]}
    assert fwd.trip_length() > free.trip_length()  # round the loop instead
    corridor = parse_ascii(["...."], start_cells=[1], goal_cells=[1])
    with pytest.raises(UnreachableError):  # facing the end of a corridor: no way forward
        build_detour_model(corridor, Task(1, 1, 1, position=3), slack=4, heading=EAST)


def _forced(sc, r, cells, k, boxes):
    """Whether robot ``r``, having moved ``cells[k-1] -> cells[k]``, had no way on to its goal
    that does not reverse (boxes known then blocked): an independent rebuild of its task."""
    task = next(t for b in sc.batches for t in b.tasks if t.robot == r)
    picked = task.item is not None and task.item in cells[:k + 1]
    here, before = cells[k], cells[k - 1]
    heading = next(d for i, d in enumerate((1, 3, 5, 7))
                   if int(sc.layout.neighbour_table[i, before]) == here)
    try:
        build_detour_model(sc.layout, dataclasses.replace(task, position=here, carrying=picked),
                           blocked=boxes, slack=0, heading=heading)
    except UnreachableError:
        return True
    return False


def _check_box_run(cell, at, check):
    ev = dataclasses.replace(CASE.events[0], at=at, target=cell)
    sc = dataclasses.replace(CASE, events=[ev])
    res = run_scenario(sc, check=check)
    s = res.summary()
    if check:
        assert (s["collisions"], s["deadlocks"]) == (0, 0)
    assert all(o.status in (OrderStatus.DELIVERED, OrderStatus.IMPOSSIBLE)
               for o in res.orders.values())
    backed = {r for rc in res.recomputations for r in rc.backed_off}
    moves: dict[int, list] = {}
    for mv in sorted(res.moves, key=lambda m: m.command):
        moves.setdefault(mv.robot, []).append(mv)
    for r, mvs in moves.items():
        cells = [mv.dst for mv in mvs]
        for k in range(2, len(cells)):
            if cells[k] == cells[k - 2] and 0 < cells[k] < sc.layout.delivery:
                known = [b["cell"] for b in res.boxes
                         if b.get("detected") is not None and b["detected"] <= mvs[k].command]
                assert r in backed or _forced(sc, r, cells, k - 1, known), (
                    f"robot {r} reversed at {cells[k - 1]} (box on {cell} at {at:.1f})")


def _placements(n, seed):
    lay = CASE.layout
    rng = random.Random(seed)
    inner = [c for c in range(lay.cols + 1, lay.size - lay.cols + 1) if lay.is_aisle(c)]
    return [(rng.choice(inner), rng.uniform(40.0, 120.0)) for _ in range(n)]


def test_after_100_random_boxes_robots_reverse_only_when_they_must():
    """The case study with its box on 100 random aisle cells at random times (about 10 s)."""
    for cell, at in _placements(100, 2):
        _check_box_run(cell, at, check=True)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(instances(anywhere=True, on_grid_weight=5, robots=(1, 1), access=("adjacent",)),
       st.sampled_from([1, 3, 5, 7]))
def test_without_reversing_is_the_forward_detour_model(inst, heading):
    """Where some shortest path goes on forward, dropping the reversing first moves of the
    shortest-path model gives the language of the detour builder with slack 0 and that heading
    (the builder, which never reverses anywhere, is the oracle)."""
    lay, tasks = inst
    task = tasks[0]
    if task.position is None or task.item is not None:
        return
    try:
        m = build_model(lay, task)
    except FleetError:
        return
    try:
        fwd = without_reversing(m, heading)
    except UnreachableError:
        event("every shortest path reverses")
        return
    event("unchanged" if fwd is m else "first moves dropped")
    ref = build_detour_model(lay, task, slack=0, heading=heading)
    assert _words(fwd, fwd.initial) == _words(ref, ref.initial)


def _words(m, q):
    """The event strings from state ``q`` to the marked state."""
    if q == m.marked:
        return {()}
    return {(e,) + w for e, t in m.succ[q] for w in _words(m, t)}
