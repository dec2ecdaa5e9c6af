"""The scenario schema (fleet/config/schema.py): the validator and the JSON Schema it publishes
(``fleet schema``) agree, checked with an independent JSON Schema validator (jsonschema)."""

import copy
import json
from pathlib import Path

import jsonschema
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cli import main
from fleet.config.io import load_scenario_data
from fleet.config.schema import json_schema, validate_document
from fleet.errors import ScenarioError
from fleet.operations.world import world_from_dict

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "scenarios").glob("*.yaml"))

DOC = {
    "name": "t",
    "layout": {"map": "...\n.#.\n...", "access": "above-below"},
    "batches": [{"at": 1.5, "tasks": [{"robot": 1, "start": 2, "item": 5, "goal": 8}]}],
    "events": [{"at": 3.0, "box": 4, "detect": "robot"}],
    "dynamics": {"gain": [1.0, 2.0], "stop_distance": 0.1},
    # (no orders, boxes or failures: the world's limit on expected events, which no JSON
    # Schema can state, stays out of the way)
    "world": {"fleet": 3, "horizon": 100.0, "arrival_rate": 0, "box_rate": 0,
              "failure_rate": 0, "dispatch": "fifo", "schedule": []},
}
FIELDS = [
    ("name",), ("description",), ("layout", "access"), ("layout", "shelves"),
    ("layout", "start_cells"), ("layout", "goal_cells"), ("batches", 0, "at"),
    *[("batches", 0, "tasks", 0, k) for k in ("robot", "start", "goal", "item", "position",
                                              "carrying")],
    ("events", 0, "at"), ("events", 0, "box"), ("events", 0, "detect"),
    ("dynamics", "gain"), ("dynamics", "stop_distance"), ("tasks",), ("batches",),
    ("layout", "map"), ("layout", "movingai"), ("batches", 0, "movingai_scen"),
    ("world",), *[("world", k) for k in ("fleet", "horizon", "dispatch", "schedule", "abc",
                                         "clear_mean", "policy", "colour")],
]
# JSON has no NaN or infinity, and JSON Schema counts 3.0 as an integer: values the two need
# not agree on are left out.
VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-3, 2 * 10**9),
    st.floats(allow_nan=False, allow_infinity=False).filter(lambda x: not x.is_integer()),
    st.sampled_from(["", "x", "robot", "immediate", "adjacent", "left", "top", "a" * 101,
                     "fifo", "shortest", "uniform", "5"]),
    st.lists(st.integers(-1, 9), max_size=3),
    st.lists(st.floats(0.001, 200).filter(lambda x: not x.is_integer()), max_size=3),
    st.dictionaries(st.sampled_from(["a", "at"]), st.integers(0, 3), max_size=2),
)


def _validator():
    schema = json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_the_schema_is_a_valid_json_schema():
    _validator()


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scenario_fits_the_json_schema(path):
    doc = load_scenario_data(path)
    _validator().validate(doc)
    validate_document(doc, str(path))


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(FIELDS), VALUES)
def test_the_validator_and_the_json_schema_agree(field, value):
    """One field of a valid document set to an arbitrary value: the validator accepts it
    exactly when jsonschema does."""
    doc = copy.deepcopy(DOC)
    node = doc
    for k in field[:-1]:
        node = node[k]
    node[field[-1]] = value
    by_schema = _validator().is_valid(doc)
    try:
        checked = validate_document(doc, "s.yaml")
        if checked.world is not None:  # (the world section is checked when it is used)
            world_from_dict(dict(checked.world), "s.yaml")
        ours = True
    except ScenarioError as exc:
        ours = False
        assert "\n" not in str(exc) and len(str(exc)) < 300
    assert ours == by_schema, (field, value)


def test_a_missing_or_unknown_key_is_refused_by_both():
    v = _validator()
    for doc in ({"layout": {"map": "..."}, "colour": 1}, {"tasks": []},
                {"layout": {"map": "..."}, "events": [{"at": 1}]},
                {"layout": {"map": "..."}, "events": [{"at": 1, "box": 2, "clear": 2}]}):
        assert not v.is_valid(doc)
        with pytest.raises(ScenarioError):
            validate_document(doc, "s.yaml")


def test_fleet_schema_prints_and_writes_the_schema(tmp_path, capsys):
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == json_schema()
    out = tmp_path / "scenario.schema.json"
    out.write_text("old")
    assert main(["schema", "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == json_schema()
    assert [p.name for p in tmp_path.iterdir()] == ["scenario.schema.json"]  # no temporary left


@pytest.mark.parametrize("where, message", [
    ("nodir/x.json", "does not exist"),
    ("", "is a folder, not a file"),
])
def test_fleet_schema_refuses_a_bad_out_in_one_line(tmp_path, capsys, where, message):
    assert main(["schema", "--out", str(tmp_path / where)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
