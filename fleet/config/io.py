"""File I/O at the edge: reading scenario YAML files.

The only module of the package that imports ``yaml`` (lazily); the core works on plain data.

YAML is read with a safe loader (libyaml's where installed) that bounds the document: anchors
and aliases are allowed (to share a block), but the document with every alias written out may
weigh at most :data:`~fleet.config.inputs.MAX_SCENARIO_BYTES` (nodes plus scalar characters, about the
length of its text), it may not refer to itself, and it may nest at most :data:`MAX_DEPTH`
levels, aliases included. So an alias bomb of a few hundred bytes is refused before any value
is built or printed.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from fleet.config.inputs import MAX_SCENARIO_BYTES, read_text, shorten
from fleet.config.scenario import Scenario, scenario_from_dict
from fleet.errors import ScenarioError

__all__ = [
    "MAX_DEPTH",
    "load_scenario",
    "load_scenario_data",
    "yaml_value",
    "builtin_scenario",
    "SCENARIO_DIR",
]

SCENARIO_DIR = (Path(__file__).resolve().parent.parent / "scenarios").resolve()
"""The shipped scenarios: ``fleet/scenarios`` (in a checkout a link to ``scenarios/``, in a
wheel the files themselves)."""
MAX_DEPTH = 64
"""The deepest nesting of lists and mappings a YAML document may have."""


_EXPONENT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$")
"""Floats with an exponent, with or without a dot or the exponent's sign, as YAML 1.2 reads
them (with YAML 1.1's underscores between digits, as its other numbers have): ``1e9``,
``2.5e3``, ``.5E-3``. A text field given such a value reads it as that number's text
(``name: 1e3`` is ``'1000.0'``): quote it to keep it as written."""


def _weigh(node: Any, depth: int, memo: dict[int, int], open_: set[int]) -> int:
    """The weight of ``node`` with every alias written out: one per node plus the characters of
    each scalar; shared (aliased) nodes are weighed once and counted at every use."""
    key = id(node)
    if key in memo:
        return memo[key]
    if key in open_:
        raise ValueError("an alias refers to the node that contains it (a recursive document)")
    if depth > MAX_DEPTH:
        raise ValueError(f"nested more than {MAX_DEPTH} levels deep")
    value = node.value
    if isinstance(value, str):  # a scalar
        weight = 1 + len(value)
    else:
        open_.add(key)
        children = [c for pair in value for c in pair] if node.id == "mapping" else value
        weight = 1
        for child in children:
            weight += _weigh(child, depth + 1, memo, open_)
            if weight > MAX_SCENARIO_BYTES:
                break
        open_.discard(key)
    memo[key] = weight
    return weight


def _parse(text: str, where: str) -> object:
    """Parse ``text`` with the bounded safe loader; errors name ``where``, never the text."""
    import yaml

    base: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

    class _Loader(base):
        # YAML 1.1 (PyYAML) reads a float only with a dot and a signed exponent (1.0e+9):
        # 1e9, 3e2 and 2.5e3 were strings, and then "not a valid number". YAML 1.2 reads
        # them as floats, as JSON and Python do; so does this loader.
        def get_single_node(self) -> Any:
            node = super().get_single_node()
            if node is not None and _weigh(node, 0, {}, set()) > MAX_SCENARIO_BYTES:
                raise ValueError(f"with its aliases written out the document exceeds "
                                 f"{MAX_SCENARIO_BYTES / 2**20:g} MiB (an alias bomb?)")
            return node

    def check_depth() -> None:
        # On the event stream, which needs no recursion: libyaml's composer recurses in C and
        # crashes on deep nesting, the Python one runs out of stack.
        depth = 0
        for event in yaml.parse(text, Loader=base):
            if isinstance(event, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_DEPTH:
                    raise ValueError(f"nested more than {MAX_DEPTH} levels deep")
            elif isinstance(event, yaml.CollectionEndEvent):
                depth -= 1

    _Loader.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT, list("-+0123456789."))
    loader = _Loader(text)
    try:
        check_depth()
        return loader.get_single_data()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = str(exc.problem or exc.context)  # may quote a token (an alias, a tag): cut
        cut = problem if len(problem) <= 100 else problem[:100] + "..."
        raise ScenarioError(f"{where}: malformed YAML{at}: {cut}") from exc
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{where}: malformed YAML: {shorten(str(exc), 80)}") from exc
    except (ValueError, TypeError, AttributeError, OverflowError) as exc:
        # A constructor refused a scalar (a 5000-digit integer, month 13 of a date, ...).
        msg = str(exc).split("\n", 1)[0].split(";", 1)[0]
        raise ScenarioError(f"{where}: malformed YAML: {msg[:100]}") from exc
    finally:
        loader.dispose()


def yaml_value(text: str) -> object:
    """A command-line value read as a YAML scalar or list (``600``, ``zipf``, ``[1, 2]``)."""
    return _parse(text, f"value {shorten(text)}")


def load_scenario_data(path: str | Path) -> object:
    """The parsed YAML document of a scenario file (not validated)."""
    p = Path(path)
    return _parse(read_text(p, "scenario", MAX_SCENARIO_BYTES), str(p))


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; errors are one-line :class:`ScenarioError`\\ s."""
    p = Path(path)
    sc = scenario_from_dict(load_scenario_data(p), source=str(p), base=p.parent)
    if sc.world is not None:
        from fleet.operations.world import world_from_dict

        world_from_dict(dict(sc.world), str(p))  # fail at load time, naming the field
    return sc


def builtin_scenario(name: str = "case_study") -> Path:
    """Path of a scenario shipped in ``scenarios/``."""
    p = SCENARIO_DIR / f"{name}.yaml"
    if not p.is_file():
        raise ScenarioError(f"built-in scenario {name!r} not found in {SCENARIO_DIR}")
    return p
