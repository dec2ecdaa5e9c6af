"""fleet compare: batches paired by seed, differences and their significance recomputed here."""

from __future__ import annotations

import csv
import json
import math
import sqlite3
import statistics

import pytest
from scipy.stats import t as student_t

from analysis.compare import compare_batches, paired
from cli import main

BUSY = ["--set", "world.horizon=900", "--set", "world.arrival_rate=900", "--set",
        "world.box_rate=0", "--set", "world.failure_rate=0"]


@pytest.fixture(scope="module")
def batches(tmp_path_factory):
    root = tmp_path_factory.mktemp("cmp")
    out = {}
    for name, fleet, seed in (("few", 3, 0), ("many", 12, 0), ("later", 12, 50)):
        out[name] = root / name
        assert main(["montecarlo", "baseline_day", "--runs", "4", "--seed", str(seed),
                     "--out", str(out[name]), "--set", f"world.fleet={fleet}", *BUSY]) == 0
    return out


def _throughput(folder):
    db = sqlite3.connect(folder / "runs.sqlite")
    got = {seed: json.loads(t)["throughput_per_hour"]
           for seed, t in db.execute("SELECT seed, totals FROM runs")}
    db.close()
    return got


def test_a_larger_fleet_delivers_significantly_more_on_the_same_days(batches, capsys):
    key, rows = compare_batches([batches["few"], batches["many"]])
    assert key == "scenario"
    thr = next(c for c in rows if c.metric == "throughput_per_hour")
    a, b = _throughput(batches["few"]), _throughput(batches["many"])
    diffs = [b[s] - a[s] for s in sorted(a)]
    mean, sd, n = statistics.fmean(diffs), statistics.stdev(diffs), len(diffs)
    assert thr.pairs == n == 4 and math.isclose(thr.difference, mean)
    assert math.isclose(thr.ci95, student_t.ppf(0.975, n - 1) * sd / math.sqrt(n))
    tstat = mean / (sd / math.sqrt(n))
    assert math.isclose(thr.p_value, 2 * student_t.sf(abs(tstat), n - 1), rel_tol=1e-9)
    assert thr.difference > 0 and thr.significant
    capsys.readouterr()
    csv_path = batches["few"].parent / "cmp.csv"
    assert main(["compare", str(batches["few"]), str(batches["many"]), "--csv",
                 str(csv_path)]) == 0
    assert "throughput (/h)" in capsys.readouterr().out
    with open(csv_path, newline="") as f:
        first = next(csv.DictReader(f))
    assert first["metric"] == "throughput_per_hour" and first["significant"] == "True"
    assert math.isclose(float(first["difference (this - first)"]), mean, rel_tol=1e-6)


def test_a_batch_against_itself_differs_nowhere(batches):
    _, rows = compare_batches([batches["many"], batches["many"]])
    assert rows and all(c.difference == 0 and not c.significant for c in rows)


def test_batches_without_common_seeds_are_refused_in_one_line(batches, capsys):
    assert main(["compare", str(batches["few"]), str(batches["later"])]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no run with the same sweep value and seed" in err
    assert main(["compare", str(batches["few"])]) == 2
    assert main(["compare", str(batches["few"]), str(batches["few"].parent)]) == 2


def test_paired_small_cases():
    assert math.isnan(paired([], [])[0])
    d, h, p = paired([1.0], [3.0])
    assert d == 2.0 and math.isnan(h) and math.isnan(p)
    assert paired([1.0, 2.0], [2.0, 3.0]) == (1.0, 0.0, 0.0)  # every pair differs by 1
    # The same values summed in another order differ by rounding only: no difference at all
    # (the t-test of differences of 1e-15 had given p = 0.5).
    a, b = 0.1 + 0.2, 0.3
    assert a != b and paired([a, 24.0], [b, 24.0]) == (0.0, 0.0, 1.0)


def test_sweep_values_pair_by_value():
    from analysis.compare import _same

    assert _same("200") == _same("200.0") == _same("2e2") and _same("rounds") == "rounds"
