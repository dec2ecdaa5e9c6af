"""fleet capacity: the smallest value meeting targets with 95 % confidence, and the knee."""

from __future__ import annotations

import json
import math
import sqlite3
import statistics

import pandas as pd
from hypothesis import given
from hypothesis import strategies as st
from scipy.stats import t as student_t

from analysis.capacity import CapacityPoint, knee, smallest_meeting
from cli import main


def _pt(x, y, lo=None, lat=0.0, lat_hi=0.0):
    return CapacityPoint(x, 3, y, y if lo is None else lo, y, lat, lat_hi)


@given(st.floats(0.1, 100), st.floats(-50, 50))
def test_a_straight_line_has_no_knee(slope, icpt):
    assert knee([_pt(x, icpt + slope * x) for x in (1, 2, 3, 4, 5)]) is None


def test_the_knee_is_where_a_saturating_curve_bends():
    # y = min(x, 20) * 100: rises to 20, then flat: the knee is at 20.
    pts = [_pt(x, min(x, 20) * 100.0) for x in range(5, 51, 5)]
    assert knee(pts).value == 20
    assert knee(pts[:2]) is None


def test_smallest_meeting_uses_the_confidence_bounds():
    pts = [_pt(5, 900, lo=850, lat=140, lat_hi=150), _pt(10, 1100, lo=990, lat=100, lat_hi=130),
           _pt(15, 1200, lo=1150, lat=90, lat_hi=110)]
    assert smallest_meeting(pts, 1000, None).value == 15  # 10's mean passes, its bound not
    assert smallest_meeting(pts, 800, 120).value == 15  # 5's latency bound is 150
    assert smallest_meeting(pts, 800, 130).value == 10
    assert smallest_meeting(pts, 800, None).value == 5
    assert smallest_meeting(pts, 5000, None) is None


def test_fleet_capacity_end_to_end(tmp_path, capsys):
    out = tmp_path / "cap"
    args = ["capacity", "baseline_day", "--runs", "3", "--sweep", "world.fleet=2,4,8",
            "--set", "world.horizon=600", "--set", "world.arrival_rate=2000",
            "--set", "world.box_rate=0", "--set", "world.failure_rate=0",
            "--throughput", "300", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    table = pd.read_csv(out / "capacity.csv")
    assert list(table["world.fleet"]) == [2, 4, 8]
    for col in table.columns:
        assert pd.api.types.is_numeric_dtype(table[col]) or pd.api.types.is_bool_dtype(
            table[col]), col
    # The lower bounds recomputed from the stored runs.
    db = sqlite3.connect(out / "runs.sqlite")
    by: dict[int, list[float]] = {}
    for sw, tot in db.execute("SELECT sweep, totals FROM runs"):
        by.setdefault(int(sw), []).append(json.loads(tot)["throughput_per_hour"])
    db.close()
    want = None
    for v in sorted(by):
        xs = by[v]
        low = statistics.fmean(xs) - student_t.ppf(0.95, len(xs) - 1) * statistics.stdev(
            xs) / math.sqrt(len(xs))
        row = table[table["world.fleet"] == v].iloc[0]
        assert math.isclose(row["95% lower (/h)"], low, abs_tol=1e-3)
        if want is None and low >= 300:
            want = v
    if want is None:
        assert "no value tried meets the targets" in text
    else:
        assert f"smallest world.fleet meeting the targets with 95% confidence: {want}" in text
    assert (out / "capacity.png").read_bytes()[:4] == b"\x89PNG"


def test_fleet_capacity_needs_a_sweep(tmp_path, capsys):
    assert main(["capacity", "baseline_day", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--sweep" in err
    assert not (tmp_path / "x").exists()
    assert main(["capacity", "baseline_day", "--sweep", "world.fleet=2", "--throughput",
                 "-5"]) == 2


def test_one_run_gives_no_bound_and_undelivered_orders_count_as_late():
    from analysis.capacity import _bounds, _percentile

    assert _bounds([500.0]) == (500.0, -math.inf, math.inf)
    assert smallest_meeting([CapacityPoint(5, 1, 500.0, -math.inf, math.inf, 10.0, math.inf)],
                            100, None) is None
    # 3 delivered of 5: the median is the third fastest, the p95 is among the undelivered.
    lat = [10.0, 20.0, 30.0, math.inf, math.inf]
    assert _percentile(lat, 50) == 30.0 and _percentile(lat, 95) == math.inf
    assert _percentile([], 50) == math.inf


def test_capacity_refuses_a_text_sweep_before_running(tmp_path, capsys):
    out = tmp_path / "cap"
    assert main(["capacity", "baseline_day", "--sweep", "world.policy=rounds,dependency",
                 "--out", str(out)]) == 2
    assert "capacity needs numbers" in capsys.readouterr().err and not out.exists()


def test_a_run_s_latency_with_a_target_counts_late_orders_exactly():
    from analysis.capacity import _run_latency

    # Horizon 100, target 30: orders arriving after 70 are left out (their outcome unknown);
    # of the others one was not delivered (it waited over 30 for sure).
    orders = [(0.0, 10.0), (10.0, 20.0), (20.0, 25.0), (60.0, None), (80.0, None), (90.0, 5.0)]
    assert _run_latency(orders, 100.0, 50, 30.0) == 22.5  # of 10, 20, 25, inf
    assert _run_latency(orders, 100.0, 95, 30.0) == math.inf
    # No target: the undelivered at their wait so far (40 and 20).
    assert _run_latency(orders, 100.0, 50, None) == 20.0
