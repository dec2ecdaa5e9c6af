"""fleet montecarlo: records per run, resume without duplicates, summaries, bad input."""

from __future__ import annotations

import sqlite3

import pytest

from cli import main
from fleet.config.io import SCENARIO_DIR
from fleet.operations.montecarlo import apply_override, mean_ci

DAY = str(SCENARIO_DIR / "baseline_day.yaml")
SHORT = ["--set", "world.horizon=200", "--set", "world.fleet=8", "--set", "world.box_rate=20",
         "--set", "world.failure_rate=3"]


def _rows(folder):
    db = sqlite3.connect(folder / "runs.sqlite")
    runs = sorted(db.execute("SELECT sweep, seed, totals FROM runs"))
    orders = sorted(db.execute("SELECT * FROM orders"))
    recs = sorted(db.execute("SELECT sweep, seed, time, cause, robots, states, rounds, outcome "
                             "FROM recomputations"))
    db.close()
    strip = [(s, k, __import__("json").loads(t)) for s, k, t in runs]
    for _, _, t in strip:
        t.pop("max_recompute_seconds")
    return strip, orders, recs


def test_batch_writes_records_and_a_summary(tmp_path, capsys):
    out = tmp_path / "mc"
    assert main(["montecarlo", DAY, "--runs", "3", "--jobs", "2", "--out", str(out), *SHORT]) == 0
    text = capsys.readouterr().out
    assert "throughput/h (95% CI)" in text and (out / "summary.csv").is_file()
    runs, orders, recs = _rows(out)
    assert [k for _, k, _ in runs] == [0, 1, 2] and orders and recs
    db = sqlite3.connect(out / "runs.sqlite")
    util = db.execute("SELECT COUNT(*), MIN(utilisation), MAX(utilisation) FROM robots").fetchone()
    served = db.execute("SELECT SUM(delivered) FROM robots").fetchone()[0]
    db.close()
    assert util[0] == 3 * 8 and 0 <= util[1] <= util[2] <= 1
    assert 0 < served <= sum(t["delivered"] for _, _, t in runs)  # replacements are not fleet


def test_interrupted_batch_resumed_equals_an_uninterrupted_one(tmp_path, capsys):
    full, part = tmp_path / "full", tmp_path / "part"
    assert main(["montecarlo", DAY, "--runs", "5", "--out", str(full), *SHORT]) == 0
    # A batch killed after 2 runs leaves 2 runs' records and no summary; --resume completes it.
    assert main(["montecarlo", DAY, "--runs", "2", "--out", str(part), *SHORT]) == 0
    (part / "summary.csv").unlink()
    assert main(["montecarlo", DAY, "--runs", "5", "--out", str(part), "--resume", *SHORT]) == 0
    assert _rows(part) == _rows(full)
    assert main(["montecarlo", DAY, "--runs", "5", "--out", str(part), "--resume", *SHORT]) == 0
    assert _rows(part) == _rows(full)  # nothing run twice


def test_sweep_gives_one_row_per_value(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["montecarlo", DAY, "--runs", "2", "--out", str(out), *SHORT,
                 "--sweep", "world.arrival_rate=60,600"]) == 0
    lines = (out / "summary.csv").read_text().splitlines()
    assert lines[0].startswith("world.arrival_rate,runs") and len(lines) == 3


@pytest.mark.parametrize(("args", "message"), [
    (["--runs", "0"], "--runs 0 must be between 1 and 100,000"),
    (["--set", "world.fleet=0"], "world.fleet: Input should be greater than or equal to 1"),
    (["--set", "world.arrival_rate=-3"], "world.arrival_rate: Input should be greater than"),
    (["--set", "layout.colour=red"], "'layout.colour' is not in the scenario"),
    (["--set", "horizon"], "expected key=value"),
    (["--set", "world.colour=1"], "world: unknown key 'colour'"),
])
def test_bad_input_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "bad"
    assert main(["montecarlo", DAY, "--out", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_scenario_without_world_and_resume_errors(tmp_path, capsys):
    case = str(SCENARIO_DIR / "case_study.yaml")
    assert main(["montecarlo", case, "--out", str(tmp_path / "x")]) == 2
    assert "no 'world' section" in capsys.readouterr().err
    assert main(["montecarlo", DAY, "--out", str(tmp_path / "y"), "--resume"]) == 2
    assert "no batch to resume" in capsys.readouterr().err


def test_helpers():
    assert apply_override({"world": {"fleet": 3}}, "world.fleet", 5) == {"world": {"fleet": 5}}
    m, h = mean_ci([10.0, 12.0, 14.0])
    assert m == 12.0 and 4.9 < h < 5.0  # t(0.975, 2) * 2 / sqrt(3)


def test_dask_local_cluster_gives_the_same_records(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert main(["montecarlo", DAY, "--runs", "3", "--out", str(local), *SHORT]) == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        assert main(["montecarlo", DAY, "--runs", "3", "--out", str(dask),
                     "--dask", cluster.scheduler_address, *SHORT]) == 0
    assert _rows(dask) == _rows(local)


def test_dask_unreachable_scheduler(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "x"
    assert main(["montecarlo", DAY, "--runs", "1", "--out", str(out), "--dask",
                 "tcp://127.0.0.1:9", *SHORT]) == 2
    assert "cannot reach the scheduler" in capsys.readouterr().err
    assert not out.exists()


def test_summary_is_numbers_and_says_nothing_was_delivered_without_nan(tmp_path, capsys):
    """A batch too short to deliver anything: the console shows "-", never "nan ± nan", and
    summary.csv holds numbers only (empty cells where there is no value)."""
    import csv

    out = tmp_path / "short"
    assert main(["montecarlo", DAY, "--runs", "2", "--out", str(out),
                 "--set", "world.horizon=2"]) == 0
    text = capsys.readouterr().out
    assert "nan" not in text
    with open(out / "summary.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][2] == "throughput (/h)" and len(rows) == 2
    for cell in rows[1][1:]:
        assert cell == "" or float(cell) == float(cell)  # a number (not NaN) or empty
    assert float(rows[1][2]) == 0.0  # nothing delivered: throughput 0 per hour


def _damaged_then_resumed(tmp_path, capsys, damage):
    tmp_path.mkdir(exist_ok=True)
    out = tmp_path / "batch"
    assert main(["montecarlo", DAY, "--runs", "2", "--out", str(out), *SHORT]) == 0
    damage(out / "runs.sqlite")
    capsys.readouterr()
    code = main(["montecarlo", DAY, "--runs", "3", "--out", str(out), "--resume", *SHORT])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    return err


def test_resume_refuses_a_store_that_is_not_one(tmp_path, capsys):
    err = _damaged_then_resumed(tmp_path, capsys, lambda p: p.write_bytes(b"\x00garbage" * 40))
    assert "runs.sqlite is not a fleet montecarlo store" in err


def test_resume_refuses_a_store_with_a_table_dropped(tmp_path, capsys):
    """A dropped table used to be recreated empty: the orders of the runs stored were lost."""
    import sqlite3

    def drop(p):
        db = sqlite3.connect(p)
        db.execute("DROP TABLE orders")
        db.commit()
        db.close()

    err = _damaged_then_resumed(tmp_path, capsys, drop)
    assert "lacks the table(s) orders" in err


def test_a_second_writer_of_a_batch_is_refused(tmp_path, capsys):
    """A --resume while the batch is being written (here: its store held open) is one line."""
    from analysis.store import RunStore

    out = tmp_path / "batch"
    assert main(["montecarlo", DAY, "--runs", "2", "--out", str(out), *SHORT]) == 0
    held = RunStore(out, existing=True)
    try:
        capsys.readouterr()
        assert main(["montecarlo", DAY, "--runs", "3", "--out", str(out), "--resume",
                     *SHORT]) == 2
        assert "another fleet montecarlo is writing to this batch" in capsys.readouterr().err
    finally:
        held.close()
    assert main(["montecarlo", DAY, "--runs", "3", "--out", str(out), "--resume", *SHORT]) == 0
    assert len(_rows(out)[0]) == 3  # the 3 runs, none twice


def test_a_batch_killed_while_its_folder_is_made_leaves_no_folder(tmp_path, capsys, monkeypatch):
    """The folder appears with its store and configuration, or not at all: a batch killed at
    that moment (here: an exception no handler catches) can simply be started again."""
    from analysis.store import RunStore

    class Killed(BaseException):
        pass

    def killed(self, key, value):
        raise Killed

    out = tmp_path / "batch"
    monkeypatch.setattr(RunStore, "set_meta", killed)
    with pytest.raises(Killed):
        main(["montecarlo", DAY, "--runs", "1", "--out", str(out), *SHORT])
    assert not out.exists()
    monkeypatch.undo()
    assert main(["montecarlo", DAY, "--runs", "1", "--out", str(out), *SHORT]) == 0
    assert len(_rows(out)[0]) == 1


def test_sigterm_stops_the_batch_and_its_workers(tmp_path):
    """SIGTERM during a batch with worker processes: exit 143 at once, no worker left running,
    the runs stored so far intact and the batch resumable."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from tests.conftest import ROOT

    out = tmp_path / "batch"
    long: list[str] = []  # the whole 8-hour day: minutes per run
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "cli.py"), "montecarlo", DAY, "--runs", "6", "--jobs", "2",
         "--out", str(out), *long],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=ROOT, start_new_session=True,
    )
    try:
        deadline = time.time() + 60
        while not (out / "runs.sqlite").exists() and time.time() < deadline:
            time.sleep(0.2)
        time.sleep(2.0)  # the workers are running
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 143, err
    assert "fleet: terminated" in err.decode()
    time.sleep(0.5)
    with pytest.raises(ProcessLookupError):  # nobody left in its process group
        os.killpg(proc.pid, 0)
    db = sqlite3.connect(out / "runs.sqlite")
    assert db.execute("PRAGMA quick_check").fetchone()[0] == "ok"
    db.close()


def test_a_batch_resumes_from_its_folder_alone(tmp_path, capsys, monkeypatch):
    """``--resume --out DIR`` with no scenario, seed, runs or overrides completes the batch as
    it was started (its configuration is in the folder), from any working directory."""
    full, part = tmp_path / "full", tmp_path / "part"
    sweep = ["--sweep", "world.arrival_rate=60,600", "--seed", "7"]
    assert main(["montecarlo", DAY, "--runs", "3", "--out", str(full), *SHORT, *sweep]) == 0
    assert main(["montecarlo", DAY, "--runs", "3", "--out", str(part), *SHORT, *sweep]) == 0
    db = sqlite3.connect(part / "runs.sqlite")  # as if killed: two runs' records gone
    for (table,) in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'").fetchall():
        if "seed" in [c[1] for c in db.execute(f"PRAGMA table_info({table})")]:
            db.execute(f"DELETE FROM {table} WHERE seed = 9")  # noqa: S608 (the store's names)
    db.commit()
    db.close()
    (part / "summary.csv").unlink()
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(["montecarlo", "--resume", "--out", "part"]) == 0
    assert "2 to do" in capsys.readouterr().out
    assert _rows(part)[0] == _rows(full)[0]
    assert _summary(part) == _summary(full)
    # Overrides need the scenario file; a scenario that differs is refused, in one line each.
    assert main(["montecarlo", "--resume", "--out", "part", "--set", "world.fleet=3"]) == 2
    assert "--set and --sweep need the scenario file" in capsys.readouterr().err
    assert main(["montecarlo", DAY, "--resume", "--out", "part"]) == 2
    assert "was started with another scenario, seed or overrides" in capsys.readouterr().err
    assert main(["montecarlo", "--resume"]) == 2
    assert "--resume needs --out FOLDER" in capsys.readouterr().err
    assert main(["montecarlo"]) == 2
    assert "give a scenario file" in capsys.readouterr().err


def _summary(folder):
    """summary.csv less its one timing column."""
    import csv

    with open(folder / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.pop("slowest recompute (ms)")
    return rows


def test_resume_refuses_damaged_totals_or_text_in_a_number_column(tmp_path, capsys):
    """Found by review: bad JSON in a run's totals gave a traceback on resume; text in a number
    column left tables/ half rewritten."""
    import sqlite3

    def bad_json(p):
        db = sqlite3.connect(p)
        db.execute("UPDATE runs SET totals = '{bad' WHERE seed = 1")
        db.commit()
        db.close()

    err = _damaged_then_resumed(tmp_path / "a", capsys, bad_json)
    assert "the table of runs is damaged" in err

    def text_arrival(p):
        db = sqlite3.connect(p)
        db.execute("UPDATE orders SET arrival = 'abc' WHERE ord = 1")
        db.commit()
        db.close()

    out = tmp_path / "b"
    assert main(["montecarlo", DAY, "--runs", "2", "--out", str(out), *SHORT]) == 0
    before = {p.name: p.read_bytes() for p in (out / "tables").iterdir()}
    text_arrival(out / "runs.sqlite")
    capsys.readouterr()
    assert main(["montecarlo", DAY, "--runs", "3", "--out", str(out), "--resume", *SHORT]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("fleet: error:") and "mixes text and numbers" in err
    # The third run is stored; the tables are those of before, none half rewritten.
    assert {p.name: p.read_bytes() for p in (out / "tables").iterdir()} == before


def test_a_sweep_may_mend_what_the_file_leaves_invalid(tmp_path, capsys):
    """--set and --sweep are checked together, as the batch runs them: a file whose world has
    no valid fleet runs when the sweep gives one (checking the --set values before the sweep
    had refused this batch), and the error of a value the options set names them."""
    sc = tmp_path / "s.yaml"
    sc.write_text('layout: {map: "...\\n.#.\\n..."}\n'
                  "tasks: [{robot: 1, start: 1, item: 5, goal: 8}]\n"
                  "world: {fleet: 0, horizon: 50}\n")
    assert main(["montecarlo", str(sc), "--runs", "1", "--out", str(tmp_path / "a"),
                 "--set", "world.horizon=60", "--sweep", "world.fleet=1,2"]) == 0
    capsys.readouterr()
    assert main(["montecarlo", str(sc), "--runs", "1", "--out", str(tmp_path / "b"),
                 "--set", "world.horizon=60", "--sweep", "world.fleet=1,x"]) == 2
    err = capsys.readouterr().err
    assert f"{sc} with --set world.horizon=60 --sweep world.fleet=x: world.fleet:" in err
