"""What a warehouse sends the service over a run: orders, boxes and clears, timed (plain data).

From a scenario's batches and events (the case study: three batches of orders with their item,
start and goal, a box on cell 54 at t = 60), or from its world section: Poisson orders at the
world's rate (or per-hour rate table) for items drawn by its popularity, boxes at its box rate on
aisle cells that are not stations, each cleared after an exponential time. Robot failures are
not here: each robot client draws its own (:mod:`fleet.service.clients`). The same scenario and
seed give the same feed.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Any

from fleet.config.scenario import Scenario
from fleet.models.tasks import pickable_items
from fleet.operations.world import WorldConfig, item_weights

__all__ = ["FeedItem", "scenario_feed", "world_feed"]


@dataclass(frozen=True, order=True)
class FeedItem:
    """At service time ``at``: an ``order`` or an ``event`` request body."""

    at: float
    kind: str = field(compare=False)
    body: dict[str, Any] = field(compare=False)


def scenario_feed(sc: Scenario) -> list[FeedItem]:
    """The scenario's batches as orders and its boxes and clears as events, in time order
    (its failures name robots by the scenario's numbering, which the service does not use:
    they are left out)."""
    out = [FeedItem(b.at, "order", {"item": t.item, "start": t.start, "goal": t.goal})
           for b in sc.batches for t in b.tasks]
    out += [FeedItem(ev.at, "event", {"kind": ev.kind, "cell": ev.target})
            for ev in sc.events if ev.kind in ("box", "clear")]
    return sorted(out)


def world_feed(sc: Scenario, cfg: WorldConfig, seed: int, horizon: float) -> list[FeedItem]:
    """Orders and boxes of the world section up to ``horizon`` (service time units)."""
    lay = sc.layout
    rng = {k: random.Random(f"{seed}:{k}") for k in ("arrivals", "items", "boxes", "clears")}
    items = pickable_items(lay) if lay.shelf_cells() else []
    weights = item_weights(cfg, len(items))
    per_unit = cfg.time_unit_seconds / 3600.0
    out: list[FeedItem] = []

    def rate(t: float) -> float:
        if cfg.rate_table:
            return cfg.rate_table[int(t * cfg.time_unit_seconds // 3600) % len(cfg.rate_table)]
        return cfg.arrival_rate

    def order() -> dict[str, Any]:
        return {"item": rng["items"].choices(items, weights)[0] if items else None}

    if cfg.schedule:
        out += [FeedItem(at, "order", order()) for at in sorted(cfg.schedule) if at <= horizon]
    else:
        top = (max(cfg.rate_table) if cfg.rate_table else cfg.arrival_rate) * per_unit
        t = 0.0
        while top > 0:
            t += rng["arrivals"].expovariate(top)
            if t > horizon:
                break
            if rng["arrivals"].random() * top <= rate(t) * per_unit:
                out.append(FeedItem(t, "order", order()))
    ends = set(lay.allowed_starts()) | set(lay.allowed_goals())
    cells = [c for c in lay.aisle_cells() if c not in ends]
    if cfg.box_rate > 0 and cells:
        t = 0.0
        while True:
            t += rng["boxes"].expovariate(cfg.box_rate * per_unit)
            if t > horizon:
                break
            c = rng["boxes"].choice(cells)
            out.append(FeedItem(t, "event", {"kind": "box", "cell": c}))
            if cfg.clear_mean is not None:
                out.append(FeedItem(t + rng["clears"].expovariate(1.0 / cfg.clear_mean), "event",
                                    {"kind": "clear", "cell": c}))
    return sorted(out)
