"""The planner's report of one run: files exist, plots are not empty, numbers match the records."""

from __future__ import annotations

import csv
import json

from cli import main


def test_report_from_a_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--out", str(out), "--no-animation", "--policy", "dependency"]) == 0
    assert main(["report", str(out), "--format", "md,html", "--time-unit", "2"]) == 0
    rep = out / "report"
    for name in ("report.md", "report.html", "latency.png", "occupancy.png", "recomputation.png",
                 "headline.csv", "utilisation.csv", "recomputations.csv", "orders.csv"):
        assert (rep / name).is_file(), name
    for png in rep.glob("*.png"):
        data = png.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    summary = json.loads((out / "summary.json").read_text())
    with open(rep / "headline.csv") as f:
        head = dict(csv.reader(f))
    assert int(head["delivered"]) == summary["deliveries"] == 30
    hours = summary["makespan"] * 2 / 3600
    assert float(head["throughput (orders per hour)"]) == round(30 / hours, 1)
    with open(out / "orders.csv") as f:
        orders = list(csv.DictReader(f))
    lat = sorted(float(o["delivered"]) - float(o["dispatched"]) for o in orders)
    mean = float(head["order latency mean (time units)"])
    assert abs(mean - sum(lat) / len(lat)) < 0.05
    with open(rep / "recomputations.csv") as f:
        recs = list(csv.DictReader(f))
    assert len(recs) == len(summary["recomputation_log"]) == 4
    # The box recomputation names the robots its cell concerned (the affected ones).
    (box,) = [r for r in recs if r["cause"].startswith("box")]
    logged = next(r for r in summary["recomputation_log"] if r["cause"].startswith("box"))
    assert int(box["affected"]) == len(logged["affected"]) > 0
    assert box["affected robots"].split() == [str(r) for r in logged["affected"]]
    assert "<img" in (rep / "report.html").read_text()
    assert (rep / "timeline.png").is_file()
    import pandas as pd

    for table in rep.glob("*.csv"):  # numbers in numeric columns, text only where it is text
        df = pd.read_csv(table)
        for col in df.columns if len(df) else ():  # (baselines.csv: none for three batches)
            if col in ("measure", "cause", "affected robots", "outcome", "kind", "note",
                       "status", "method"):
                continue
            assert pd.api.types.is_numeric_dtype(df[col]), (table.name, col, df[col].dtype)


def test_report_of_a_world_run_agrees_with_the_runs_totals(tmp_path, capsys):
    """A world's run folder keeps the world's account of its orders (summary.json's
    ``world``, each order's arrival in orders.csv), and the report reads it: the orders that
    arrived, throughput over the horizon, latency from arrival, the unfinished orders with
    their reasons, the same numbers as the run's own totals (the report had counted only the
    dispatched orders, latency from dispatch, throughput over the makespan)."""
    sc = tmp_path / "w.yaml"
    sc.write_text('layout: {map: "....\\n.##.\\n....\\n.##.\\n...."}\n'
                  "world: {fleet: 3, horizon: 400, arrival_rate: 900, box_rate: 20}\n")
    out = tmp_path / "run"
    assert main(["run", str(sc), "--out", str(out), "--no-animation"]) == 0
    assert main(["report", str(out)]) == 0
    world = json.loads((out / "summary.json").read_text())["world"]
    totals = world["totals"]
    assert world["accounted"] and totals["unfinished"] > 0 and totals["delivered"] > 0
    with open(out / "report" / "headline.csv") as f:
        head = dict(csv.reader(f))
    with open(out / "orders.csv") as f:
        orders = list(csv.DictReader(f))
    delivered = [o for o in orders if o["status"] == "delivered"]
    queued = [u for u in world["unfinished"] if u["order"] is None]  # (not dispatched now)
    kept = [o for o in orders if o["status"] != "returned"]  # (a handed-back record's order
    # is served again as another record, or waits among the queued)
    # Every order that arrived is in orders.csv or was still queued; every one not delivered
    # is unfinished: the headline from the files, against the run's own totals.
    assert int(head["orders arrived"]) == len(kept) + len(queued) == totals["generated"]
    assert int(head["delivered"]) == len(delivered) == totals["delivered"]
    assert (int(head["unfinished (listed with reasons; impossible ones too)"])
            == len(kept) - len(delivered) + len(queued) == totals["unfinished"])
    assert int(head["handed back to the dispatcher (its robot cut off; served again)"]) == (
        len(orders) - len(kept))
    assert float(head["throughput (orders per hour)"]) == round(totals["throughput_per_hour"], 1)
    for q in ("p50", "p95"):
        assert float(head[f"order latency {q} (time units)"]) == round(totals[f"latency_{q}"], 1)
    assert all(float(o["arrival"]) <= float(o["dispatched"]) for o in orders)
    lat = [float(o["delivered"]) - float(o["arrival"]) for o in delivered]
    assert abs(float(head["order latency mean (time units)"]) - sum(lat) / len(lat)) < 0.05
    import pandas as pd

    unfinished = pd.read_csv(out / "report" / "unfinished.csv")
    assert len(unfinished) == totals["unfinished"] and unfinished["reason"].str.len().min() > 0
    assert pd.api.types.is_numeric_dtype(unfinished["arrival (time units)"])
    assert "Unfinished orders" in (out / "report" / "report.md").read_text()
    doc = json.loads((out / "summary.json").read_text())
    for damaged in ({"horizon": 400}, {**world, "horizon": "x"}, {**world, "totals": []}):
        (out / "summary.json").write_text(json.dumps({**doc, "world": damaged}))
        assert main(["report", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.endswith("summary.json is damaged (its world record)") and "\n" not in err


def test_report_compares_a_single_batch_with_baselines(tmp_path, capsys):
    sc = tmp_path / "s.yaml"
    sc.write_text("layout: {map: \"......\\n.#.#.#\\n......\"}\n"
                  "tasks: [{robot: 1, start: 1, item: 8, goal: 13}, {robot: 2, start: 3, item: 10, goal: 15},"
                  " {robot: 3, start: 5, item: 12, goal: 17}]\n")
    out = tmp_path / "run"
    assert main(["run", str(sc), "--out", str(out), "--no-animation"]) == 0
    assert main(["report", str(out)]) == 0
    with open(out / "report" / "baselines.csv") as f:
        rows = {r["method"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"this run", "cp-sat optimum", "prioritized planning",
                         "lower bound (longest trip)"}
    assert rows["cp-sat optimum"]["status"] == "optimal"
    lb = int(rows["lower bound (longest trip)"]["steps"])
    assert lb <= int(rows["cp-sat optimum"]["steps"]) <= int(rows["prioritized planning"]["steps"])
    assert "Makespan against baselines" in (out / "report" / "report.md").read_text()
    import pandas as pd

    df = pd.read_csv(out / "report" / "baselines.csv")
    assert all(pd.api.types.is_numeric_dtype(df[c]) for c in df.columns[2:])


def test_report_bad_input(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing")]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "not a fleet run folder" in capsys.readouterr().err


def test_report_from_a_small_monte_carlo_batch(tmp_path, capsys):
    import sqlite3

    from fleet.config.io import SCENARIO_DIR

    out = tmp_path / "mc"
    assert main(["montecarlo", str(SCENARIO_DIR / "baseline_day.yaml"), "--runs", "3",
                 "--out", str(out), "--set", "world.horizon=200", "--set", "world.fleet=6",
                 "--sweep", "world.arrival_rate=120,600"]) == 0
    assert main(["report", str(out), "--format", "md,html"]) == 0
    rep = out / "report"
    for name in ("report.md", "report.html", "batch.csv", "throughput.png", "latency.png",
                 "recomputation.png"):
        assert (rep / name).is_file(), name
    for png in rep.glob("*.png"):
        assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 5000
    with open(rep / "batch.csv") as f:
        rows = list(csv.DictReader(f))
    db = sqlite3.connect(out / "runs.sqlite")
    for row in rows:
        tots = [json.loads(t) for (t,) in db.execute(
            "SELECT totals FROM runs WHERE sweep = ?", (row["world.arrival_rate"],))]
        mean = sum(t["throughput_per_hour"] for t in tots) / len(tots)
        assert int(row["runs"]) == 3 and abs(float(row["throughput (/h)"]) - mean) < 1e-5
    db.close()
    assert float(rows[1]["throughput (/h)"]) > float(rows[0]["throughput (/h)"])


def test_report_of_damaged_files_is_one_line(tmp_path, capsys):
    """A run's summary.json that is {} or a list, and a batch whose configuration or totals are
    damaged: one line naming the file, exit 2 (they were tracebacks)."""
    import shutil
    import sqlite3

    from fleet.config.io import SCENARIO_DIR

    run = tmp_path / "run"
    assert main(["run", "--out", str(run), "--no-animation"]) == 0
    for k, text in enumerate(("{}", "[]", '{"makespan": "x"}')):
        bad = tmp_path / f"bad{k}"
        shutil.copytree(run, bad)
        (bad / "summary.json").write_text(text)
        capsys.readouterr()
        assert main(["report", str(bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "summary.json is damaged" in err, err
    batch = tmp_path / "batch"
    assert main(["montecarlo", str(SCENARIO_DIR / "baseline_day.yaml"), "--runs", "1",
                 "--out", str(batch), "--set", "world.horizon=60"]) == 0
    for k, (sql, message) in enumerate((("UPDATE meta SET value = '[1]'", "its configuration is damaged"),
                         ("UPDATE runs SET totals = '{bad'", "the totals of run -/0 are damaged"),
                         ("UPDATE runs SET totals = '{}'", "(numbers missing)"))):
        bad = tmp_path / f"batch{k}"
        shutil.copytree(batch, bad)
        db = sqlite3.connect(bad / "runs.sqlite")
        db.execute(sql)
        db.commit()
        db.close()
        capsys.readouterr()
        assert main(["report", str(bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err
