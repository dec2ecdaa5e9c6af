"""The bad-input corpus, continued (issue 11): command-line arguments and damaged outputs.

Options of every command, output folders, run folders and Monte Carlo stores that are not what
they claim: each must exit 2 with one line naming the problem (see :mod:`tests.test_bad_inputs`),
before any search or simulation.
"""

from __future__ import annotations

import pytest

from tests.test_bad_inputs import GRID, MC, OK, SUP, Files, check_case

CASES: list[tuple[str, Files, list[str], str]] = []


def _case(case_id: str, files: Files, argv: list[str], message: str) -> None:
    CASES.append((case_id, files, argv, message))


F = {"s.yaml": OK}
WF = {"s.yaml": OK + "world: {fleet: 2, horizon: 50}\n"}
_case("cli-no-command", F, [],
      "fleet: error: give a command: supervise, run, baseline, report or montecarlo")
_case("cli-unknown-command", F, ["fly"],
      "argument command: invalid choice: 'fly' (choose from 'run', 'supervise', 'baseline', 'repo")
_case("cli-scenario-missing", F, ["supervise", "{d}/nope.yaml"],
      '{d}/nope.yaml: cannot read scenario (No such file or directory)')
_case("cli-scenario-folder", F, ["supervise", "{d}"],
      '{d}: cannot read scenario (Is a directory)')
_case("cli-scenario-empty-name", F, ["supervise", ""],
      'the scenario path is empty (leave it out for the built-in case study)')
_case("cli-mode-unknown", F, SUP + ["--mode", "fast"],
      "argument --mode: invalid choice: 'fast' (choose from 'default', 'faithful') (see 'fleet --")
_case("cli-search-unknown", F, SUP + ["--search", "astar"],
      "argument --search: invalid choice: 'astar' (choose from 'auto', 'spacetime', 'clearance',")
_case("cli-d-scope-unknown", F, SUP + ["--mode", "faithful", "--d-scope", "both"],
      "argument --d-scope: invalid choice: 'both' (choose from 'global', 'local') (see 'fleet --h")
_case("cli-time-limit-negative", F, SUP + ["--time-limit=-1"],
      "argument --time-limit: expected a finite number from 0 to 1e+09, got '-1' (see 'fleet --h")
_case("cli-time-limit-nan", F, SUP + ["--time-limit", "nan"],
      "argument --time-limit: expected a finite number from 0 to 1e+09, got 'nan' (see 'fleet --")
_case("cli-time-limit-inf", F, SUP + ["--time-limit", "inf"],
      "argument --time-limit: expected a finite number from 0 to 1e+09, got 'inf' (see 'fleet --")
_case("cli-time-limit-text", F, SUP + ["--time-limit", "soon"],
      "argument --time-limit: expected a finite number, got 'soon' (see 'fleet --help')")
_case("cli-max-states-negative", F, SUP + ["--max-states=-5"],
      "argument --max-states: expected a whole number from 0 to 1e+12, got '-5' (see 'fleet --h")
_case("cli-baseline-max-states-negative", F, ["baseline", "{s}", "--max-states=-5"],
      "argument --max-states: expected a whole number from 0 to 1e+12, got '-5' (see 'fleet --h")
_case("cli-max-states-float", F, SUP + ["--max-states", "1.5"],
      "argument --max-states: expected a whole number, got '1.5' (see 'fleet --help')")
_case("cli-batches-text", F, SUP + ["--batches", "two"],
      "argument --batches: expected a whole number, got 'two' (see 'fleet --help')")
_case("cli-batches-too-many", F, SUP + ["--batches", "2"],
      "--batches 2: {d}/s.yaml has 1 batch of tasks")
_case("cli-baseline-batches-too-many", F, ["baseline", "{s}", "--batches", "5"],
      "--batches 5: {d}/s.yaml has 1 batch of tasks")
_case("cli-seed-text", F, SUP + ["--seed", "abc"],
      "argument --seed: invalid int value: 'abc' (see 'fleet --help')")
_case("cli-export-unknown-ext", F, SUP + ["--export", "{d}/x.png"],
      '--export {d}/x.png: unknown format (use a .gen or .dot file)')
_case("cli-export-no-ext", F, SUP + ["--export", "{d}/x"],
      '--export {d}/x: unknown format (use a .gen or .dot file)')
_case("cli-export-folder", F, SUP + ["--export", "{d}"],
      '--export {d}: is a folder, not a file')
_case("cli-monolithic-many", {"s.yaml": GRID + "tasks: [" + ", ".join(f"{{robot: {r}, start: 1, goal: 8}}" for r in range(1, 8)) + "]\n"}, SUP + ["--monolithic"],
      '--monolithic with 7 robots: the synchronous product is exponential; use at most 5 robots (')
_case("run-policy-unknown", F, ["run", "{s}", "--out", "{d}/o", "--policy", "chaos"],
      "argument --policy: invalid choice: 'chaos' (choose from 'rounds', 'dependency') (see 'flee")
_case("run-speed-min-above-max", F, ["run", "{s}", "--out", "{d}/o", "--speed-min", "2", "--speed-max", "1"],
      '--speed-min 2.0 / --speed-max 1.0: need 0 < min <= max')
_case("run-seed-text", F, ["run", "{s}", "--out", "{d}/o", "--seed", "x"],
      "argument --seed: invalid int value: 'x' (see 'fleet --help')")
_case("run-out-empty", F, ["run", "{s}", "--out", ""],
      '--out: the path is empty (leave the option out for the default)')
_case("run-mode-unknown", F, ["run", "{s}", "--out", "{d}/o", "--mode", "x"],
      "argument --mode: invalid choice: 'x' (choose from 'default', 'faithful') (see 'fleet --hel")
_case("baseline-method-unknown", F, ["baseline", "{s}", "--method", "magic"],
      "unrecognized arguments: --method magic (see 'fleet --help')")
_case("baseline-time-limit-negative", F, ["baseline", "{s}", "--time-limit=-3"],
      "argument --time-limit: expected a finite number from 0.001 to 86400, got '-3' (see 'fleet")
_case("baseline-world-only", {"s.yaml": GRID + "world: {fleet: 2}\n"}, ["baseline", "{s}"],
      "no batches of tasks to plan (a stochastic world only); run it with 'fleet run {d}/s")
_case("report-missing-folder", F, ["report", "{d}/nothing"],
      '{d}/nothing: no such run folder')
_case("report-a-file", F, ["report", "{s}"],
      'no such run folder')
_case("report-empty-folder", {"e/": ""}, ["report", "{d}/e"],
      '{d}/e: not a fleet run folder (missing summary.json)')
_case("report-summary-garbage", {"r/": "", "r/summary.json": "not json{"}, ["report", "{d}/r"],
      '{d}/r: run files are damaged (Expecting value: line 1 column 1 (char 0))')
_case("report-summary-truncated", {"r/": "", "r/summary.json": '{"scenario": "x", "orders": '}, ["report", "{d}/r"],
      '{d}/r: run files are damaged (Expecting value: line 1 column 29 (char 28))')
_case("report-summary-binary", {"r/": "", "r/summary.json": b"\xff\xfe\x00\x01"}, ["report", "{d}/r"],
      "{d}/r: run files are damaged ('utf-8' codec can't decode byte 0xff in position 0: invalid")
_case("report-summary-number", {"r/": "", "r/summary.json": "42"}, ["report", "{d}/r"],
      '{d}/r: not a fleet run folder (missing orders.csv)')
_case("report-summary-null", {"r/": "", "r/summary.json": "null"}, ["report", "{d}/r"],
      '{d}/r: not a fleet run folder (missing orders.csv)')
_case("report-sqlite-zero", {"r/": "", "r/runs.sqlite": b""}, ["report", "{d}/r"],
      '{d}/r: runs.sqlite is not a fleet montecarlo store (no such table: meta)')
_case("report-sqlite-garbage", {"r/": "", "r/runs.sqlite": b"SQLite format 3\x00" + b"\x01" * 300}, ["report", "{d}/r"],
      '{d}/r: runs.sqlite is not a fleet montecarlo store (file is not a database)')
_case("report-time-unit-zero", F, ["report", "{d}", "--time-unit", "0"],
      "argument --time-unit: expected a finite number from 1e-06 to 86400, got '0' (see 'fleet --")
_case("report-time-unit-negative", F, ["report", "{d}", "--time-unit=-1"],
      "argument --time-unit: expected a finite number from 1e-06 to 86400, got '-1' (see 'fleet -")
_case("mc-runs-zero", WF, ["montecarlo", "{s}", "--runs", "0", "--out", "{d}/o"],
      '--runs 0 must be between 1 and 100,000')
_case("mc-runs-text", WF, ["montecarlo", "{s}", "--runs", "ten", "--out", "{d}/o"],
      "argument --runs: invalid int value: 'ten' (see 'fleet --help')")
_case("mc-jobs-zero", WF, MC + ["--jobs", "0"],
      '--jobs 0 must be between 1 and 1024')
_case("mc-jobs-negative", WF, MC + ["--jobs=-2"],
      '--jobs -2 must be between 1 and 1024')
_case("mc-seed-text", WF, MC + ["--seed", "s"],
      "argument --seed: invalid int value: 's' (see 'fleet --help')")
_case("mc-set-no-equals", WF, MC + ["--set", "world.fleet"],
      "--set 'world.fleet': expected key=value")
_case("mc-set-unknown-key", WF, MC + ["--set", "world.colour=red"],
      "{d}/s.yaml with --set world.colour=red: world: unknown key 'colour' (allowed: abc, arriv")
_case("mc-set-bad-yaml", WF, MC + ["--set", "world.fleet=[1,"],
      "value '[1,': malformed YAML at line 2, column 1: did not find expected node content")
_case("mc-set-bad-value", WF, MC + ["--set", "world.fleet=many"],
      "{d}/s.yaml with --set world.fleet=many: world.fleet: Input should be a valid integer, got")
_case("mc-set-not-world", WF, MC + ["--set", "layout.map=x"],
      "{d}/s.yaml with --set layout.map=x: layout '{d}/s.yaml': unknown map character 'x' at row")
_case("mc-set-on-a-bad-file", {"s.yaml": OK + "world: {fleet: 0, horizon: 50}\n"},
      MC + ["--set", "world.horizon=60"],
      "fleet: error: {d}/s.yaml: world.fleet: Input should be greater than or equal to 1, got 0")
_case("mc-set-mends-the-file-and-breaks-another",
      {"s.yaml": OK + "world: {fleet: 0, horizon: 50}\n"},
      MC + ["--set", "world.fleet=2", "--set", "world.horizon=-1"],
      "{d}/s.yaml with --set world.fleet=2 --set world.horizon=-1: world.horizon: Input should ")
_case("mc-set-empty-key", WF, MC + ["--set", "=3"],
      "--set '=3': bad key ''")
_case("mc-sweep-no-values", WF, MC + ["--sweep", "world.fleet="],
      '--sweep world.fleet=: no values')
_case("mc-sweep-no-equals", WF, MC + ["--sweep", "world.fleet"],
      "--sweep 'world.fleet': expected key=value")
_case("mc-sweep-bad-value", WF, MC + ["--sweep", "world.fleet=2,x"],
      "{d}/s.yaml with --sweep world.fleet=x: world.fleet: Input should be a valid integer, got")
_case("mc-sweep-unknown-key", WF, MC + ["--sweep", "world.colour=1,2"],
      "{d}/s.yaml with --sweep world.colour=1: world: unknown key 'colour' (allowed: abc, arriv")
_case("mc-sweep-twice-key", WF, MC + ["--sweep", "world.fleet=2,3", "--sweep", "world.fleet=4,5"],
      '--sweep given 2 times: a batch sweeps one key (got world.fleet=2,3, world.fleet=4,5)')
_case("mc-no-world", F, MC,
      "no 'world' section: fleet montecarlo needs a stochastic world")
_case("mc-resume-no-out", WF, ["montecarlo", "{s}", "--resume"],
      '--resume needs --out FOLDER: the batch to complete')
_case("mc-resume-missing-folder", WF, ["montecarlo", "{s}", "--resume", "--out", "{d}/none"],
      '--resume: {d}/none holds no batch to resume (runs.sqlite missing)')
_case("mc-resume-not-a-batch", {**WF, "o/": "", "o/x.txt": "hello"}, ["montecarlo", "--resume", "--out", "{d}/o"],
      '--resume: {d}/o holds no batch to resume (runs.sqlite missing)')
_case("mc-resume-sqlite-zero", {**WF, "o/": "", "o/runs.sqlite": b""}, ["montecarlo", "--resume", "--out", "{d}/o"],
      '{d}/o: runs.sqlite lacks the table(s) meta, runs, orders, unfinished, recomputations, faul')
_case("mc-resume-sqlite-garbage", {**WF, "o/": "", "o/runs.sqlite": b"garbage" * 100}, ["montecarlo", "--resume", "--out", "{d}/o"],
      '{d}/o: runs.sqlite is not a fleet montecarlo store (file is not a database)')
_case("mc-resume-file", {**WF, "o": "x"}, ["montecarlo", "--resume", "--out", "{d}/o"],
      '--resume: {d}/o holds no batch to resume (runs.sqlite missing)')
_case("mc-scenario-and-nothing", WF, ["montecarlo", "--runs", "1"],
      'montecarlo: give a scenario file (or --resume --out FOLDER to complete a batch)')
_case("mc-out-exists", {**WF, "o/": "", "o/a": "x"}, ["montecarlo", "{s}", "--runs", "1", "--out", "{d}/o"],
      '--out {d}/o: the folder already exists (use --resume to complete it)')

@pytest.mark.parametrize(("files", "argv", "message"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_argument_is_one_line_exit_2(tmp_path, capsys, files, argv, message):
    check_case(tmp_path, capsys, files, argv, message)


def test_the_corpus_holds_at_least_200_cases():
    """Issue 11 asks for 200 bad inputs at least, each its own id."""
    import tests.test_bad_fields as fields
    import tests.test_bad_inputs as inputs

    ids = [c[0] for corpus in (inputs.CASES, fields.CASES, CASES) for c in corpus]
    assert len(ids) >= 200 and len(set(ids)) == len(ids)
