"""Point-mass dynamics: closed form, exact stop time, and the integrator checked against both."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.errors import ScenarioError
from fleet.physical.dynamics import PointMass, closed_form, integrate, stop_time


def test_case_study_unit_move():
    pm = PointMass()  # F = I, d = 0.1
    assert stop_time(pm, np.array([1.0, 0.0])) == pytest.approx(math.log(10.0))
    x = closed_form(pm, np.array([0.0, 0.0]), np.array([1.0, 0.0]), math.log(10.0))
    assert np.linalg.norm(x - [1.0, 0.0]) == pytest.approx(0.1)


@settings(max_examples=100, deadline=None)
@given(
    st.floats(0.2, 3.0), st.floats(0.2, 3.0), st.floats(-2, 2), st.floats(-2, 2), st.floats(0.05, 0.3)
)
def test_stop_time_meets_the_stop_condition_exactly(fx, fy, ex, ey, d):
    pm = PointMass((fx, fy), d)
    e0 = np.array([ex, ey])
    t = stop_time(pm, e0)
    err = np.exp(-pm.F * t) * e0
    norm0 = np.linalg.norm(e0)
    if norm0 <= d * (1 + 1e-12):
        assert t <= 1e-9  # already inside (up to rounding at the boundary)
    else:
        assert np.linalg.norm(err) == pytest.approx(d, rel=1e-9)
        if t > 1e-6:  # strictly outside just before: the first time, not a later one
            assert np.linalg.norm(np.exp(-pm.F * (t * 0.999)) * e0) > d


def test_integrator_agrees_with_closed_form():
    pm = PointMass((1.0, 2.0), 0.1)
    x0 = np.array([[0.0, 0.0], [3.0, 1.0], [1.0, 1.0]])
    tgt = np.array([[1.0, 0.0], [3.0, 2.0], [0.0, 1.0]])
    times, traj, stops = integrate(pm, x0, tgt, dt=0.005)
    for i in range(3):
        assert stops[i] == pytest.approx(stop_time(pm, x0[i] - tgt[i]), abs=1e-6)
        k = int(0.5 * stops[i] / 0.005)
        exact = closed_form(pm, x0[i], tgt[i], times[k])
        assert np.allclose(traj[k, i], exact, atol=1e-8)


def test_saturation_is_slower_and_bounded():
    free = PointMass()
    sat = PointMass(u_max=0.5)
    x0, tgt = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
    _, traj, stops = integrate(sat, x0, tgt, dt=0.001)
    assert stops[0] > stop_time(free, x0[0] - tgt[0])
    speeds = np.linalg.norm(np.diff(traj[:, 0], axis=0), axis=1) / 0.001
    assert speeds.max() <= 0.5 + 1e-9
    # Saturated for |e| > 0.5: constant speed 0.5 over the first half cell, then exponential.
    assert stops[0] == pytest.approx(1.0 + math.log(0.5 / 0.1), abs=2e-3)


def test_speed_factors_scale_time():
    pm = PointMass()
    x0, tgt = np.zeros((2, 2)), np.array([[1.0, 0.0], [1.0, 0.0]])
    _, _, stops = integrate(pm, x0, tgt, speed=np.array([1.0, 0.5]), dt=0.001)
    assert stops[1] == pytest.approx(2 * stops[0], rel=1e-3)


def test_bad_parameters():
    with pytest.raises(ScenarioError, match="gain"):
        PointMass((0.0, 1.0))
    with pytest.raises(ScenarioError, match="u_max"):
        PointMass(u_max=-1.0)
