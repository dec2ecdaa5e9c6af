"""The scenario file's schema, declared once (pydantic): validation and the JSON Schema.

:class:`ScenarioDoc` and the models under it say what a scenario may hold: every key, its
type, its range (numbers finite, times from 0 to :data:`~fleet.config.inputs.MAX_TIME`, integers
at most 1e9), list sizes. :func:`validate_document` checks a parsed YAML document against it and
turns the first problem into a one-line :class:`~fleet.errors.ScenarioError` naming the field
(``batches[0].tasks[2].item``) and a short prefix of the bad value; :func:`json_schema` is what
``fleet schema`` prints, for editors that check YAML as it is typed. What needs the layout
(cells that exist, positions on distinct cells, robots that exist) is checked afterwards by
:func:`fleet.config.scenario.scenario_from_dict`, the world section by
:func:`fleet.operations.world.world_from_dict` (its schema is included here).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from typing import Annotated, Any, Literal

from annotated_types import Ge, Gt, Le, Lt, MaxLen
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    WithJsonSchema,
    model_validator,
)
from pydantic_core import PydanticCustomError

from fleet.config.inputs import MAX_TIME, shorten
from fleet.errors import ScenarioError

__all__ = [
    "GAIN_RANGE",
    "MAX_EVENTS",
    "MAX_INT",
    "SIDES",
    "ScenarioDoc",
    "json_schema",
    "validate_document",
]

MAX_INT = 10**9
"""No robot id, cell or count of a scenario is larger."""
MAX_EVENTS = 100_000
"""The most timed events of a scenario."""
MAX_NAME, MAX_DESCRIPTION = 100, 10_000
GAIN_RANGE = (0.01, 100.0)
"""Allowed diagonal entries of ``dynamics.gain`` (smaller ones make moves take ages to integrate)."""
SIDES = ("left", "right", "top", "bottom")
"""Names of a layout side for ``start_cells`` / ``goal_cells``: the aisle cells of the outermost
column or row on that side that has any (workstations along the map's edge)."""


def _fail(message: str, value: Any) -> PydanticCustomError:
    # (the value is shortened here, never by pydantic: an aliased list may be huge)
    return PydanticCustomError("fleet", message + ", got {got}", {"got": shorten(value)})


def _typed(message: str, value: Any) -> PydanticCustomError:
    """``message, got <type> <value>``: for a value of the wrong kind."""
    return PydanticCustomError("fleet", message + ", got {kind} {got}",
                               {"kind": type(value).__name__, "got": shorten(value)})


def _integer(low: int | None, value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail("expected an integer", value)
    if low is not None and value < low:
        raise PydanticCustomError("fleet", f"must be >= {low}, got {value}")
    if value > MAX_INT:
        raise _fail(f"must be <= {MAX_INT:,}", value)
    return value


def _number(low: float, high: float, value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail("expected a number", value)
    if not (math.isfinite(value) and low <= value <= high):
        raise _fail(f"must be a finite number from {low:g} to {high:g}", value)
    return float(value)


def _flag(value: Any) -> Any:
    if not isinstance(value, bool):
        raise _fail("expected true or false", value)
    return value


def _choice(options: tuple[str, ...], value: Any) -> Any:
    if not isinstance(value, str) or value not in options:
        raise PydanticCustomError("fleet", "{got} is not one of " + ", ".join(options),
                                  {"got": shorten(value)})
    return value


def _text(longest: int, value: Any) -> Any:
    # Numbers are fine as names (``name: 2024``); anything else is never str()-ed, since a list
    # can be huge once its aliases are written out.
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise _typed("expected text", value)
    text = str(value)
    if len(text) > longest:
        raise PydanticCustomError("fleet", f"at most {longest} characters, got {len(text)}: "
                                  "{got}", {"got": shorten(text)})
    return text


def _items(value: Any) -> Any:
    if not isinstance(value, list):
        raise _typed("expected a list", value)
    return value


def _check(fn: Callable[..., Any], *args: Any) -> BeforeValidator:
    return BeforeValidator(functools.partial(fn, *args))


def _string(what: str, longest: int, value: Any) -> Any:
    if not isinstance(value, str):
        raise _fail(f"expected {what}", value)
    if len(value) > longest:
        raise PydanticCustomError("fleet", f"at most {longest:,} characters, got {len(value):,}")
    return value


def _ends(value: Any) -> Any:
    if isinstance(value, str) and value in SIDES or isinstance(value, list):
        return value
    if isinstance(value, str):
        raise PydanticCustomError("fleet", "{got} is not a list of cells or one of "
                                  + ", ".join(SIDES), {"got": shorten(value)})
    raise _typed("expected a list of cells or one of " + ", ".join(SIDES), value)


def _not_null(what: str, value: Any) -> Any:
    """An explicit null refused where the key may only be left out."""
    if value is None:
        raise _fail(f"expected {what}", value)
    return value


def _open_number(low: float, high: float, value: Any) -> Any:
    value = _number(low, high, value)
    if not low < value < high:
        raise _fail(f"must be a finite number in ({low:g}, {high:g})", value)
    return value


# Types of the fields: each checks its value itself (the message says what is allowed), and its
# constraints are repeated for the JSON Schema.
Integer = Annotated[int, Le(MAX_INT), _check(_integer, None)]
Positive = Annotated[int, Ge(1), Le(MAX_INT), _check(_integer, 1)]
Time = Annotated[float, Ge(0), Le(MAX_TIME), _check(_number, 0.0, MAX_TIME)]
Gain = Annotated[float, Ge(GAIN_RANGE[0]), Le(GAIN_RANGE[1]), _check(_number, *GAIN_RANGE)]
StopDistance = Annotated[float, Gt(0), Lt(0.5), _check(_open_number, 0.0, 0.5)]
Kind = Annotated[Positive | None, _check(_not_null, "an integer"),
                 WithJsonSchema({"type": "integer", "minimum": 1, "maximum": MAX_INT})]
"""An event's cell or robot: absent, or a positive integer (never null)."""
Flag = Annotated[bool, BeforeValidator(_flag)]
Path_ = Annotated[str, MaxLen(4096), _check(_string, "a file path", 4096)]
Side = Literal["left", "right", "top", "bottom"]
Ends = Annotated[
    Annotated[list[Positive], Tag("cells")] | Annotated[Side, Tag("side")],
    Discriminator(lambda v: "side" if isinstance(v, str) else "cells"),
    BeforeValidator(_ends),
]
Access = Annotated[Literal["above-below", "adjacent"], _check(_choice, ("above-below", "adjacent"))]
Detect = Annotated[Literal["robot", "immediate"], _check(_choice, ("robot", "immediate"))]


class _Doc(BaseModel):
    """A mapping with the keys of its fields only (the message lists them)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _mapping(cls, data: Any) -> Any:
        if not isinstance(data, Mapping):
            raise _typed("expected a mapping", data)
        allowed = sorted(cls.model_fields)
        for key in data:
            if str(key) not in cls.model_fields:
                raise PydanticCustomError(
                    "fleet", "unknown key {got} (allowed: " + ", ".join(allowed) + ")",
                    {"got": shorten(str(key))})
        return data


class LayoutDoc(_Doc):
    """The warehouse: an ASCII ``map`` or a MovingAI ``.map`` file, and where robots enter
    and leave."""

    map: Annotated[str | None, MaxLen(10**7), _check(_string, "a multi-line string", 10**7)] = Field(
        None, description="ASCII map: '.' aisle, '#' shelf, '@', 'T' or 'X' wall; one row a line")
    movingai: Annotated[str | None, MaxLen(4096), _check(_string, "a file path", 4096)] = Field(
        None, description="a MovingAI .map file, relative to the scenario's folder")
    shelves: Flag = Field(False, description="MovingAI: inner obstacles next to an aisle are shelves")
    start_cells: Ends | None = Field(
        None, description="cells robots enter by, or a side (default: aisle cells of the top row)")
    goal_cells: Ends | None = Field(
        None, description="cells robots leave by, or a side (default: aisle cells of the bottom row)")
    access: Access | None = Field(
        None, description="item access rule (default above-below; MovingAI maps: adjacent)")


class TaskDoc(_Doc):
    """One robot's task: enter at ``start``, pick ``item`` (a shelf cell), leave at ``goal``."""

    robot: Positive
    start: Integer
    goal: Integer
    item: Integer | None = None
    position: Integer | None = Field(None, description="the robot's cell if already on the grid")
    carrying: Flag = Field(False, description="already holding its item")


class ScenRef(_Doc):
    """Robots of a MovingAI ``.scen`` file."""

    file: Path_
    count: Positive
    on_grid: Flag = Field(False, description="robots start on their start cells (MAPF rules)")


class BatchDoc(_Doc):
    """Tasks dispatched together at time ``at``."""

    at: Time = 0.0
    tasks: Annotated[list[TaskDoc], BeforeValidator(_items)] = Field(default_factory=list)
    movingai_scen: Annotated[ScenRef | None, _check(_not_null, "a mapping")] = None


class EventDoc(_Doc):
    """A change at time ``at``: exactly one of ``box`` (a cell), ``clear`` (a cell) or
    ``failure`` (a robot)."""

    model_config = ConfigDict(json_schema_extra={"oneOf": [
        {"required": [k]} for k in ("box", "clear", "failure")]})

    at: Time
    box: Kind = None
    clear: Kind = None
    failure: Kind = None
    detect: Detect = Field(
        "robot", description="a box is noticed by the robot that meets it, or at once (as any "
        "change, it takes effect when the round under way ends under the rounds policy, "
        "whose commanded moves report first, and at its time under the dependency policy)")

    @model_validator(mode="after")
    def _one_kind(self) -> EventDoc:
        if sum(x is not None for x in (self.box, self.clear, self.failure)) != 1:
            raise PydanticCustomError("fleet", "give exactly one of box, clear, failure")
        return self

    @property
    def kind(self) -> str:
        return "box" if self.box is not None else "clear" if self.clear is not None else "failure"

    @property
    def target(self) -> int:
        return next(x for x in (self.box, self.clear, self.failure) if x is not None)


def _gain(value: Any) -> Any:
    if not isinstance(value, tuple):
        _items(value)
    if len(value) != 2:
        raise _fail("expected two diagonal entries", value)
    return value


class DynamicsDoc(_Doc):
    """Point-mass dynamics ``u = F (x* - x)``: the diagonal of F and the stop distance."""

    gain: Annotated[tuple[Gain, Gain], BeforeValidator(_gain)] = (1.0, 1.0)
    stop_distance: StopDistance = 0.1


def _world_json() -> dict[str, Any]:
    from fleet.operations.world import world_schema

    schema: dict[str, Any] = world_schema().model_json_schema()
    return schema


def _mapping_or_none(value: Any) -> Any:
    if value is not None and not isinstance(value, Mapping):
        raise _fail("expected a mapping", value)
    for key in value or ():
        if not isinstance(key, str):
            raise _fail("keys are names", key)
    return value


class ScenarioDoc(_Doc):
    """A fleet scenario: a layout, the robots' tasks (one batch, or timed batches), timed
    events, the robots' dynamics and the stochastic world of ``fleet montecarlo``."""

    name: Annotated[str | None, _check(_text, MAX_NAME),
                    WithJsonSchema({"type": ["string", "number"], "maxLength": MAX_NAME})] = None
    description: Annotated[str, _check(_text, MAX_DESCRIPTION), WithJsonSchema(
        {"type": ["string", "number"], "maxLength": MAX_DESCRIPTION})] = ""
    layout: LayoutDoc
    tasks: Annotated[list[TaskDoc] | None, BeforeValidator(_items)] = Field(
        None, description="one batch at time 0 (or give batches)")
    batches: Annotated[list[BatchDoc] | None, BeforeValidator(_items)] = None
    events: Annotated[list[EventDoc], BeforeValidator(_items)] = Field(
        default_factory=list, max_length=MAX_EVENTS)
    dynamics: DynamicsDoc = Field(default_factory=DynamicsDoc)
    world: Annotated[dict[str, Any] | None, BeforeValidator(_mapping_or_none),
                     WithJsonSchema({"type": ["object", "null"]})] = Field(
        None, description="the stochastic world (fleet montecarlo): fleet.operations.world")

    @model_validator(mode="after")
    def _one_form(self) -> ScenarioDoc:
        if self.tasks is not None and self.batches is not None:
            raise PydanticCustomError("fleet", "give 'tasks' or 'batches', not both")
        return self


def _where(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif not part.startswith(("function-", "union", "nullable", "list[", "tuple[")) and \
                part not in ("str", "int", "float", "bool", "cells", "side") and \
                not part.startswith("literal["):
            out += f".{part}" if out else part
    return out or "top level"


def _message(err: Any) -> str:
    kind, ctx = err["type"], err.get("ctx") or {}
    if kind == "missing":
        return f"missing key {shorten(str(err['loc'][-1]))}"
    if kind == "too_long":
        return (f"{ctx.get('actual_length', 0):,} {err['loc'][-1]}; at most "
                f"{ctx.get('max_length', 0):,}")
    if kind == "fleet":
        return str(err["msg"])
    return f"{err['msg']}, got {shorten(err.get('input'))}"  # pragma: no cover - a defect


def validate_document(data: Any, source: str) -> ScenarioDoc:
    """``data`` checked against :class:`ScenarioDoc`; the first problem as a one-line
    :class:`ScenarioError` ``"<source>: <field>: <problem>"``.

    Examples
    --------
    >>> doc = validate_document({"layout": {"map": "..."}, "tasks": [{"robot": 1}]}, "s.yaml")
    Traceback (most recent call last):
    ...
    fleet.errors.ScenarioError: s.yaml: tasks[0]: missing key 'start'
    """
    try:
        return ScenarioDoc.model_validate(data)
    except ValidationError as exc:
        # (the first problem; a missing key is named by the mapping that lacks it)
        err = exc.errors(include_url=False)[0]
        loc = tuple(err["loc"])
        if err["type"] == "missing":
            loc = loc[:-1]
        raise ScenarioError(f"{source}: {_where(loc)}: {_message(err)}") from None


@functools.cache
def json_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file (``fleet schema``), the world section's included."""
    schema = ScenarioDoc.model_json_schema()
    world = _world_json()
    defs = schema.setdefault("$defs", {})
    defs.update(world.pop("$defs", {}))
    defs["WorldSchema"] = world
    props = schema["properties"]
    # Keys whose null the validator refuses (leave the key out instead): no null here either.
    for where, key in ((props, "tasks"), (props, "batches"),
                       (defs["LayoutDoc"]["properties"], "map"),
                       (defs["LayoutDoc"]["properties"], "movingai"),
                       (defs["BatchDoc"]["properties"], "movingai_scen")):
        where[key] = {**where[key], "anyOf": [x for x in where[key]["anyOf"]
                                              if x.get("type") != "null"]}
    schema["not"] = {"required": ["tasks", "batches"]}
    schema["properties"]["world"] = {"anyOf": [{"$ref": "#/$defs/WorldSchema"}, {"type": "null"}],
                                     "description": schema["properties"]["world"].get("description")}
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "fleet scenario"
    return schema
