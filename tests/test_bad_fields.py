"""The bad-input corpus, continued (issue 11): a scenario's fields one by one.

Tasks, layouts, MovingAI maps and scenario files, batches, events, the world and the dynamics:
each case a small scenario with one field wrong, run through ``fleet supervise``; each must exit 2
with one line naming the field (see :mod:`tests.test_bad_inputs`).
"""

from __future__ import annotations

import pytest

from tests.test_bad_inputs import (
    GRID,
    MAP,
    OK,
    ON_MAP,
    SCEN,
    SUP,
    TASK,
    Files,
    _movingai,
    _world,
    check_case,
)

CASES: list[tuple[str, Files, list[str], str]] = []


def _case(case_id: str, files: Files, argv: list[str], message: str) -> None:
    CASES.append((case_id, files, argv, message))


def T(body):  # noqa: N802 - a short name for the table below
    return {"s.yaml": GRID + "tasks: [" + body + "]\n"}


_case("task-no-robot", T("{start: 1, goal: 8}"), SUP,
      "tasks[0]: missing key 'robot'")
_case("task-no-start", T("{robot: 1, goal: 8}"), SUP,
      "tasks[0]: missing key 'start'")
_case("task-no-goal", T("{robot: 1, start: 1}"), SUP,
      "tasks[0]: missing key 'goal'")
_case("task-start-not-start-cell", T("{robot: 1, start: 4, goal: 8}"), SUP,
      'tasks[0]: robot 1: start cell 4 is not one of the start cells')
_case("task-goal-not-goal-cell", T("{robot: 1, start: 1, goal: 2}"), SUP,
      'tasks[0]: robot 1: goal cell 2 is not one of the goal cells')
_case("task-start-wall", T("{robot: 1, start: 5, goal: 8}"), SUP,
      'tasks[0]: robot 1: start cell 5 is not an aisle cell')
_case("task-start-out-of-range", T("{robot: 1, start: 99, goal: 8}"), SUP,
      'tasks[0]: robot 1: start cell 99 is outside 1..9')
_case("task-start-zero", T("{robot: 1, start: 0, goal: 8}"), SUP,
      'tasks[0]: robot 1: start cell 0 is outside 1..9')
_case("task-start-negative", T("{robot: 1, start: -3, goal: 8}"), SUP,
      'tasks[0]: robot 1: start cell -3 is outside 1..9')
_case("task-start-float", T("{robot: 1, start: 1.5, goal: 8}"), SUP,
      'tasks[0].start: expected an integer, got 1.5')
_case("task-start-bool", T("{robot: 1, start: true, goal: 8}"), SUP,
      'tasks[0].start: expected an integer, got True')
_case("task-start-text", T("{robot: 1, start: one, goal: 8}"), SUP,
      "tasks[0].start: expected an integer, got 'one'")
_case("task-start-list", T("{robot: 1, start: [1], goal: 8}"), SUP,
      'tasks[0].start: expected an integer, got [1]')
_case("task-item-aisle", T("{robot: 1, start: 1, item: 4, goal: 8}"), SUP,
      'tasks[0]: robot 1: item cell 4 is not a shelf cell')
_case("task-item-out-of-range", T("{robot: 1, start: 1, item: 50, goal: 8}"), SUP,
      'tasks[0]: robot 1: item cell 50 is not a shelf cell')
_case("task-item-text", T("{robot: 1, start: 1, item: x, goal: 8}"), SUP,
      "tasks[0].item: expected an integer, got 'x'")
_case("task-position-wall", T("{robot: 1, start: 1, goal: 8, position: 5}"), SUP,
      'tasks[0]: robot 1: position 5 is not an aisle cell')
_case("task-position-out", T("{robot: 1, start: 1, goal: 8, position: 10}"), SUP,
      'tasks[0]: robot 1: position 10 is not an aisle cell')
_case("task-robot-zero", T("{robot: 0, start: 1, goal: 8}"), SUP,
      'tasks[0].robot: must be >= 1, got 0')
_case("task-robot-negative", T("{robot: -1, start: 1, goal: 8}"), SUP,
      'tasks[0].robot: must be >= 1, got -1')
_case("task-robot-float", T("{robot: 1.5, start: 1, goal: 8}"), SUP,
      'tasks[0].robot: expected an integer, got 1.5')
_case("task-robot-text", T("{robot: r1, start: 1, goal: 8}"), SUP,
      "tasks[0].robot: expected an integer, got 'r1'")
_case("task-robot-twice", T("{robot: 1, start: 1, goal: 8}, {robot: 1, start: 3, goal: 9}"), SUP,
      'tasks[1].robot: duplicate robot id 1 (also tasks[0])')
_case("task-unknown-field", T("{robot: 1, start: 1, goal: 8, colour: red}"), SUP,
      "tasks[0]: unknown key 'colour' (allowed: carrying, goal, item, position, robot, start)")
_case("task-carrying-text", T("{robot: 1, start: 1, goal: 8, item: 5, carrying: maybe}"), SUP,
      "tasks[0].carrying: expected true or false, got 'maybe'")
_case("task-not-mapping", T("7"), SUP,
      'tasks[0]: expected a mapping, got int 7')
_case("tasks-not-list", {"s.yaml": GRID + "tasks: {robot: 1}\n"}, SUP,
      'tasks: expected a list, got dict')
_case("tasks-null", {"s.yaml": GRID + "tasks:\n"}, SUP,
      'tasks: expected a list, got NoneType None')
_case("tasks-and-batches", {"s.yaml": OK + "batches: [{tasks: []}]\n"}, SUP,
      "top level: give 'tasks' or 'batches', not both")
_case("doc-list", {"s.yaml": "- a\n- b\n"}, SUP,
      "top level: expected a mapping, got list ['a', 'b']")
_case("doc-scalar", {"s.yaml": "hello\n"}, SUP,
      "top level: expected a mapping, got str 'hello'")
_case("doc-empty", {"s.yaml": ""}, SUP,
      'top level: expected a mapping, got NoneType None')
_case("doc-two", {"s.yaml": OK + "---\n" + OK}, SUP,
      'malformed YAML at line 3, column 1: but found another document')
_case("doc-unknown-key", {"s.yaml": OK + "colour: red\n"}, SUP,
      "top level: unknown key 'colour' (allowed: batches, description, dynamics, events, layout,")
_case("doc-tabs", {"s.yaml": "layout:\n\t map: x\n"}, SUP,
      'malformed YAML at line 2, column 1: found character that cannot start any token')
_case("doc-bad-indent", {"s.yaml": "layout:\n  map: x\n weird: 1\n"}, SUP,
      'malformed YAML at line 3, column 2: did not find expected key')
_case("doc-int-key", {"s.yaml": OK + "3: x\n"}, SUP,
      "top level: unknown key '3' (allowed: batches, description, dynamics, events, layout, name,")
_case("layout-missing", {"s.yaml": TASK}, SUP,
      "top level: missing key 'layout'")
_case("layout-not-mapping", {"s.yaml": "layout: 5\n" + TASK}, SUP,
      'layout: expected a mapping, got int 5')
_case("layout-both", {"s.yaml": 'layout: {map: "...", movingai: m.map}\n' + TASK, "m.map": MAP}, SUP,
      "layout: give exactly one of 'map' (ASCII) or 'movingai' (a .map file)")
_case("layout-neither", {"s.yaml": "layout: {access: adjacent}\n" + TASK}, SUP,
      "layout: give exactly one of 'map' (ASCII) or 'movingai' (a .map file)")
_case("layout-unknown-key", {"s.yaml": 'layout: {map: "...\\n.#.\\n...", size: 3}\n' + TASK}, SUP,
      "layout: unknown key 'size' (allowed: access, goal_cells, map, movingai, shelves, start_cel")
_case("layout-map-not-text", {"s.yaml": "layout: {map: [1, 2]}\n" + TASK}, SUP,
      'layout.map: expected a multi-line string, got [1, 2]')
_case("layout-map-ragged", {"s.yaml": 'layout: {map: "...\\n.#\\n..."}\n' + TASK}, SUP,
      "layout '{d}/s.yaml': row 2 has 2 characters, row 1 has 3")
_case("layout-map-empty", {"s.yaml": 'layout: {map: ""}\n' + TASK}, SUP,
      "layout '{d}/s.yaml': the map has no rows")
_case("layout-access-unknown", {"s.yaml": 'layout: {map: "...\\n.#.\\n...", access: sideways}\n' + TASK}, SUP,
      "layout.access: 'sideways' is not one of above-below, adjacent")
_case("layout-start-cells-out", {"s.yaml": 'layout: {map: "...\\n.#.\\n...", start_cells: [99]}\n' + TASK}, SUP,
      "layout '{d}/s.yaml': start cell 99 is not an aisle cell")
_case("layout-start-cells-text", {"s.yaml": 'layout: {map: "...\\n.#.\\n...", start_cells: abc}\n' + TASK}, SUP,
      "layout.start_cells: 'abc' is not a list of cells or one of left, right, top, bottom")
_case("layout-goal-cells-wall", {"s.yaml": 'layout: {map: "...\\n.#.\\n...", goal_cells: [5]}\n' + TASK}, SUP,
      "layout '{d}/s.yaml': goal cell 5 is not an aisle cell")
_case("movingai-missing-file", {"s.yaml": ON_MAP}, SUP,
      "layout.movingai: file 'm.map' does not exist")
_case("movingai-is-folder", {"s.yaml": ON_MAP, "m.map/": ""}, SUP,
      "layout.movingai: file 'm.map' is a folder")
_case("movingai-no-map-line", {"s.yaml": ON_MAP, "m.map": "type octile\nheight 1\nwidth 3\n...\n"}, SUP,
      "m.map: no 'map' line in the MovingAI header")
_case("movingai-few-rows", {"s.yaml": ON_MAP, "m.map": _movingai("height 3\nwidth 3\n", ["..."])}, SUP,
      'm.map: header says height 3, found 1 rows')
_case("movingai-long-row", {"s.yaml": ON_MAP, "m.map": _movingai("height 1\nwidth 3\n", ["....."])}, SUP,
      'm.map: row 1 has 5 characters, width is 3')
_case("movingai-bad-char", {"s.yaml": ON_MAP, "m.map": _movingai("height 1\nwidth 3\n", [".x."])}, SUP,
      "m.map: unknown map character 'x' at row 1, column 2")
_case("movingai-empty-file", {"s.yaml": ON_MAP, "m.map": ""}, SUP,
      "m.map: no 'map' line in the MovingAI header")
_case("movingai-not-text-name", {"s.yaml": "layout: {movingai: 5}\n"}, SUP,
      'layout.movingai: expected a file path, got 5')
def B(body):  # noqa: N802 - a short name for the table below
    return {"s.yaml": GRID + "batches: " + body + "\n"}


_case("batches-not-list", B("{at: 0}"), SUP,
      'batches: expected a list, got dict')
_case("batch-not-mapping", B("[3]"), SUP,
      'batches[0]: expected a mapping, got int 3')
_case("batch-unknown-key", B("[{at: 0, tasks: [], when: 1}]"), SUP,
      "batches[0]: unknown key 'when' (allowed: at, movingai_scen, tasks)")
_case("batch-at-text", B("[{at: soon, tasks: []}]"), SUP,
      "batches[0].at: expected a number, got 'soon'")
_case("batch-at-negative", B("[{at: -5, tasks: []}]"), SUP,
      'batches[0].at: must be a finite number from 0 to 1e+09, got -5')
_case("batch-tasks-not-list", B("[{at: 0, tasks: 5}]"), SUP,
      'batches[0].tasks: expected a list, got int 5')
_case("batch-robot-twice-across", B("[{at: 0, tasks: [{robot: 1, start: 1, goal: 8}]}, {at: 5, tasks: [{robot: 1, start: 3, goal: 9}]}]"), SUP,
      'batches[1].tasks[0].robot: duplicate robot id 1 (also batches[0].tasks[0])')
def S(scen, extra=""):  # noqa: N802 - a short name for the table below
    return {"s.yaml": ON_MAP + "batches: [{movingai_scen: {file: x.scen" + extra + "}}]\n", "m.map": MAP, "x.scen": scen}


_case("scen-missing-file", {"s.yaml": ON_MAP + "batches: [{movingai_scen: {file: x.scen, count: 1}}]\n", "m.map": MAP}, SUP,
      "batches[0].movingai_scen.file: file 'x.scen' does not exist")
_case("scen-count-zero", S(SCEN, ", count: 0"), SUP,
      'batches[0].movingai_scen.count: must be >= 1, got 0')
_case("scen-count-negative", S(SCEN, ", count: -2"), SUP,
      'batches[0].movingai_scen.count: must be >= 1, got -2')
_case("scen-count-too-many", S(SCEN, ", count: 5"), SUP,
      'batches[0].movingai_scen: scenario has 2 agents, 5 were asked for')
_case("scen-count-text", S(SCEN, ", count: all"), SUP,
      "batches[0].movingai_scen.count: expected an integer, got 'all'")
_case("scen-on-grid-text", S(SCEN, ", count: 1, on_grid: perhaps"), SUP,
      "batches[0].movingai_scen.on_grid: expected true or false, got 'perhaps'")
_case("scen-unknown-key", S(SCEN, ", count: 1, shuffle: true"), SUP,
      "batches[0].movingai_scen: unknown key 'shuffle' (allowed: count, file, on_grid)")
_case("scen-few-fields", S("version 1\n0 m.map 3 2 0 0 2\n", ", count: 1"), SUP,
      'batches[0].movingai_scen: x.scen: line 2 has 7 fields, expected 9')
_case("scen-coords-text", S("version 1\n0 m.map 3 2 a 0 2 1 3\n", ", count: 1"), SUP,
      'batches[0].movingai_scen: x.scen: line 2: coordinates are not integers')
_case("scen-coords-outside", S("version 1\n0 m.map 3 2 7 0 2 1 3\n", ", count: 1"), SUP,
      'batches[0].movingai_scen: m.map: coordinate (7, 0) is outside the map')
_case("scen-coords-negative", S("version 1\n0 m.map 3 2 -1 0 2 1 3\n", ", count: 1"), SUP,
      'batches[0].movingai_scen: m.map: coordinate (-1, 0) is outside the map')
_case("scen-on-wall", {"s.yaml": ON_MAP + "batches: [{movingai_scen: {file: x.scen, count: 1}}]\n", "m.map": _movingai("height 2\nwidth 3\n", ["@..", "..."]), "x.scen": SCEN}, SUP,
      'batches[0].movingai_scen: m.map: coordinate (0, 0) is an obstacle')
_case("scen-empty", S("version 1\n", ", count: 1"), SUP,
      'batches[0].movingai_scen: scenario has 0 agents, 1 were asked for')
_case("scen-size-mismatch", S("version 1\n0 m.map 30 20 0 0 2 1 3\n", ", count: 1"), SUP,
      "batches[0].movingai_scen: x.scen: line 2 is for a map of width '30' and height '20'; the m")
_case("scen-outside-folder", {"s.yaml": ON_MAP + "batches: [{movingai_scen: {file: /etc/hostname, count: 1}}]\n", "m.map": MAP}, SUP,
      "batches[0].movingai_scen.file: file '/etc/hostname' is outside the scenario's folder (map")
def E(body):  # noqa: N802 - a short name for the table below
    return {"s.yaml": OK + "events: " + body + "\n"}


_case("events-not-list", E("{at: 1, box: 4}"), SUP,
      'events: expected a list, got dict')
_case("event-not-mapping", E("[4]"), SUP,
      'events[0]: expected a mapping, got int 4')
_case("event-unknown-kind", E("[{at: 1, flood: 4}]"), SUP,
      "events[0]: unknown key 'flood' (allowed: at, box, clear, detect, failure)")
_case("event-two-kinds", E("[{at: 1, box: 4, failure: 1}]"), SUP,
      'events[0]: give exactly one of box, clear, failure')
_case("event-no-at", E("[{box: 4}]"), SUP,
      "events[0]: missing key 'at'")
_case("event-box-wall", E("[{at: 1, box: 5}]"), SUP,
      'events[0].box: cell 5 is not an aisle cell')
_case("event-box-outside", E("[{at: 1, box: 99}]"), SUP,
      'events[0].box: cell 99 is not an aisle cell')
_case("event-box-text", E("[{at: 1, box: here}]"), SUP,
      "events[0].box: expected an integer, got 'here'")
_case("event-detect-unknown", E("[{at: 1, box: 4, detect: psychic}]"), SUP,
      "events[0].detect: 'psychic' is not one of robot, immediate")
_case("event-failure-unknown-robot", E("[{at: 1, failure: 7}]"), SUP,
      'events[0].failure: robot 7 does not exist')
_case("event-failure-at-start", E("[{at: 0, failure: 1}]"), SUP,
      "events[0]: robot 1 fails at t = 0; fleet supervise plans the fleet as it starts")
_case("event-unknown-key", E("[{at: 1, box: 4, colour: red}]"), SUP,
      "events[0]: unknown key 'colour' (allowed: at, box, clear, detect, failure)")
_case("world-not-mapping", {"s.yaml": OK + "world: 5\n"}, SUP,
      'world: expected a mapping, got 5')
_case("world-unknown-key", _world(colour="red"), SUP,
      "world: unknown key 'colour' (allowed: abc, arrival_rate, batching_window, box_rate, clear_")
_case("world-fleet-zero", _world(fleet="0"), SUP,
      'world.fleet: Input should be greater than or equal to 1, got 0')
_case("world-fleet-negative", _world(fleet="-3"), SUP,
      'world.fleet: Input should be greater than or equal to 1, got -3')
_case("world-fleet-float", _world(fleet="2.5"), SUP,
      'world.fleet: Input should be a valid integer, got 2.5')
_case("world-fleet-text", _world(fleet="many"), SUP,
      "world.fleet: Input should be a valid integer, got 'many'")
_case("world-policy-unknown", _world(policy="chaos"), SUP,
      "world.policy: Input should be 'rounds' or 'dependency', got 'chaos'")
_case("world-dispatch-unknown", _world(dispatch="random-ish"), SUP,
      "world.dispatch: 'random-ish' is not one of fifo, shortest")
_case("world-popularity-unknown", _world(popularity="famous"), SUP,
      "world.popularity: Input should be 'uniform', 'zipf' or 'abc', got 'famous'")
_case("world-horizon-text", _world(horizon="long"), SUP,
      "world.horizon: Input should be a valid number, got 'long'")
_case("world-arrival-negative", _world(arrival_rate="-1"), SUP,
      'world.arrival_rate: Input should be greater than or equal to 0, got -1')
_case("world-box-rate-negative", _world(box_rate="-1"), SUP,
      'world.box_rate: Input should be greater than or equal to 0, got -1')
_case("world-failure-rate-negative", _world(failure_rate="-0.1"), SUP,
      'world.failure_rate: Input should be greater than or equal to 0, got -0.1')
_case("world-rate-table-text", _world(rate_table="busy"), SUP,
      "world.rate_table: Input should be a valid tuple, got 'busy'")
_case("world-schedule-text", _world(schedule="often"), SUP,
      "world.schedule: Input should be a valid tuple, got 'often'")
_case("world-abc-short", _world(popularity="abc", abc="[0.5, 0.5]"), SUP,
      'world.abc.2: Field required, got [0.5, 0.5]')
_case("world-zipf-negative", _world(zipf_s="-1"), SUP,
      'world.zipf_s: Input should be greater than or equal to 0, got -1')
_case("world-return-negative", _world(return_mean="-5"), SUP,
      'world.return_mean: Input should be greater than or equal to 0, got -5')
_case("world-clear-negative", _world(clear_mean="-5"), SUP,
      'world.clear_mean: Input should be greater than or equal to 0, got -5')
_case("world-window-negative", _world(batching_window="-1"), SUP,
      'world.batching_window: Input should be greater than or equal to 0, got -1')
_case("world-time-unit-negative", _world(time_unit_seconds="-1"), SUP,
      'world.time_unit_seconds: Input should be greater than or equal to 0.000001, got -1')
_case("world-fleet-bool", _world(fleet="true"), SUP,
      'world.fleet: expected a number or text, got True')
def D(body):  # noqa: N802 - a short name for the table below
    return {"s.yaml": OK + "dynamics: " + body + "\n"}


_case("dynamics-not-mapping", D("7"), SUP,
      'dynamics: expected a mapping, got int 7')
_case("dynamics-unknown-key", D("{mass: 3}"), SUP,
      "dynamics: unknown key 'mass' (allowed: gain, stop_distance)")
_case("dynamics-gain-short", D("{gain: [1]}"), SUP,
      'dynamics.gain: expected two diagonal entries, got [1]')
_case("dynamics-gain-long", D("{gain: [1, 1, 1]}"), SUP,
      'dynamics.gain: expected two diagonal entries, got [1, 1, 1]')
_case("dynamics-gain-text", D("{gain: strong}"), SUP,
      "dynamics.gain: expected a list, got str 'strong'")
_case("dynamics-gain-negative", D("{gain: [-1, 1]}"), SUP,
      'dynamics.gain[0]: must be a finite number from 0.01 to 100, got -1')
_case("dynamics-stop-zero", D("{stop_distance: 0}"), SUP,
      'dynamics.stop_distance: must be a finite number in (0, 0.5), got 0.0')
_case("dynamics-stop-large", D("{stop_distance: 0.6}"), SUP,
      'dynamics.stop_distance: must be a finite number from 0 to 0.5, got 0.6')
_case("dynamics-umax-negative", D("{u_max: -1}"), SUP,
      "dynamics: unknown key 'u_max' (allowed: gain, stop_distance)")
_case("dynamics-umax-nan", D("{u_max: .nan}"), SUP,
      "dynamics: unknown key 'u_max' (allowed: gain, stop_distance)")
_case("dynamics-umax-text", D("{u_max: fast}"), SUP,
      "dynamics: unknown key 'u_max' (allowed: gain, stop_distance)")

@pytest.mark.parametrize(("files", "argv", "message"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_field_is_one_line_exit_2(tmp_path, capsys, files, argv, message):
    check_case(tmp_path, capsys, files, argv, message)
