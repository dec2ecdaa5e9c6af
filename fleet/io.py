"""File I/O at the edge: reading scenario YAML files.

The only module of the package that imports ``yaml`` (lazily); the core works on plain data.
"""

from __future__ import annotations

from pathlib import Path

from fleet.errors import ScenarioError
from fleet.scenario import Scenario, scenario_from_dict

__all__ = ["load_scenario", "load_scenario_data", "yaml_value", "builtin_scenario", "SCENARIO_DIR"]

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"


def yaml_value(text: str) -> object:
    """A command-line value read as a YAML scalar or list (``600``, ``zipf``, ``[1, 2]``)."""
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"value {text!r} is not valid YAML") from exc


def load_scenario_data(path: str | Path) -> object:
    """The parsed YAML document of a scenario file (not validated)."""
    import yaml

    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read scenario ({exc.strerror})") from exc
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "somewhere"
        problem = getattr(exc, "problem", None) or "malformed YAML"
        raise ScenarioError(f"{p}: malformed YAML at {where}: {problem}") from exc


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; errors are one-line :class:`ScenarioError`\\ s."""
    p = Path(path)
    sc = scenario_from_dict(load_scenario_data(p), source=str(p), base=p.parent)
    if sc.world is not None:
        from fleet.world import world_from_dict

        world_from_dict(dict(sc.world), str(p))  # fail at load time, naming the field
    return sc


def builtin_scenario(name: str = "case_study") -> Path:
    """Path of a scenario shipped in ``scenarios/``."""
    p = SCENARIO_DIR / f"{name}.yaml"
    if not p.is_file():
        raise ScenarioError(f"built-in scenario {name!r} not found in {SCENARIO_DIR}")
    return p
