"""Summary statistics shared by the world's totals, Monte Carlo batches and the reports."""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["percentile", "mean_ci", "t_half_width"]


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (0-100) by linear interpolation; ``nan`` for no values.

    >>> percentile([1.0, 2.0, 3.0, 4.0], 50)
    2.5
    """
    if not values:
        return math.nan
    xs = sorted(values)
    pos = (len(xs) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student t; ``nan`` for one
    value: one run gives no interval).

    >>> mean_ci([1.0, 2.0, 3.0])[0]
    2.0
    """
    xs = [v for v in values if v is not None and not math.isnan(v)]
    if not xs:
        return math.nan, math.nan
    if len(xs) == 1:
        return xs[0], math.nan
    return statistics.fmean(xs), float(t_half_width(statistics.stdev(xs), len(xs)))


def t_half_width(sd: Any, n: Any, *, level: float = 0.95, sides: int = 2) -> Any:
    """Half-width of the Student t confidence interval of a mean: ``t * sd / sqrt(n)`` at
    confidence ``level``, two-sided (``sides=2``) or one-sided (``sides=1``); element-wise over
    numpy arrays of standard deviations ``sd`` and run counts ``n`` (each at least 2).

    >>> round(float(t_half_width(1.0, 4)), 4), round(float(t_half_width(1.0, 4, sides=1)), 4)
    (1.5912, 1.1767)
    """
    if sides not in (1, 2) or not 0.0 < level < 1.0:
        raise ValueError(f"t_half_width: sides {sides!r} must be 1 or 2 and level {level!r} "
                         "between 0 and 1")
    from scipy.stats import t

    q = 1.0 - (1.0 - level) / sides
    return t.ppf(q, np.asarray(n) - 1) * np.asarray(sd) / np.sqrt(n)
