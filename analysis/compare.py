"""Batches side by side: paired differences with confidence intervals (``fleet compare``).

The world draws its orders, boxes and failures from the run's seed, so two batches run with the
same seeds face the same days (common random numbers): a run of batch B is paired with the run
of batch A that has the same seed and sweep value, and each metric's difference B - A is judged
on those pairs (paired t-test, 95 % interval of the mean difference). Pairing removes the
day-to-day variation that both batches share, so far fewer runs show a real difference than two
independent samples would need. Every batch after the first is compared with the first.
"""

from __future__ import annotations

import json
import math
import sqlite3
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from analysis.store import read_config, sweep_number, sweep_order
from fleet.errors import FleetError
from fleet.operations.stats import mean_ci

__all__ = ["COMPARE_METRICS", "Comparison", "compare_batches", "paired"]

COMPARE_METRICS = (
    ("throughput_per_hour", "throughput (/h)"),
    ("latency_mean", "latency mean (time units)"),
    ("latency_p50", "latency p50 (time units)"),
    ("latency_p95", "latency p95 (time units)"),
    ("utilisation_mean", "utilisation (fraction)"),
    ("unfinished", "unfinished (per run)"),
    ("boxes", "boxes (per run)"),
    ("failures", "failures (per run)"),
    ("collisions", "collisions (per run)"),
    ("deadlocks", "deadlocks (per run)"),
)
"""Run totals compared, with their labels (units in brackets)."""


@dataclass(frozen=True)
class Comparison:
    """One metric at one sweep value: batch ``other`` against the first batch."""

    other: str
    sweep: str
    metric: str
    pairs: int
    base_mean: float
    other_mean: float
    difference: float
    """Mean of the paired differences (other - base)."""
    ci95: float
    """Half-width of the difference's 95 % confidence interval (nan with fewer than 2 pairs)."""
    p_value: float
    """Paired t-test (nan with fewer than 2 pairs; 1 where every difference is 0)."""

    @property
    def significant(self) -> bool:
        """The 95 % interval excludes 0."""
        return not math.isnan(self.p_value) and self.p_value < 0.05


def paired(base: list[float], other: list[float]) -> tuple[float, float, float]:
    """Mean paired difference ``other - base``, its 95 % CI half-width and the paired t-test's
    p-value.

    >>> d, h, p = paired([1.0, 2.0, 3.0], [2.0, 3.0, 4.5])
    >>> round(d, 3), p < 0.05
    (1.167, True)
    """
    from scipy import stats

    # (a difference within float rounding of the values is none: two batches' identical
    # latencies, summed in another order, differed by 1e-15 and got p = 0.5, not 1)
    diffs = [0.0 if abs(b - a) <= 1e-9 * max(1.0, abs(a), abs(b)) else b - a
             for a, b in zip(base, other, strict=True)]
    mean, half = mean_ci(diffs)  # (the interval of the mean difference; nan from one pair)
    if len(diffs) < 2:
        return mean, math.nan, math.nan
    if half == 0:  # every pair differs by the same amount: no spread to test against
        return mean, 0.0, 1.0 if mean == 0 else 0.0
    return mean, half, float(stats.ttest_rel(other, base).pvalue)


def _load(folder: Path) -> tuple[str | None, dict[tuple[str, int], dict[str, Any]]]:
    if not (folder / "runs.sqlite").is_file():
        raise FleetError(f"{folder}: not a fleet montecarlo folder (no runs.sqlite)")
    db = sqlite3.connect(folder / "runs.sqlite")
    try:
        cfg = read_config(db)
        runs = {(_same(str(sw)), int(seed)): json.loads(tot)
                for sw, seed, tot in db.execute("SELECT sweep, seed, totals FROM runs")}
    except (sqlite3.DatabaseError, TypeError, ValueError) as exc:
        raise FleetError(f"{folder}: runs.sqlite is not a fleet montecarlo store ({exc})") from exc
    finally:
        db.close()
    if not isinstance(cfg, dict) or any(not isinstance(t, dict) for t in runs.values()):
        raise FleetError(f"{folder}: runs.sqlite: its records are damaged")
    if not runs:
        raise FleetError(f"{folder}: the batch has no finished runs yet")
    return cfg.get("sweep"), runs


def _same(value: str) -> str:
    """A sweep value as pairing sees it: numbers by value (``200`` and ``200.0`` pair)."""
    n = sweep_number(value)
    return value if n is None else f"{n:g}"


def compare_batches(
    folders: list[Path], unpaired: dict[str, int] | None = None,
) -> tuple[str, list[Comparison]]:
    """Every batch after the first against the first, per sweep value and metric; returns the
    sweep key (``scenario`` without a sweep) and the comparisons; ``unpaired`` (if given) gets,
    per batch, how many of its runs and the first's had no partner. Raises
    :class:`~fleet.errors.FleetError` for a folder that is no batch, batches swept over
    different keys, or a batch with no run paired with the first's."""
    if len(folders) < 2:
        raise FleetError("fleet compare needs at least two batch folders")
    loaded = [_load(Path(f)) for f in folders]
    key, base = loaded[0]
    out: list[Comparison] = []
    for folder, (k, runs) in zip(folders[1:], loaded[1:], strict=True):
        if k != key:
            raise FleetError(f"{folder}: swept over {k or 'nothing'}, the first batch over "
                             f"{key or 'nothing'}: runs cannot be paired")
        common = sorted(set(base) & set(runs))
        if unpaired is not None:
            unpaired[str(folder)] = len(set(base) ^ set(runs))
        if not common:
            raise FleetError(f"{folder}: no run with the same sweep value and seed as a run of "
                             f"{folders[0]}")
        for sw in sweep_order(sorted({s for s, _ in common})):
            keys = [c for c in common if c[0] == sw]
            for metric, _ in COMPARE_METRICS:
                both = [(base[c].get(metric), runs[c].get(metric)) for c in keys]
                pairs = [(float(a), float(b)) for a, b in both
                         if isinstance(a, (int, float)) and isinstance(b, (int, float))]
                if not pairs:
                    continue
                a_s, b_s = [a for a, _ in pairs], [b for _, b in pairs]
                d, h, p = paired(a_s, b_s)
                out.append(Comparison(str(folder), sw, metric, len(pairs), statistics.fmean(a_s),
                                      statistics.fmean(b_s), d, h, p))
    return key or "scenario", out
