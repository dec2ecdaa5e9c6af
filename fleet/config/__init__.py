"""Configuration at the edge: what comes in from files and where results go.

The scenario file's schema (:mod:`~fleet.config.schema`), scenarios as validated plain data
(:mod:`~fleet.config.scenario`), YAML scenario files
(:mod:`~fleet.config.io`), MovingAI ``.map`` and ``.scen`` files (:mod:`~fleet.config.movingai`),
bounded and strictly decoded input files (:mod:`~fleet.config.inputs`) and output paths checked
before any work starts (:mod:`~fleet.config.outputs`).
"""

from fleet.config.inputs import (
    MAX_INPUT_BYTES,
    MAX_ROBOTS,
    MAX_SCENARIO_BYTES,
    MAX_TIME,
    read_text,
    shorten,
)
from fleet.config.io import (
    MAX_DEPTH,
    SCENARIO_DIR,
    builtin_scenario,
    load_scenario,
    load_scenario_data,
    yaml_value,
)
from fleet.config.movingai import parse_map, parse_scen, read_map, read_scen, scen_tasks
from fleet.config.outputs import check_new_file, check_new_folder, safe_name
from fleet.config.scenario import (
    GAIN_RANGE,
    Batch,
    Dynamics,
    Scenario,
    TimedEvent,
    scenario_from_dict,
)

__all__ = [
    "GAIN_RANGE",
    "MAX_DEPTH",
    "MAX_INPUT_BYTES",
    "MAX_ROBOTS",
    "MAX_SCENARIO_BYTES",
    "MAX_TIME",
    "SCENARIO_DIR",
    "Batch",
    "Dynamics",
    "Scenario",
    "TimedEvent",
    "builtin_scenario",
    "check_new_file",
    "check_new_folder",
    "load_scenario",
    "load_scenario_data",
    "parse_map",
    "parse_scen",
    "read_map",
    "read_scen",
    "read_text",
    "safe_name",
    "scen_tasks",
    "scenario_from_dict",
    "shorten",
    "yaml_value",
]
