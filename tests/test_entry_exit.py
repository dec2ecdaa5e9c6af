"""Entry and exit on maps without a start row and a goal row: lifts at interior cells."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fleet.models.batch import build_models
from fleet.models.layout import Layout, parse_ascii
from fleet.physical.dynamics import PointMass
from fleet.physical.executor import execute, has_lift
from fleet.physical.trajectory import check_trajectories
from fleet.supervision.isupcon import isupcon
from fleet.types import Task


def _open(rows: int, cols: int) -> Layout:
    g = parse_ascii(["." * cols] * rows)
    return Layout(g.rows, g.cols, g.kinds, None, None, access="adjacent")


@pytest.mark.parametrize("policy", ["rounds", "dependency"])
def test_entry_below_a_standing_robot_and_exit_above_one(policy):
    """Robot 2 enters at 5, under robot 1 standing on 2; robot 3 leaves at 5 above robot 4 on 8.
    From the waiting area "above the start" robot 2 would cross cell 2, and leaving "below the
    goal" robot 3 would cross cell 8."""
    lay = _open(3, 3)
    tasks = [Task(1, 2, 3, position=2), Task(2, 5, 6), Task(3, 4, 5, position=4),
             Task(4, 8, 9, position=8)]
    models = build_models(lay, tasks)
    assert has_lift(lay, models[1], 0) and not has_lift(lay, models[0], 0)
    assert has_lift(lay, models[2], lay.delivery) and not has_lift(lay, models[3], lay.delivery)
    sup = isupcon(models)
    ex = execute(sup, lay, PointMass(), policy=policy)
    entry = next(mv for mv in ex.moves if mv.robot == 2 and mv.src == 0)
    assert entry.x0 == entry.x1 == lay.centre(5) and entry.duration > 0
    rep = check_trajectories(ex.moves, PointMass(), [1, 2, 3, 4], t_end=ex.end_time,
                             delivery=lay.delivery, cols=lay.cols,
                             initial={t.robot: lay.centre(t.position) for t in tasks if t.position},
                             initial_cells={t.robot: t.position for t in tasks if t.position})
    assert rep.collisions == 0 and rep.cell_order_violations == 0
    assert rep.min_separation >= 0.8


@settings(deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_entry_and_exit_anywhere_keep_robots_apart(data):
    """Random trips with starts and goals anywhere on an open grid, robots entering from the
    waiting area: the trajectory checker finds every pair at least 1 - 2d apart, or, where a
    follower starts with its leader at a turn, 1/sqrt(2) - 2d (fleet.physical.executor.can_follow)."""
    rows, cols = data.draw(st.integers(3, 5)), data.draw(st.integers(3, 5))
    lay = _open(rows, cols)
    cells = st.integers(1, rows * cols)
    n = data.draw(st.integers(2, 6))
    tasks = [Task(k, data.draw(cells), data.draw(cells)) for k in range(1, n + 1)]
    sup = isupcon(build_models(lay, tasks))
    pm = PointMass()
    for policy in ("rounds", "dependency"):
        ex = execute(sup, lay, pm, policy=policy)
        rep = check_trajectories(ex.moves, pm, list(range(1, n + 1)), t_end=ex.end_time,
                                 delivery=lay.delivery, cols=lay.cols)
        assert rep.collisions == 0 and rep.cell_order_violations == 0, rep.details
        assert rep.min_separation >= math.sqrt(0.5) - 2 * pm.stop_distance - 1e-9
