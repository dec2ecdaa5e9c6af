"""The service's state as JSON parts, and an engine restored from them after a crash.

A *part* is one robot (its task, cell, phase, status, the command it has in flight, the move held
behind it), one order, or the fleet-wide maps (boxes, failed robots, rescues). The journal
writes, after each cycle, the parts that changed (:func:`parts`); a restart folds them to the
last value of each and builds the engine from there (:func:`restore`). The robots' automata
and the plan are not kept: the restored engine rebuilds every robot's automaton from its cell
and the part of its task it has not done, and recomputes the supervisor from that state, as
the controller does at any change.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from fleet.config.scenario import Scenario
from fleet.operations.control.state import RobotState, RobotStatus
from fleet.operations.records import OrderRecord, OrderStatus
from fleet.physical.moves import Move
from fleet.service.engine import LiveFleet
from fleet.service.messages import Command, OrderRequest
from fleet.types import RobotId, Task

__all__ = ["command_dict", "parts", "move_row", "move_from_row", "unfinished_orders", "restore"]


def move_row(mv: Move) -> list[Any]:
    """A move as a JSON row (its fields in order)."""
    return [list(v) if isinstance(v, tuple) else v for v in mv]


def move_from_row(row: list[Any]) -> Move:
    fields: list[Any] = [tuple(v) if isinstance(v, list) else v for v in row]
    return Move(*fields)


def _task(t: Task) -> dict[str, Any]:
    return {"robot": t.robot, "start": t.start, "goal": t.goal, "item": t.item,
            "position": t.position, "carrying": t.carrying, "rescue": t.rescue}


def _robot(eng: LiveFleet, r: RobotId, rb: RobotState) -> dict[str, Any]:
    st = eng.state
    flight = eng.in_flight.get(r)
    held = eng.held_moves.get(r)
    return {
        "task": _task(rb.task), "cell": rb.cell, "phase": rb.phase, "status": rb.status.value,
        "speed": rb.speed, "order": rb.order, "heading": rb.heading, "free": rb.free,
        "xy": st.xy.get(r), "initial_xy": st.initial_xy.get(r),
        "initial_cell": st.initial_cells.get(r), "commanded": st.commanded.get(r, 0),
        "issued": eng.issued.get(r, 0), "reported": eng.last_seq.get(r, 0),
        "flight": None if flight is None else [command_dict(flight[0]), move_row(flight[1])],
        "pending": eng.pending_on(r),
        "held": None if held is None else [move_row(held.move), list(held.before)],
    }


def _order(o: OrderRecord, service_id: int | None) -> dict[str, Any]:
    return {"order": o.order, "robot": o.robot, "start": o.start, "item": o.item,
            "goal": o.goal, "dispatched": o.dispatched, "picked": o.picked,
            "delivered": o.delivered, "status": o.status.value, "note": o.note,
            "reassigned_from": list(o.reassigned_from), "service": service_id}


def command_dict(c: Command) -> dict[str, Any]:
    """A command as JSON-ready data (its fields)."""
    return {"robot": c.robot, "seq": c.seq, "event": c.event, "src": c.src, "dst": c.dst,
            "x": c.x, "y": c.y, "issued": c.issued, "x0": c.x0, "y0": c.y0}


def parts(eng: LiveFleet, orders: Iterable[int], robots: Iterable[RobotId] | None = None
          ) -> dict[str, str]:
    """JSON of the robots ``robots`` (all by default), of the controller's orders ``orders``
    and of the fleet-wide maps."""
    st = eng.state
    service_of = eng.service_order
    chosen = st.robots if robots is None else [r for r in robots if r in st.robots]
    out = {f"robot:{r}": json.dumps(_robot(eng, r, st.robots[r])) for r in chosen}
    for oid in orders:
        out[f"order:{oid}"] = json.dumps(_order(st.orders[oid], service_of.get(oid)))
    out["maps"] = json.dumps({
        "boxes": sorted(st.boxes), "failed": sorted(st.failed_cells.items()),
        "parked": sorted(st.parked), "rescuer_of": sorted(st.rescuer_of.items()),
        "rescue_order": sorted(st.rescue_order.items()),
        "replacement_after": [[r, _task(t), o] for r, (t, o) in
                              sorted(st.replacement_after.items())],
        "removed": sorted(st.removed.items()), "held": sorted(eng.held),
        "cut": [[o, sorted(c)] for o, c in sorted(eng.cut.items())],
        "boxes_due": eng.boxes_due(), "fail_on_report": eng.failing(),
    })
    return out


def unfinished_orders(eng: LiveFleet) -> set[int]:
    """The controller's orders not delivered (under way, or given up: such an order may be
    taken up again)."""
    return {o.order for o in eng.state.orders.values() if o.status is not OrderStatus.DELIVERED}


def restore(
    sc: Scenario, fleet: int, state: Mapping[str, Mapping[str, Any]],
    orders: Sequence[OrderRequest], *, mode: str, seed: int, window: float = 0.0,
    speed: Callable[[RobotId], float], say: Callable[[str], None] | None = None,
) -> LiveFleet:
    """An engine in the state that the parts ``state`` describe (key -> its last value); of
    the accepted ``orders`` (in order), those not dispatched are queued again (the moves
    reported so far stay in the journal: the engine needs none of them). It has no plan yet:
    the first :meth:`~LiveFleet.step` recomputes (``cause``)."""
    eng = LiveFleet(sc, fleet, mode=mode, seed=seed, window=window, speed=speed, say=say)
    st = eng.state
    for key, d in state.items():
        kind, _, ident = key.partition(":")
        if kind == "robot":
            r = int(ident)
            st.robots[r] = RobotState(
                Task(**d["task"]), cell=d["cell"], phase=d["phase"],
                status=RobotStatus(d["status"]), speed=d["speed"], order=d["order"],
                heading=d["heading"], free=d["free"])
            if d["xy"] is not None:
                st.xy[r] = tuple(d["xy"])
            if d["initial_xy"] is not None:
                st.initial_xy[r] = tuple(d["initial_xy"])
                st.initial_cells[r] = d["initial_cell"]
            if d["commanded"]:
                st.commanded[r] = d["commanded"]
            if d["issued"]:
                eng.issued[r] = d["issued"]
            if d["reported"]:
                eng.last_seq[r] = d["reported"]
            if d["flight"] is not None:
                cmd, row = d["flight"]
                eng.resume_flight(Command(**cmd), move_from_row(row), d["pending"])
            if d.get("held") is not None:  # (absent from journals written before held moves)
                row, before = d["held"]
                eng.resume_held(r, move_from_row(row), before)
        elif kind == "order":
            o = dict(d)
            service = o.pop("service")
            o["status"] = OrderStatus(o["status"])
            o["reassigned_from"] = tuple(o["reassigned_from"])
            st.orders[int(ident)] = OrderRecord(**o)
            if service is not None:
                eng.fleet_order[service] = int(ident)
                eng.service_order[int(ident)] = service
    m = state.get("maps")
    if m is not None:
        st.boxes = set(m["boxes"])
        st.failed_cells = {r: c for r, c in m["failed"]}
        st.parked = set(m["parked"])
        st.rescuer_of = {a: b for a, b in m["rescuer_of"]}
        st.rescue_order = {a: b for a, b in m["rescue_order"]}
        st.replacement_after = {r: (Task(**t), o) for r, t, o in m["replacement_after"]}
        st.removed = {r: t for r, t in m["removed"]}
        eng.held = set(m["held"])
        eng.cut = {int(o): frozenset(c) for o, c in m.get("cut", ())}  # (absent before 12-21)
        eng.resume_pending(m["boxes_due"], m["fail_on_report"])
    eng.queue = [q for q in orders if q.order not in eng.fleet_order]
    eng.requests = {q.order: q for q in orders if q.order in eng.fleet_order}
    return eng
