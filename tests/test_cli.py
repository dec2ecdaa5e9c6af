"""The ``fleet`` command line: summaries, exports, exit codes and one-line errors."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cli import main
from fleet.config.io import load_scenario
from fleet.errors import ScenarioError
from fleet.models import build_models
from tests.conftest import ROOT

CASE = ROOT / "scenarios" / "case_study.yaml"


def _write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_supervise_case_study_verified(capsys):
    assert main(["supervise", str(CASE), "--verify"]) == 0
    out = capsys.readouterr().out
    assert "robots             30" in out and "verified           yes" in out
    assert "supervisor found" in out


def test_export_gen_and_dot(tmp_path, capsys):
    gen, dot = tmp_path / "sup.gen", tmp_path / "sup.dot"
    assert main(["supervise", str(CASE), "--batches", "1", "--export", str(gen)]) == 0
    assert main(["supervise", str(CASE), "--batches", "1", "--export", str(dot)]) == 0
    import faudes

    g = faudes.System()
    g.Read(str(gen))
    assert g.Size() > 10 and g.MarkedStatesSize() == 1 and g.IsTrim()
    assert dot.read_text().startswith('digraph "sup"')


def test_monolithic_side_by_side(tmp_path, capsys):
    p = _write(tmp_path, """
layout: {map: "..........\\n.##.##.##.\\n.........."}
tasks:
  - {robot: 1, start: 1, item: 12, goal: 21}
  - {robot: 2, start: 5, item: 16, goal: 24}
""")
    assert main(["supervise", str(p), "--monolithic", "--verify"]) == 0
    out = capsys.readouterr().out
    assert "included in monolithic  yes" in out


def test_infeasible_exit_code(tmp_path, capsys):
    p = _write(tmp_path, """
layout: {map: "......\\n#.##.#", start_cells: [2, 5], goal_cells: [2, 5]}
tasks:
  - {robot: 1, start: 2, goal: 5, position: 2}
  - {robot: 2, start: 5, goal: 2, position: 5}
""")
    assert main(["supervise", str(p), "--no-back-off"]) == 1
    assert "robots 1 and 2 cannot get past each other" in capsys.readouterr().out
    # By default robots may back off (as in fleet run): one steps into a side pocket.
    assert main(["supervise", str(p), "--verify"]) == 0
    assert "1 robots back off to let others pass" in capsys.readouterr().out
    assert main(["supervise", str(p), "--search", "pibt", "--verify"]) == 0
    assert main(["supervise", str(p), "--search", "pibt", "--no-back-off"]) == 2
    assert "cannot go with --no-back-off" in capsys.readouterr().err


def test_automata_past_the_cap_on_states_are_a_one_line_error(capsys, monkeypatch):
    """A scenario whose automata would not fit in memory (the cap: MAX_MODEL_STATES) is bad
    input, exit 2 with one line, before anything is searched."""
    import fleet.models.batch as batch

    monkeypatch.setattr(batch, "MAX_MODEL_STATES", 100)
    assert main(["supervise", str(CASE)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "more than 100 states" in err


def test_budget_exit_code(capsys):
    assert main(["supervise", str(CASE), "--max-states", "10"]) == 3
    assert "budget exhausted" in capsys.readouterr().out


BAD = [
    ("layout: [1, 2\n", "malformed YAML at line"),
    ("layout: {map: '..?'}\n", "unknown map character '?' at row 1, column 3"),
    ("layout: {map: \"...\\n.#.\\n...\"}\ntasks: [{robot: 1, start: 5, item: 5, goal: 8}]\n",
     "tasks[0]: robot 1: start cell 5 is not an aisle cell"),
    ("layout: {map: \"...\\n.@.\\n...\"}\ntasks: [{robot: 1, start: 1, item: 5, goal: 8}]\n",
     "item cell 5 is not a shelf cell"),
    ("layout: {map: \"...\\n.#.\\n...\"}\ntasks: [{robot: 1, start: 1, goal: 8}, {robot: 1, start: 2, goal: 9}]\n",
     "tasks[1].robot: duplicate robot id 1"),
    ("layout: {map: \"...\\n.#.\\n.#.\\n...\"}\ntasks: [{robot: 1, start: 1, item: 5, goal: 11}]\n",
     "item cell 5 has no aisle cell both above and below"),
    ("layout: {map: \"...\\n.#.\\n...\"}\ntasks: [{robot: 1, start: 4, goal: 8}]\n",
     "start cell 4 is not one of the start cells"),
    ("layout: {map: \"...\"}\ncolour: red\n", "top level: unknown key 'colour'"),
    ("layout: {map: \"...\\n...\"}\ntasks: [{robot: 1, start: 1, goal: 4, speed: 2}]\n",
     "tasks[0]: unknown key 'speed'"),
    ("layout: {map: \"...\\n...\"}\ntasks: [{robot: x, start: 1, goal: 4}]\n",
     "tasks[0].robot: expected an integer, got 'x'"),
    ("layout: {map: \"...\\n...\"}\ntasks: [{robot: 1, start: 1, goal: 4}]\nevents: [{at: 1, failure: 9}]\n",
     "events[0].failure: robot 9 does not exist"),
    ("layout: {map: \"...\\n.#.\\n...\"}\ntasks: [{robot: 1, start: 1, goal: 7}]\nevents: [{at: 1, box: 5}]\n",
     "events[0].box: cell 5 is not an aisle cell"),
    ("layout: {movingai: nowhere.map}\n", "layout.movingai: file 'nowhere.map' does not exist"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_bad_scenarios_one_line_exit_2(tmp_path, capsys, text, message):
    p = _write(tmp_path, text)
    assert main(["supervise", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"fleet: error: {p}") and err.count("\n") == 1, err
    assert message in err


def test_unknown_option_and_format(tmp_path, capsys):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "cli.py"), "supervise", "--frobnicate"],
        capture_output=True, text=True, cwd=ROOT,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "--frobnicate" in proc.stderr
    assert main(["supervise", str(CASE), "--export", str(tmp_path / "x.png")]) == 2
    assert "unknown format" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize("args, message", [
    (["--time-limit=nan"], "argument --time-limit: expected a finite number from 0 to 1e+09"),
    (["--time-limit=-1"], "argument --time-limit: expected a finite number from 0 to 1e+09"),
    (["--max-states=-5"], "argument --max-states: expected a whole number from 0 to 1e+12"),
])
def test_bad_budgets_are_one_line_errors(args, message, capsys):
    assert main(["supervise", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


@pytest.mark.parametrize("kw, message", [
    ({"max_states": -5}, "state budget -5 must be a non-negative integer"),
    ({"time_limit": math.nan}, "time budget nan must be a finite number of seconds >= 0"),
])
def test_bad_budgets_from_the_api_are_scenario_errors(kw, message):
    """The API checks its budgets itself (the commands' options are checked before)."""
    from fleet.supervision.isupcon import isupcon

    sc = load_scenario(CASE)
    models = build_models(sc.layout, sc.tasks(1))
    with pytest.raises(ScenarioError, match=re.escape(message)):
        isupcon(models, **kw)


@pytest.mark.parametrize("detect", ["immediate", "robot"])
def test_supervise_applies_boxes_present_at_the_start(tmp_path, capsys, detect):
    """A box at t = 0 is an obstacle for the supervisor, however fleet run would detect it: the
    verification, which checks every move against the obstacles, passes, so no robot is driven
    through it (without the box the case study's plan does use cell 54; a box falling later is
    the controller's)."""
    import yaml

    from fleet.config.io import load_scenario, load_scenario_data
    from fleet.models.batch import build_models
    from fleet.supervision.isupcon import isupcon

    sc = load_scenario(CASE)
    free = isupcon(build_models(sc.layout, sc.tasks()))
    assert any(54 in cells for cells in free.plan_cells())
    doc = load_scenario_data(CASE)
    doc["events"] = [{"at": 0.0, "box": 54, "detect": detect}]
    p = tmp_path / "box_at_start.yaml"
    p.write_text(yaml.safe_dump(doc))
    assert main(["supervise", str(p), "--verify"]) == 0
    out = capsys.readouterr().out
    assert "boxes at t=0" in out and "verified           yes" in out


def test_faithful_giving_up_is_no_verdict(capsys):
    """Algorithm 1 as printed returns to the initial state on the case study without a proof:
    exit 3 (no verdict), never 1 (which says that no supervisor exists)."""
    assert main(["supervise", "--mode", "faithful"]) == 3
    out = capsys.readouterr().out
    assert "gave up (no verdict)" in out and "does not prove" in out


def test_run_exits_3_when_robots_hold_because_a_search_gave_up(tmp_path, monkeypatch, capsys):
    """Robots left with no plan because every search ran out of budget are no deadlock of a
    supervisor and no proof of anything: fleet run says so and exits 3."""
    import fleet.operations.control.reconfigure as fc
    from fleet.errors import BudgetExceededError

    def out_of_budget(models, **kw):
        raise BudgetExceededError("search budget exhausted (test)", (models[0].robot,))

    monkeypatch.setattr(fc, "isupcon", out_of_budget)
    monkeypatch.setattr(fc, "yielding_supervisor", lambda *a: None)  # gives up too
    monkeypatch.setattr(fc, "pibt_supervisor", lambda *a: None)  # and PIBT
    monkeypatch.delenv("FLEET_STRICT", raising=False)
    assert main(["run", str(CASE), "--out", str(tmp_path / "out"), "--no-animation"]) == 3
    out = capsys.readouterr().out
    assert "gave up (no verdict)" in out
    assert "impossible tasks       0" in out


def test_run_finishes_and_writes_its_files_when_its_reader_goes_away(tmp_path):
    """``fleet run ... | head -1``: the pipe closes after the first line; the run must still
    finish, write every output file and exit 0, with no traceback."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "cli.py"), "run", str(CASE), "--out", str(out),
         "--no-animation"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT,
    )
    assert proc.stdout is not None and proc.stdout.readline().startswith(b"fleet run:")
    proc.stdout.close()  # the reader goes away
    err = proc.stderr.read().decode() if proc.stderr else ""
    assert proc.wait(timeout=300) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err
    assert {p.name for p in out.iterdir()} >= {"summary.json", "orders.csv", "log.csv"}


def test_baseline_gives_ratios_in_time_units_and_no_verdict_for_faithful(capsys):
    """Beside the rounds, each plan's time under the same policy and dynamics against the
    optimum's; faithful Algorithm 1 giving up is reported as that, not as 'no supervisor'."""
    # (a limit well above the proof's second or so: CP-SAT stops once optimal, and a loaded
    # machine must not turn the optimum into "feasible")
    assert main(["baseline", "--time-limit", "60"]) == 0
    out = capsys.readouterr().out
    rows = {ln[2:30].strip(): ln[30:].split() for ln in out.splitlines() if ln.startswith("  ")}
    assert rows["iSupCon faithful"][:2] == ["gave", "up"]
    opt, ours = rows["cp-sat optimum"], rows["iSupCon default"]
    # status, rounds, vs LB, vs opt (rounds), time units, vs opt (time units), compute
    assert opt[0] == "optimal" and float(opt[5]) == 1.0
    assert float(ours[5]) == pytest.approx(float(ours[4]) / float(opt[4]), abs=0.01)


@pytest.mark.parametrize("command", ["supervise", "baseline"])
def test_a_world_only_scenario_is_refused_by_the_planning_commands(command, capsys):
    """peak_hour.yaml has a stochastic world and no batches: one line naming the command that
    runs it, exit 2 (not a run of 0 robots that 'found a supervisor'); ``fleet run`` runs one
    replication of the world (below)."""
    path = str(ROOT / "scenarios" / "peak_hour.yaml")
    assert main([command, path]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no batches" in err[0] and "fleet montecarlo" in err[0]


def test_commands_run_with_long_run_gc_thresholds_then_restore_them(monkeypatch, capsys):
    import gc

    import cli
    seen = []
    real = cli._build_parser

    def parser():
        p = real()
        for action in p._subparsers._group_actions[0].choices.values():
            func = action.get_default("func")
            if func is not None:
                action.set_defaults(func=lambda args, f=func: (seen.append(gc.get_threshold()),
                                                               f(args))[1])
        return p

    before = gc.get_threshold()
    monkeypatch.setattr(cli, "_build_parser", parser)
    assert cli.main(["supervise"]) == 0
    assert seen == [cli.LONG_RUN_GC]
    assert gc.get_threshold() == before


def test_version_is_the_package_version(capsys):
    import fleet

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"fleet {fleet.__version__}"


def test_scenarios_lists_every_shipped_scenario_with_the_commands_it_suits(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    rows = {line.split("|")[1].strip(): line.split("|")[4].strip()
            for line in out.splitlines() if line.startswith("| ") and "---" not in line}
    shipped = {p.stem for p in (ROOT / "scenarios").glob("*.yaml")}
    assert set(rows) - {"scenario"} == shipped
    assert rows["case_study"] == "supervise, run, baseline"
    assert rows["baseline_day"] == "run, montecarlo"


def test_a_shipped_scenario_is_named_by_its_name_alone(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["supervise", "robot_failure"]) == 0
    assert "robot_failure" in capsys.readouterr().out
    (tmp_path / "robot_failure").write_text("not yaml: [")  # a file here wins over the name
    assert main(["supervise", "robot_failure"]) == 2


WORLD = """name: tiny-world
layout:
  map: |
{rows}
world: {{fleet: 4, horizon: {horizon}, arrival_rate: 240, box_rate: 2, clear_mean: 30,
         failure_rate: 0.5, policy: dependency}}
"""


def _world_file(tmp_path, rows, horizon=300):
    text = WORLD.format(rows="\n".join("    " + r for r in rows), horizon=horizon)
    p = tmp_path / "w.yaml"
    p.write_text(text)
    return p


def test_run_of_a_world_only_scenario_runs_one_replication_with_all_outputs(tmp_path, capsys):
    import csv
    import json

    p = _world_file(tmp_path, ["..........", ".##.##.##.", "..........", ".##.##.##.",
                               ".........."])
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--seed", "3"]) == 0
    text = capsys.readouterr().out
    assert "one run of its world: 4 robots, 300 time units, policy dependency" in text
    assert "t = 150 of 300" in text  # progress
    names = {f.name for f in out.iterdir()}
    assert {"summary.json", "orders.csv", "log.csv", "layout.png", "animation.gif",
            "trajectories.npz"} <= names
    doc = json.loads((out / "summary.json").read_text())
    with open(out / "orders.csv") as f:
        delivered = sum(r["status"] == "delivered" for r in csv.DictReader(f))
    assert delivered == doc["deliveries"] > 0
    printed = [line.split() for line in text.splitlines() if line.split()[:1] == ["delivered"]]
    assert printed == [["delivered", str(delivered)]]
    assert doc["collisions"] == 0 and doc["deadlocks"] == 0


def test_run_of_a_large_world_skips_the_animation_and_says_so(tmp_path, capsys):
    p = _world_file(tmp_path, ["." * 60] * 45, horizon=40)
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out), "--seed", "1"]) == 0
    assert "no animation: the map has 2,700 cells" in capsys.readouterr().out
    assert not (out / "animation.gif").exists() and (out / "layout.png").exists()


def test_run_of_a_world_refuses_options_of_batches(tmp_path, capsys):
    p = _world_file(tmp_path, ["....", "...."])
    assert main(["run", str(p), "--delay", "2", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "apply to a scenario's batches of tasks" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()
