"""A corpus of bad inputs, each run through the command line (issue 11); continued by
:mod:`tests.test_bad_fields` (a scenario's fields) and :mod:`tests.test_bad_arguments` (options,
output folders and stores).

Every case is a few small files in ``tmp_path`` and a command; each must exit 2 with exactly one
line on standard error that names the problem (the field or the file), no traceback, and
quickly: no case may expand an alias bomb, allocate a huge map or run a simulation.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cli import main
from fleet.config.inputs import MAX_SCENARIO_BYTES

GRID = 'layout: {map: "...\\n.#.\\n..."}\n'
"""A 3 x 3 map: top row 1-3 (starts), shelf 5, bottom row 7-9 (goals)."""
TASK = "tasks: [{robot: 1, start: 1, item: 5, goal: 8}]\n"
OK = GRID + TASK


def _bomb(levels: int = 8) -> str:
    """Anchors inside ``description`` that expand to 10**levels strings."""
    rows = ["  - &l0 [xx, xx, xx, xx, xx, xx, xx, xx, xx, xx]"]
    for k in range(1, levels + 1):
        rows.append(f"  - &l{k} [" + ", ".join([f"*l{k - 1}"] * 10) + "]")
    return "description:\n" + "\n".join(rows) + "\n"


def _movingai(header: str, rows: list[str]) -> str:
    return f"type octile\n{header}map\n" + "".join(r + "\n" for r in rows)


MAP = _movingai("height 2\nwidth 3\n", ["...", "..."])
ON_MAP = "layout: {movingai: m.map}\n"
SCEN = "version 1\n0 m.map 3 2 0 0 2 1 3\n0 m.map 3 2 1 0 2 0 3\n"

SUP = ["supervise", "{s}"]

# (id, files, command ({s}: the scenario, {d}: the folder), text the one line must hold)
Files = dict[str, str | bytes]
CASES: list[tuple[str, Files, list[str], str]] = [
    # -- bytes that are not UTF-8 text ----------------------------------------------------------
    ("yaml-latin1", {"s.yaml": ("name: caf\xe9\n" + OK).encode("latin-1")}, SUP,
     "scenario is not UTF-8 text (byte 0xe9 at offset 9)"),
    ("yaml-utf16-bom", {"s.yaml": OK.encode("utf-16")}, SUP, "scenario is UTF-16 text"),
    ("yaml-utf16-no-bom", {"s.yaml": OK.encode("utf-16-le")}, SUP, "a NUL byte at offset 1"),
    ("yaml-binary", {"s.yaml": bytes(range(256)) * 4}, SUP, "scenario is not text"),
    ("map-latin1", {"s.yaml": ON_MAP, "m.map": _movingai("height 1\nwidth 3\n", ["..\xe9"]).encode(
        "latin-1")}, SUP, "m.map: map file is not UTF-8 text"),
    ("map-utf16", {"s.yaml": ON_MAP, "m.map": MAP.encode("utf-16")}, SUP,
     "m.map: map file is UTF-16"),
    ("map-binary", {"s.yaml": ON_MAP, "m.map": b"\x89PNG\r\n\x1a\n\0\0"}, SUP,
     "m.map: map file is not text"),
    ("scen-binary", {"s.yaml": ON_MAP + "batches: [{movingai_scen: {file: x.scen, count: 1}}]\n",
                     "m.map": MAP, "x.scen": b"version 1\n\0\xff\xfe"}, SUP,
     "x.scen: scenario file is not text"),
    ("scen-utf16", {"s.yaml": ON_MAP + "batches: [{movingai_scen: {file: x.scen, count: 1}}]\n",
                    "m.map": MAP, "x.scen": SCEN.encode("utf-16")}, SUP,
     "x.scen: scenario file is UTF-16"),
    # -- YAML that would take seconds or gigabytes ---------------------------------------------
    ("bomb-name", {"s.yaml": _bomb() + "name: *l8\n" + OK}, SUP, "alias bomb"),
    ("bomb-description", {"s.yaml": OK + _bomb()}, SUP, "alias bomb"),
    ("bomb-layout", {"s.yaml": _bomb() + "layout: *l8\n" + TASK}, SUP, "alias bomb"),
    ("bomb-robot", {"s.yaml": _bomb() + GRID + "tasks: [{robot: *l8, start: 1, goal: 8}]\n"},
     SUP, "alias bomb"),
    ("alias-recursive", {"s.yaml": "layout: &x {map: *x}\n"}, SUP, "recursive document"),
    ("yaml-deep", {"s.yaml": OK + "description: " + "[" * 100 + "]" * 100 + "\n"}, SUP,
     "nested more than 64 levels"),
    ("yaml-very-deep", {"s.yaml": OK + "description: " + "[" * 5000 + "]" * 5000 + "\n"}, SUP,
     "malformed YAML: nested more than 64 levels deep"),
    ("yaml-long-alias", {"s.yaml": "layout: *" + "a" * 100_000 + "\n"}, SUP,
     "malformed YAML at line 1, column 9: found undefined alias"),
    ("yaml-long-tag", {"s.yaml": "layout: !" + "t" * 100_000 + " x\n"}, SUP,
     "could not determine a constructor for the tag '!ttt"),
    ("yaml-bad-date", {"s.yaml": "name: 2024-13-45\n" + OK}, SUP, "month must be in 1..12"),
    ("yaml-huge-int", {"s.yaml": GRID + "tasks: [{robot: " + "9" * 5000 + ", start: 1, goal: 8}]\n"},
     SUP, "malformed YAML: Exceeds the limit (4300 digits) for integer string conversion"),
    ("yaml-bad-float-tag", {"s.yaml": "name: !!float abc\n" + OK}, SUP, "malformed YAML"),
    ("name-not-text", {"s.yaml": "name: [a, b]\n" + OK}, SUP, "name: expected text, got list"),
    ("name-too-long", {"s.yaml": f"name: {'n' * 500}\n" + OK}, SUP, "name: at most 100 characters"),
    ("description-mapping", {"s.yaml": "description: {a: 1}\n" + OK}, SUP, "description: expected text"),
    ("map-name-too-long", {"s.yaml": "layout: {movingai: " + "m" * 5000 + ".map}\n"}, SUP,
     "layout.movingai: at most 4,096 characters, got 5,004"),
    ("map-name-nul", {"s.yaml": 'layout: {movingai: "m\\0.map"}\n'}, SUP,
     "layout.movingai: file 'm\\x00.map' "),
    # -- MovingAI headers checked before anything is allocated ---------------------------------
    ("map-width-huge", {"s.yaml": ON_MAP, "m.map": _movingai("height 2\nwidth 1000000000000\n",
                                                               ["...", "..."])}, SUP, "width '1000000000000': a map has 1 to 4,194,304 cells"),
    ("map-width-negative", {"s.yaml": ON_MAP, "m.map": _movingai("height 2\nwidth -4\n", ["..."])},
     SUP, "positive integer width, got '-4'"),
    ("map-height-huge", {"s.yaml": ON_MAP, "m.map": _movingai("height 99999999\nwidth 99999\n",
                                                                ["..."])}, SUP, "height '99999999', width '99999'"),
    ("map-height-zero", {"s.yaml": ON_MAP, "m.map": _movingai("height 0\nwidth 3\n", [])}, SUP,
     "height '0', width '3': a map has 1 to"),
    ("map-height-text", {"s.yaml": ON_MAP, "m.map": _movingai("height two\nwidth 3\n", ["..."])},
     SUP, "positive integer height, got 'two'"),
    ("map-no-width", {"s.yaml": ON_MAP, "m.map": _movingai("height 1\n", ["..."])}, SUP,
     "positive integer width, got ''"),
    ("map-only-walls", {"s.yaml": ON_MAP, "m.map": _movingai("height 1\nwidth 3\n", ["@@T"])},
     SUP, "layout: the map has no free (aisle) cell"),
    ("ascii-only-walls", {"s.yaml": 'layout: {map: "@@@\\n@@@"}\n'}, SUP,
     "layout: the map has no free (aisle) cell"),
]



def _world(**fields: str) -> Files:
    """A scenario with a small world; ``fields`` are YAML texts put into the world section."""
    body = ", ".join(["fleet: 2", "horizon: 100"] + [f"{k}: {v}" for k, v in fields.items()])
    return {"s.yaml": OK + "world: {" + body + "}\n"}


RUN = ["run", "{s}", "--out", "{d}/out", "--no-animation"]
MC = ["montecarlo", "{s}", "--runs", "1", "--out", "{d}/out"]
CASES += [
    # -- the world: finite numbers in ranges, and runs that end --------------------------------
    ("horizon-inf", _world(horizon=".inf"), SUP, "world.horizon: Input should be a finite number"),
    ("horizon-nan", _world(horizon=".nan"), SUP, "world.horizon: Input should be a finite number"),
    ("horizon-huge", _world(horizon="1.0e+12"), SUP, "world.horizon: Input should be less than"),
    ("horizon-zero", _world(horizon="0"), SUP, "world.horizon: Input should be greater than 0"),
    ("arrival-inf", _world(arrival_rate=".inf"), SUP, "world.arrival_rate: Input should be a finite"),
    ("arrival-huge", _world(arrival_rate="1.0e+9"), SUP, "world.arrival_rate: Input should be less"),
    ("box-rate-inf", _world(box_rate=".inf"), SUP, "world.box_rate: Input should be a finite"),
    ("failure-rate-inf", _world(failure_rate=".inf"), SUP, "world.failure_rate: Input should be a"),
    ("rate-table-nan", _world(rate_table="[60, .nan]"), SUP, "world.rate_table.1: Input should be a"),
    ("rate-table-inf", _world(rate_table="[.inf]"), SUP, "world.rate_table.0: Input should be a"),
    ("rate-table-negative", _world(rate_table="[-1]"), SUP, "world.rate_table.0: Input should be"),
    ("schedule-nan", _world(schedule="[1, .nan]"), SUP, "world.schedule.1: Input should be a finite"),
    ("schedule-inf", _world(schedule="[.inf]"), SUP, "world.schedule.0: Input should be a finite"),
    ("time-unit-inf", _world(time_unit_seconds=".inf"), SUP, "world.time_unit_seconds: Input"),
    ("time-unit-zero", _world(time_unit_seconds="0"), SUP, "world.time_unit_seconds: Input should"),
    ("abc-zero", _world(popularity="abc", abc="[0, 0, 0]"), SUP, "world.abc: the class shares"),
    ("abc-nan", _world(popularity="abc", abc="[.nan, 0, 0]"), SUP, "world.abc.0: Input should be"),
    ("abc-inf", _world(abc="[.inf, 0, 0]"), SUP, "world.abc.0: Input should be a finite number"),
    ("return-mean-inf", _world(return_mean=".inf"), SUP, "world.return_mean: Input should be a"),
    ("clear-mean-inf", _world(clear_mean=".inf"), SUP, "world.clear_mean: Input should be a"),
    ("window-inf", _world(batching_window=".inf"), SUP, "world.batching_window: Input should be"),
    ("zipf-inf", _world(zipf_s=".inf"), SUP, "world.zipf_s: Input should be a finite number"),
    ("zipf-overflow", _world(zipf_s="100"), SUP, "world.zipf_s: Input should be less than or"),
    ("fleet-huge", _world(fleet="1000000000000"), SUP, "world.fleet: Input should be less than or"),
    ("orders-endless", _world(horizon="1.0e+8", arrival_rate="100000"), SUP,
     "world.horizon: 1e+08 time units give about 2.78e+09 orders"),
    ("failures-endless", _world(fleet="10000", horizon="1.0e+6", failure_rate="1000"), SUP,
     "failures (failure_rate x fleet)"),
    ("set-horizon-inf", _world(), MC + ["--set", "world.horizon=.inf"], "world.horizon: Input"),
    ("set-rate-huge", _world(), MC + ["--set", "world.arrival_rate=1e9"], "world.arrival_rate:"),
    ("set-gain-nan", {"s.yaml": OK + "dynamics: {gain: [1, 1]}\nworld: {fleet: 2}\n"},
     MC + ["--set", "dynamics.gain=[.nan, 1]"], "dynamics.gain[0]: must be a finite number"),
    # -- times and dynamics of a scenario ------------------------------------------------------
    ("batch-at-inf", {"s.yaml": GRID + "batches: [{at: .inf, tasks: []}]\n"}, SUP,
     "batches[0].at: must be a finite number from 0 to 1e+09, got inf"),
    ("batch-at-nan", {"s.yaml": GRID + "batches: [{at: .nan, tasks: []}]\n"}, SUP,
     "batches[0].at: must be a finite number"),
    ("event-at-nan", {"s.yaml": OK + "events: [{at: .nan, box: 7}]\n"}, SUP,
     "events[0].at: must be a finite number from 0 to 1e+09, got nan"),
    ("event-at-inf", {"s.yaml": OK + "events: [{at: .inf, box: 7}]\n"}, SUP, "events[0].at:"),
    ("event-at-negative", {"s.yaml": OK + "events: [{at: -1, box: 7}]\n"}, SUP, "events[0].at:"),
    ("gain-nan", {"s.yaml": OK + "dynamics: {gain: [.nan, 1]}\n"}, SUP, "dynamics.gain[0]: must"),
    ("gain-inf", {"s.yaml": OK + "dynamics: {gain: [1, .inf]}\n"}, SUP, "dynamics.gain[1]: must"),
    ("gain-tiny", {"s.yaml": OK + "dynamics: {gain: [1.0e-300, 1]}\n"}, SUP,
     "dynamics.gain[0]: must be a finite number from 0.01 to 100, got 1e-300"),
    ("stop-distance-nan", {"s.yaml": OK + "dynamics: {stop_distance: .nan}\n"}, SUP,
     "dynamics.stop_distance: must be a finite number"),
    ("robot-id-huge", {"s.yaml": GRID + "tasks: [{robot: 1000000000000, start: 1, goal: 8}]\n"},
     SUP, ": tasks[0].robot: must be <= 1,000,000,000"),
    ("too-many-tasks", {"s.yaml": GRID + "tasks:\n" + "".join(
        f"  - {{robot: {r}, start: 1, goal: 8}}\n" for r in range(1, 10_002))}, SUP,
     "tasks: 10,001 tasks; a scenario has at most 10,000 robots"),
    ("yaml-too-large", {"s.yaml": OK + "events: [" + "{at: 1, box: 7}, " * 65_000 + "]\n"}, SUP,
     "scenario is larger than 1 MiB"),
    # -- numbers on the command line -----------------------------------------------------------
    ("delay-nan", {"s.yaml": OK}, RUN + ["--delay", "nan"], "argument --delay: expected a finite"),
    ("delay-inf", {"s.yaml": OK}, RUN + ["--delay", "inf"], "argument --delay: expected a finite"),
    ("delay-negative", {"s.yaml": OK}, RUN + ["--delay=-1"], "argument --delay: expected a finite"),
    ("speed-min-tiny", {"s.yaml": OK}, RUN + ["--speed-min", "1e-300"],
     "argument --speed-min: expected a finite number from 0.01 to 100, got '1e-300'"),
    ("speed-max-inf", {"s.yaml": OK}, RUN + ["--speed-max", "inf"], "argument --speed-max:"),
    ("speed-min-text", {"s.yaml": OK}, RUN + ["--speed-min", "fast"], "argument --speed-min:"),
    ("batches-zero", {"s.yaml": OK}, SUP + ["--batches", "0"], "argument --batches: expected a"),
    ("batches-negative", {"s.yaml": OK}, SUP + ["--batches=-1"], "argument --batches: expected a"),
    ("export-control-character", {"s.yaml": OK}, ["supervise", "{s}", "--export", "x\x1ey"],
     "--export x\\x1ey: unknown format"),
    ("baseline-limit-nan", {"s.yaml": OK}, ["baseline", "{s}", "--time-limit", "nan"],
     "argument --time-limit: expected a finite number"),
    ("report-time-unit-inf", {"s.yaml": OK}, ["report", "{d}", "--time-unit", "inf"],
     "argument --time-unit: expected a finite number"),
    # -- files outside the scenario's folder ---------------------------------------------------
    ("map-outside", {"s.yaml": "layout: {movingai: /etc/hostname}\n"}, SUP,
     "layout.movingai: file '/etc/hostname' is outside the scenario's folder"),
    ("map-up-and-out", {"s.yaml": "layout: {movingai: ../../../../etc/hostname}\n"}, SUP,
     "is outside the scenario's folder"),
    # -- Monte Carlo arguments -----------------------------------------------------------------
    ("mc-seed-huge", _world(), MC + ["--seed", "9" * 30], "--seed '9999"),
    ("mc-seed-huge-too", _world(), MC + ["--seed", str(2**63 - 1)], "must be a 64-bit integer"),
    ("mc-sweep-twice", _world(), MC + ["--sweep", "world.fleet=3,3"],
     "--sweep world.fleet: the values 3 and 3 are the same"),
    ("mc-sweep-same-value", _world(), MC + ["--sweep", "world.fleet=3,03"],
     "--sweep world.fleet: the values 3 and 03 are the same"),
    ("mc-jobs-huge", _world(), MC + ["--jobs", "100000"], "--jobs 100000 must be between 1 and"),
    ("mc-runs-huge", _world(), MC[:2] + ["--runs", "1000000000", "--out", "{d}/out"],
     "--runs 1000000000 must be between 1 and 100,000"),
    ("mc-dask-not-a-url", _world(), MC + ["--dask", "not a url"], "--dask not a url: cannot"),
]


CASES += [
    # -- two robots on one cell ----------------------------------------------------------------
    ("position-twice", {"s.yaml": GRID + "tasks: [{robot: 1, start: 1, goal: 7, position: 4},\n"
                                         "        {robot: 2, start: 3, goal: 9, position: 4}]\n"},
     SUP, "tasks[1].position: robot 2 would stand on cell 4 (row 2, column 1), where robot 1 "
          "(tasks[0].position) stands"),
    ("position-twice-run", {"s.yaml": GRID + "batches: [{tasks: [\n"
                                             "  {robot: 1, start: 1, goal: 7, position: 6},\n"
                                             "  {robot: 2, start: 3, goal: 9, position: 6}]}]\n"},
     RUN, "batches[0].tasks[1].position: robot 2 would stand on cell 6"),
    ("scen-start-twice", {"s.yaml": ON_MAP + "batches: [{movingai_scen: {file: x.scen, count: 2, "
                                             "on_grid: true}}]\n", "m.map": MAP,
                          "x.scen": "version 1\n0 m.map 3 2 0 0 2 1 3\n0 m.map 3 2 0 0 2 0 3\n"},
     SUP, "batches[0].movingai_scen agent 2 start: robot 2 would stand on cell 1 (row 1, column "
          "1), where robot 1 (batches[0].movingai_scen agent 1 start) stands"),
]

FILE = {"s.yaml": OK, "f": "a file\n"}
CASES += [
    # -- output paths, checked before any search or simulation ---------------------------------
    ("out-under-file", FILE, ["run", "{s}", "--out", "{d}/f/sub"], "{d}/f is not a folder"),
    ("out-is-file", FILE, ["run", "{s}", "--out", "{d}/f"], "--out {d}/f: a file of that name"),
    ("out-is-folder", FILE, ["run", "{s}", "--out", "{d}"], "a folder of that name already"),
    ("export-no-folder", FILE, SUP + ["--export", "{d}/nodir/x.gen"],
     "--export {d}/nodir/x.gen: the folder {d}/nodir does not exist"),
    ("export-is-folder", {**FILE, "x.gen/": ""}, SUP + ["--export", "{d}/x.gen"],
     "--export {d}/x.gen: is a folder, not a file"),
    ("export-under-file", FILE, SUP + ["--export", "{d}/f/x.dot"], "{d}/f is not a folder"),
    ("mc-out-under-file", {**FILE, "s.yaml": OK + "world: {fleet: 2}\n"}, MC[:-1] + ["{d}/f/sub"],
     "--out {d}/f/sub: {d}/f is not a folder"),
    ("mc-out-is-file", {**FILE, "s.yaml": OK + "world: {fleet: 2}\n"}, MC[:-1] + ["{d}/f"],
     "--out {d}/f: a file of that name already exists"),
]


def _bad_files(tmp_path: Path, files: Files) -> Path:
    for name, body in files.items():
        p = tmp_path / name
        if name.endswith("/"):
            p.mkdir()
        elif isinstance(body, bytes):
            p.write_bytes(body)
        else:
            p.write_text(body, encoding="utf-8")
    return tmp_path / "s.yaml"


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.endswith("\n"), err[:2000]
    assert "Traceback" not in err and len(err) < 400, err[:2000]
    return err


@pytest.mark.parametrize(("files", "argv", "message"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, files, argv, message):
    check_case(tmp_path, capsys, files, argv, message)


def check_case(tmp_path: Path, capsys: pytest.CaptureFixture[str], files: Files, argv: list[str],
               message: str) -> None:
    """Run one case of a corpus: exit 2, one line holding ``message``, nothing written."""
    path = _bad_files(tmp_path, files)
    err = _one_line(capsys, [a.format(s=path, d=tmp_path) for a in argv])
    assert message.format(d=tmp_path) in err, err
    if "{s}" in argv and not any(a.startswith("--") for a in argv):
        assert err.startswith(f"fleet: error: {path}"), err
    assert not (tmp_path / "out").exists()  # refused before any work


def test_oversized_file_is_refused_unread(tmp_path, capsys):
    p = tmp_path / "s.yaml"
    with p.open("wb") as f:
        f.truncate(MAX_SCENARIO_BYTES + 1)  # sparse: nothing written
    assert "scenario is larger than 1 MiB" in _one_line(capsys, ["supervise", str(p)])


def test_small_anchors_still_work(tmp_path, capsys):
    """Aliases are limited, not banned: sharing a task's fields is fine."""
    p = tmp_path / "s.yaml"
    p.write_text(GRID + "tasks:\n  - &t {robot: 1, start: 1, item: 5, goal: 8}\n"
                 "  - {<<: *t, robot: 2, start: 3}\n")
    assert main(["supervise", str(p)]) == 0


@pytest.mark.parametrize("text, value", [
    ("3e2", 300.0), ("1e9", 1e9), ("-2.5e3", -2500.0), ("1E-3", 0.001), (".5e1", 5.0),
    ("1.0e+12", 1e12), ("2.5", 2.5), ("3", 3), ("e5", "e5"), ("1e", "1e"), ("1e3x", "1e3x"),
])
def test_numbers_with_an_exponent_are_numbers(tmp_path, text, value):
    """YAML 1.2's floats (1e9, no dot or sign needed), in a file and in --set: PyYAML's YAML
    1.1 read 3e2 as a string, and a horizon of 3e2 was 'not a valid number'."""
    from fleet.config.io import load_scenario, load_scenario_data, yaml_value

    got = yaml_value(text)
    assert got == value and type(got) is type(value)
    p = tmp_path / "s.yaml"
    p.write_text(f"x: {text}\n")
    assert load_scenario_data(p) == {"x": value}
    if isinstance(value, float) and 0 < value <= 1e6:  # (horizons up to 1e9)
        p.write_text(OK + f"world: {{fleet: 2, horizon: {text}}}\n")
        assert load_scenario(p).world["horizon"] == value


def test_read_only_folder_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    """A folder one may not write in (faked: tests may run as root, who may write anywhere)."""
    import os

    import fleet.config.outputs

    p = _bad_files(tmp_path, {"s.yaml": OK})
    monkeypatch.setattr(fleet.config.outputs.os, "access", lambda path, mode: Path(path) != tmp_path)
    err = _one_line(capsys, ["run", str(p), "--out", str(tmp_path / "out")])
    assert f"cannot write in {tmp_path} (permission denied)" in err
    assert os.access(tmp_path, os.W_OK) is False and not (tmp_path / "out").exists()


def test_default_output_folder_stays_in_the_working_folder(tmp_path, capsys, monkeypatch):
    """``name: ../../../x/ESCAPED`` names the default folder, sanitised, in the working folder."""
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    p = _bad_files(tmp_path, {"s.yaml": "name: ../../../x/ESCAPED\n" + OK})
    monkeypatch.chdir(work)
    assert main(["run", str(p), "--no-animation"]) == 0
    made = [q.name for q in work.iterdir()]
    assert len(made) == 1 and made[0].startswith("fleet-run-x_ESCAPED-"), made
    assert sorted(q.name for q in tmp_path.iterdir()) == ["a", "s.yaml"]


def test_too_many_events_for_the_api():
    """The file cap keeps YAML below it; data built in Python meets the bound on events."""
    import yaml

    from fleet.config.scenario import scenario_from_dict
    from fleet.errors import ScenarioError

    data = yaml.safe_load(OK)
    data["events"] = [{"at": 1, "box": 7}] * 100_001
    with pytest.raises(ScenarioError, match="events: 100,001 events; at most 100,000"):
        scenario_from_dict(data)


@pytest.mark.parametrize("case", ["yaml-binary", "bomb-robot", "speed-min-tiny"])
def test_the_installed_entry_point_says_one_line(tmp_path, case):
    """The same through ``python cli.py`` of this checkout: exit 2, one line, no traceback."""
    import os
    import subprocess
    import sys

    from tests.conftest import ROOT

    files, argv, message = next(c[1:] for c in CASES if c[0] == case)
    path = _bad_files(tmp_path, files)
    proc = subprocess.run(
        [sys.executable, str(ROOT / "cli.py"), *[a.format(s=path, d=tmp_path) for a in argv]],
        capture_output=True, text=True, timeout=60, cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr[:2000]
    assert "Traceback" not in proc.stderr and message in proc.stderr
