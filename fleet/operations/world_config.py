"""The stochastic world's parameters: :class:`WorldConfig`, their schema and their validation.

:func:`world_from_dict` reads a scenario's ``world`` section with the pydantic model of
:func:`world_schema` (the defaults are :class:`WorldConfig`'s, one place for each); every
number is finite and within a range, and a run may expect at most :data:`MAX_EVENTS` orders,
boxes or failures, so that no run can hang.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

from fleet.config.inputs import MAX_ROBOTS, MAX_TIME, shorten
from fleet.errors import ScenarioError
from fleet.operations.dispatching import DISPATCH_POLICIES

__all__ = ["MAX_EVENTS", "MAX_FLEET", "MAX_RATE", "WorldConfig", "world_from_dict", "world_schema"]


@dataclass(frozen=True)
class WorldConfig:
    """Parameters of the stochastic world (times in time units, rates per hour)."""

    fleet: int = 10
    horizon: float = 3600.0
    arrival_rate: float = 60.0
    """Orders per hour (Poisson)."""
    rate_table: tuple[float, ...] = ()
    """Optional per-hour rates (hour 0, 1, ...), repeated; overrides ``arrival_rate``."""
    schedule: tuple[float, ...] = ()
    """Optional fixed arrival times; overrides both rates."""
    popularity: str = "uniform"
    zipf_s: float = 1.0
    abc: tuple[float, float, float] = (0.8, 0.15, 0.05)
    """Shares of orders for the A, B, C classes (20 %, 30 %, 50 % of the items)."""
    box_rate: float = 0.0
    clear_mean: float | None = 120.0
    failure_rate: float = 0.0
    """Per robot-hour on the grid (thinned from ``failure_rate * fleet``)."""
    return_mean: float = 10.0
    batching_window: float = 0.0
    dispatch: str = "fifo"
    """Dispatcher policy, a key of :data:`DISPATCH_POLICIES`."""
    time_unit_seconds: float = 1.0
    policy: str = "dependency"
    mode: str = "default"


MAX_FLEET = MAX_ROBOTS
"""The largest fleet a world may have."""
MAX_RATE = 1e6
"""The highest rate (per hour) of orders, boxes or failures."""
MAX_EVENTS = 1_000_000
"""The most orders, boxes or candidate failures a run may expect (rate x horizon): beyond, a run
would not end in any useful time, whatever each field says on its own."""


@functools.cache
def world_schema() -> Any:
    """The pydantic model of a scenario's ``world`` section (built lazily): every number finite
    and within a range, so the message names the field and no run can hang on ``.inf``."""
    from dataclasses import fields
    from typing import Annotated, Literal

    from pydantic import ConfigDict, Field, Strict, WithJsonSchema, create_model

    # Numbers must be numbers (strict: text such as '5' is refused, as the JSON Schema says);
    # lists of them may be YAML lists.
    Time = Annotated[float, Strict(), Field(ge=0, le=MAX_TIME)]
    Rate = Annotated[float, Strict(), Field(ge=0, le=MAX_RATE)]
    Share = Annotated[float, Strict(), Field(ge=0, le=1)]
    types: dict[str, Any] = {
        "fleet": Annotated[int, Strict(), Field(ge=1, le=MAX_FLEET)],
        "horizon": Annotated[float, Strict(), Field(gt=0, le=MAX_TIME)],
        "arrival_rate": Rate,
        "rate_table": tuple[Rate, ...],
        "schedule": tuple[Time, ...],
        "popularity": Literal["uniform", "zipf", "abc"],
        "zipf_s": Annotated[float, Strict(), Field(ge=0, le=10)],  # (k + 1) ** s overflows beyond
        "abc": tuple[Share, Share, Share],
        "box_rate": Rate,
        "clear_mean": Time | None,
        "failure_rate": Rate,
        "return_mean": Time,
        "batching_window": Time,
        # (checked below, naming the choices; the JSON Schema lists them)
        "dispatch": Annotated[str, WithJsonSchema({"type": "string",
                                                   "enum": list(DISPATCH_POLICIES)})],
        "time_unit_seconds": Annotated[float, Strict(), Field(ge=1e-6, le=86_400)],
        "policy": Literal["rounds", "dependency"],
        "mode": Literal["default", "faithful"],
    }
    # The defaults are the dataclass's: one place for each.
    spec: dict[str, Any] = {f.name: (types[f.name], f.default) for f in fields(WorldConfig)}
    config = ConfigDict(extra="forbid", strict=False, allow_inf_nan=False)
    return create_model("WorldSchema", __config__=config, **spec)


def _expected_events(m: Any) -> list[tuple[str, float]]:
    """What a run expects of each source over the horizon (orders, boxes, failures)."""
    hours = m.horizon * m.time_unit_seconds / 3600.0
    orders = len(m.schedule) if m.schedule else hours * max(m.rate_table or [m.arrival_rate])
    return [("orders (arrival_rate, rate_table or schedule)", orders),
            ("boxes (box_rate)", hours * m.box_rate),
            ("failures (failure_rate x fleet)", hours * m.failure_rate * m.fleet)]


def world_from_dict(data: Any, source: str = "<scenario>") -> WorldConfig:
    """Validate a scenario's ``world`` section with pydantic; one-line errors name the field,
    the value and what is allowed (unknown keys, negative rates, an empty fleet, a horizon that
    is not a number of time units)."""
    from pydantic import ValidationError

    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: world: expected a mapping, got {shorten(data)}")
    for k, v in data.items():
        if isinstance(v, bool):  # pydantic would read true as 1
            raise ScenarioError(f"{source}: world.{str(k)[:40]}: expected a number or text, "
                                f"got {shorten(v)}")
    try:
        m = world_schema()(**data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(x) for x in err["loc"]) or "world"
        if err["type"] == "extra_forbidden":
            allowed = ", ".join(sorted(WorldConfig.__dataclass_fields__))
            raise ScenarioError(
                f"{source}: world: unknown key {shorten(where)} (allowed: {allowed})") from exc
        value = err.get("input")
        raise ScenarioError(f"{source}: world.{where}: {err['msg']}, got {shorten(value)}") from exc
    if m.popularity == "abc" and sum(m.abc) <= 0:
        raise ScenarioError(f"{source}: world.abc: the class shares must not all be 0, "
                            f"got {shorten(list(m.abc))}")
    for what, expected in _expected_events(m):
        if expected > MAX_EVENTS:
            raise ScenarioError(
                f"{source}: world.horizon: {m.horizon:g} time units give about {expected:.3g} "
                f"{what}; a run may expect at most {MAX_EVENTS:,} (shorten the horizon)")
    if m.dispatch not in DISPATCH_POLICIES:
        raise ScenarioError(f"{source}: world.dispatch: {shorten(m.dispatch)} is not one of "
                            f"{', '.join(DISPATCH_POLICIES)}")
    return WorldConfig(**m.model_dump())
