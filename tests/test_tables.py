"""Tables as data: numeric Parquet and CSV columns, the day's time series, the sweep's order."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from cli import main
from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.operations.records import OrderStatus
from fleet.operations.timeseries import SERIES_COLUMNS, day_series
from fleet.operations.world import simulate, world_from_dict

TEXT = {"status", "note", "reason", "cause", "outcome", "kind"}
"""Columns that hold text; every other column of every table must be numeric (or boolean)."""
SHORT = ["--set", "world.horizon=300", "--set", "world.box_rate=20", "--set",
         "world.failure_rate=2"]


def _numeric(df: pd.DataFrame, where: str) -> None:
    for col in df.columns:
        if col in TEXT:
            continue
        assert pd.api.types.is_numeric_dtype(df[col]) or pd.api.types.is_bool_dtype(df[col]), (
            f"{where}: column {col!r} is {df[col].dtype}")


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc") / "batch"
    code = main(["montecarlo", "failure_heavy_day", "--runs", "2", "--out", str(out),
                 "--sweep", "world.fleet=5,10,15", *SHORT])
    assert code == 0
    return out


def test_every_parquet_and_csv_table_of_a_batch_is_numeric(batch):
    for name in ("runs", "orders", "unfinished", "recomputations", "robots", "faults", "series"):
        df = pd.read_parquet(batch / "tables" / f"{name}.parquet")
        assert len(df), name
        _numeric(df, name)
        assert df["sweep"].dtype.kind == "i" and set(df["sweep"]) <= {5, 10, 15}
    runs = pd.read_parquet(batch / "tables" / "runs.parquet")
    assert list(zip(runs["sweep"], runs["seed"], strict=True)) == [
        (v, s) for v in (5, 10, 15) for s in (0, 1)]  # (in numeric order, as every table)
    from analysis.parquet import FAULT_COLUMNS

    faults = pd.read_parquet(batch / "tables" / "faults.parquet")
    assert list(faults.columns) == ["sweep", "seed", "kind", *FAULT_COLUMNS]
    assert runs["accounted"].all() and (runs["collisions"] == 0).all()
    _numeric(pd.read_csv(batch / "summary.csv"), "summary.csv")
    assert main(["report", str(batch)]) == 0
    _numeric(pd.read_csv(batch / "report" / "batch.csv"), "batch.csv")


def test_the_report_orders_a_numeric_sweep_by_value(batch, monkeypatch):
    """Values 5, 10, 15 sort as text to 10, 15, 5 (the throughput line doubled back)."""
    from matplotlib.axes import Axes

    seen: list[list[float]] = []
    errorbar = Axes.errorbar

    def spy(self, x, *a, **k):
        seen.append(list(x))
        return errorbar(self, x, *a, **k)

    monkeypatch.setattr(Axes, "errorbar", spy)
    assert main(["report", str(batch)]) == 0
    assert seen == [[5, 10, 15]]
    table = pd.read_csv(batch / "report" / "batch.csv")
    assert list(table["world.fleet"]) == [5, 10, 15]
    runs = pd.read_parquet(batch / "tables" / "runs.parquet")
    means = runs.groupby("sweep")["throughput_per_hour"].mean()
    assert list(table["throughput (/h)"].round(4)) == list(means.loc[[5, 10, 15]].round(4))


def test_series_of_a_batch_agree_with_its_orders(batch):
    series = pd.read_parquet(batch / "tables" / "series.parquet")
    orders = pd.read_parquet(batch / "tables" / "orders.parquet")
    got = series.groupby(["sweep", "seed"])["deliveries"].sum()
    want = orders[orders["status"] == "delivered"].groupby(["sweep", "seed"]).size()
    assert got.to_dict() == want.to_dict()


@pytest.mark.parametrize("seed", [0, 3])
def test_the_day_series_against_a_direct_count(seed):
    """Each interval's numbers counted again from the run's records one by one."""
    sc = load_scenario(SCENARIO_DIR / "failure_heavy_day.yaml")
    cfg = world_from_dict({**sc.world, "horizon": 900, "failure_rate": 2.0, "box_rate": 20})
    res = simulate(sc, cfg, seed)
    rows = day_series(res, 9)
    assert [list(r) for r in rows] == [list(SERIES_COLUMNS)] * 9
    orders = list(res.run.orders.values())
    arrival = {o.order: res.arrivals.get(o.order, o.dispatched) for o in orders}
    queued = [u["arrival"] for u in res.unfinished if u["order"] is None]
    t = res.totals()
    assert sum(r["deliveries"] for r in rows) == t["delivered"]
    assert sum(r["arrivals"] for r in rows) == len(orders) + len(queued)
    for r in rows:
        lo, hi = r["t_start"], r["t_end"]
        done = [o for o in orders if o.status is OrderStatus.DELIVERED
                and (lo <= o.delivered < hi or (hi == cfg.horizon and o.delivered == hi))]
        assert r["deliveries"] == len(done)
        if done:
            lat = sum(o.delivered - arrival[o.order] for o in done) / len(done)
            assert math.isclose(r["latency_mean"], lat)
        else:
            assert r["latency_mean"] is None
        waiting = sum(1 for o in orders if arrival[o.order] <= hi < o.dispatched)
        waiting += sum(1 for a in queued if a <= hi)
        assert r["queue"] == waiting
        assert 0 <= r["robots_waiting"] <= r["robots_busy"] + 1e-9
        assert math.isclose(r["robots_busy"] + r["robots_idle"] + r["robots_out"], cfg.fleet) or (
            r["robots_idle"] == 0)
    # Robots moving, time-averaged, add up to the utilisation of the totals.
    moved = sum(r["robots_moving"] for r in rows) * cfg.horizon / 9
    assert math.isclose(moved, sum(res.utilisation.values()) * cfg.horizon, rel_tol=1e-6)


def test_a_world_run_folder_has_its_series(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "peak_hour", "--no-animation", "--out", str(out)]) == 0
    df = pd.read_csv(out / "series.csv")
    assert list(df.columns) == list(SERIES_COLUMNS) and len(df) == 60
    _numeric(df, "series.csv")
    for name in ("orders.csv", "log.csv"):
        _numeric(pd.read_csv(out / name), name)
    # The viewer samples finer than the stored trajectories (every horizon/4000 time units).
    import json
    import re

    import numpy as np

    page = (out / "viewer.html").read_text()
    data = json.loads(re.search(r'id="data">(.*?)</script>', page, re.S).group(1))
    stored = np.load(out / "trajectories.npz")["times"]
    assert np.diff(data["times"]).max() < np.diff(stored).min()
    assert len(data["frames"]) * len(data["robots"]) * 2 <= 1_000_000


def test_the_batch_report_reads_latencies_in_the_batch_s_time_unit(tmp_path, capsys):
    out = tmp_path / "tu2"
    assert main(["montecarlo", "failure_heavy_day", "--runs", "2", "--out", str(out),
                 "--set", "world.time_unit_seconds=2", *SHORT]) == 0
    assert main(["report", str(out)]) == 0
    table = pd.read_csv(out / "report" / "batch.csv")
    runs = pd.read_parquet(out / "tables" / "runs.parquet")
    assert math.isclose(table["latency mean (s)"][0], 2 * runs["latency_mean"].mean(),
                        rel_tol=1e-5)
    assert "One simulated time unit = 2 s" in (out / "report" / "report.md").read_text()


def test_a_report_of_a_batch_still_being_written_says_so(batch):
    from analysis.store import RunStore

    store = RunStore(batch, existing=True)  # (holds the batch's lock, as a running batch does)
    try:
        assert main(["report", str(batch)]) == 0
    finally:
        store.close()
    assert "still being written" in (batch / "report" / "report.md").read_text()
    assert main(["report", str(batch)]) == 0
    text = (batch / "report" / "report.md").read_text()
    assert "still being written" not in text and "interrupted" not in text


def test_a_report_of_an_interrupted_batch_says_so(batch, tmp_path):
    import shutil
    import sqlite3

    cut = tmp_path / "cut"
    shutil.copytree(batch, cut)
    db = sqlite3.connect(cut / "runs.sqlite")
    db.execute("DELETE FROM runs WHERE seed = 1 AND sweep = '15'")
    db.commit()
    db.close()
    assert main(["report", str(cut)]) == 0
    assert "an interrupted batch: 5 of 6 runs" in (cut / "report" / "report.md").read_text()


@given(st.lists(st.tuples(st.floats(-10, 110), st.floats(0, 30)), max_size=40),
       st.integers(1, 12))
def test_time_covered_per_interval_against_a_direct_sum(raw, points):
    import numpy as np

    from fleet.operations.timeseries import _covered

    spans = [(a, a + b) for a, b in raw]
    edges = np.linspace(0.0, 100.0, points + 1)
    direct = [sum(max(0.0, min(e, hi) - max(s, lo)) for s, e in spans)
              for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    assert np.allclose(_covered(edges, spans), direct, atol=1e-9)
