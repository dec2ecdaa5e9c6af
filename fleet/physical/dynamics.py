"""Point-mass robots under state feedback ``u = F (x* - x)`` (paper 3.2).

Each robot obeys ``dx/dt = u``, ``u = F (x* - x)`` with ``F = diag(fx, fy)`` positive, and stops
(reports) when ``|x - x*| < d``. Without input limits this linear system has the closed form

    x(t) = x* + exp(-F t) (x0 - x*)

and the time to meet the stop condition solves ``|exp(-F t) e0| = d``: ``ln(|e0| / d) / f`` for
``F = f I``, and a monotone scalar equation (solved by bracketed Newton iteration to machine
precision) for distinct gains. With input saturation ``|u| <= u_max`` (Euclidean norm, the robot
keeps its heading) there is no closed form; :func:`integrate` advances all robots together as numpy
arrays with classical Runge-Kutta steps and locates the stop crossing by log-linear
interpolation within the step. The tests
check the two against each other where both apply.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fleet.errors import ScenarioError

__all__ = ["SAFE_SEPARATION", "PointMass", "closed_form", "stop_time", "integrate"]

SAFE_SEPARATION = 0.5
"""The smallest distance (in cells) two robots on the plane may come to each other: what the
trajectory checker calls a collision, and what the rounds policy keeps when a follower starts
with its leader."""


@dataclass(frozen=True)
class PointMass:
    """Dynamics parameters: diagonal gain, stop distance and optional input bound.

    >>> pm = PointMass()
    >>> round(stop_time(pm, np.array([1.0, 0.0])), 6)  # ln(1 / 0.1)
    2.302585
    """

    gain: tuple[float, float] = (1.0, 1.0)
    stop_distance: float = 0.1
    u_max: float | None = None

    def __post_init__(self) -> None:
        if min(self.gain) <= 0:
            raise ScenarioError(f"dynamics gain {self.gain} must be positive")
        if not self.stop_distance > 0:
            raise ScenarioError(f"stop distance {self.stop_distance} must be positive")
        if self.u_max is not None and not self.u_max > 0:
            raise ScenarioError(f"input bound u_max {self.u_max} must be positive")

    @property
    def F(self) -> np.ndarray:
        return np.array(self.gain, dtype=float)


def closed_form(pm: PointMass, x0: np.ndarray, target: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Positions at times ``t`` (unsaturated). ``x0``, ``target``: ``(..., 2)``; ``t`` broadcasts."""
    t_arr = np.asarray(t, dtype=float)[..., None]
    return target + np.exp(-pm.F * t_arr) * (x0 - target)


def stop_time(pm: PointMass, e0: np.ndarray) -> float:
    """Exact time at which ``|exp(-F t) e0|`` falls to the stop distance (0 if already inside)."""
    d = pm.stop_distance
    e0 = np.asarray(e0, dtype=float)
    norm0 = float(np.hypot(e0[0], e0[1]))
    if norm0 <= d:
        return 0.0
    fx, fy = pm.gain
    if fx == fy:
        return math.log(norm0 / d) / fx
    # g(t) = |e(t)|^2 - d^2 decreases strictly; bracket between the slow and the fast rate.
    lo, hi = math.log(norm0 / d) / max(fx, fy), math.log(norm0 / d) / min(fx, fy)
    a, b = e0[0] ** 2, e0[1] ** 2

    def g(t: float) -> float:
        return a * math.exp(-2 * fx * t) + b * math.exp(-2 * fy * t) - d * d

    t = 0.5 * (lo + hi)
    for _ in range(100):
        val = g(t)
        if val > 0:
            lo = t
        else:
            hi = t
        deriv = -2 * fx * a * math.exp(-2 * fx * t) - 2 * fy * b * math.exp(-2 * fy * t)
        nt = t - val / deriv if deriv != 0 else 0.5 * (lo + hi)
        t = nt if lo < nt < hi else 0.5 * (lo + hi)
        if hi - lo < 1e-13 * max(1.0, hi):
            break
    return t


def _velocity(pm: PointMass, x: np.ndarray, target: np.ndarray) -> np.ndarray:
    u = pm.F * (target - x)
    if pm.u_max is not None:
        speed = np.hypot(u[..., 0], u[..., 1])[..., None]
        scale = np.minimum(1.0, pm.u_max / np.maximum(speed, 1e-300))
        u = u * scale
    return u


def integrate(
    pm: PointMass,
    x0: np.ndarray,
    target: np.ndarray,
    *,
    dt: float = 0.01,
    t_max: float = 1e4,
    speed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drive all robots to their targets numerically until each meets the stop condition.

    Parameters
    ----------
    x0, target
        ``(n, 2)`` start and waypoint positions.
    dt
        Runge-Kutta step.
    speed
        Optional per-robot speed factors (scale the velocity, as a slower or faster robot).

    Returns
    -------
    times, positions, stops
        Sample times ``(k,)``, positions ``(k, n, 2)`` (a robot freezes once stopped, as the
        controller is switched off), and each robot's stop time ``(n,)`` (interpolated).
    """
    x = np.array(x0, dtype=float)
    tgt = np.asarray(target, dtype=float)
    n = x.shape[0]
    k = np.ones((n, 1)) if speed is None else np.asarray(speed, dtype=float).reshape(n, 1)
    stops = np.full(n, np.nan)
    active = np.hypot(*(x - tgt).T) >= pm.stop_distance
    stops[~active] = 0.0
    times, traj = [0.0], [x.copy()]
    t = 0.0
    while active.any():
        if t > t_max:
            raise ScenarioError(f"robots {np.flatnonzero(active).tolist()} did not stop by t={t_max}")

        def f(y: np.ndarray) -> np.ndarray:
            return k * _velocity(pm, y, tgt)

        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        nx = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        nx[~active] = x[~active]
        before = np.hypot(*(x - tgt).T)
        after = np.hypot(*(nx - tgt).T)
        crossed = active & (after < pm.stop_distance)
        if crossed.any():
            # The error decays about exponentially within a step: interpolate in log space.
            b, a = before[crossed], np.maximum(after[crossed], 1e-300)
            frac = np.log(b / pm.stop_distance) / np.log(b / a)
            stops[crossed] = t + frac * dt
            nx[crossed] = x[crossed] + frac[:, None] * (nx[crossed] - x[crossed])
            active &= ~crossed
        x = nx
        t += dt
        times.append(t)
        traj.append(x.copy())
    return np.array(times), np.array(traj), stops
