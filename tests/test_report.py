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
    mean = float(head["order latency mean / p50 / p95"].split(" / ")[0])
    assert abs(mean - sum(lat) / len(lat)) < 0.05
    with open(rep / "recomputations.csv") as f:
        recs = list(csv.DictReader(f))
    assert len(recs) == len(summary["recomputation_log"]) == 4
    assert "<img" in (rep / "report.html").read_text()


def test_report_bad_input(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing")]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "not a fleet run folder" in capsys.readouterr().err
