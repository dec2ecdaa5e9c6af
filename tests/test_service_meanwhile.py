"""The service takes the robots' reports while a dispatch's plan is recomputed: a report that
releases a held move gets its command before the recomputation ends, every input is journaled
and acknowledged meanwhile, and a restart from the journal at that moment gives the same
command."""

from __future__ import annotations

import asyncio
import threading
from typing import Any

from fleet.config.io import load_scenario
from fleet.service.journal import Journal
from fleet.service.messages import OrderRequest
from fleet.service.server import Service, _input
from fleet.service.snapshot import restore
from tests.conftest import ROOT


def _report(r: int, c: dict[str, Any]) -> dict[str, Any]:
    return {"robot": r, "seq": c["seq"], "x": c["x"], "y": c["y"], "started": 0.0,
            "failed": False}


def _order(t: Any) -> dict[str, Any]:
    return {"item": t.item, "start": t.start, "goal": t.goal}


def test_reports_are_taken_and_journaled_while_a_plan_is_recomputed(tmp_path) -> None:
    case = load_scenario(ROOT / "scenarios" / "case_study.yaml")
    gate, running = threading.Event(), threading.Event()
    gate.set()
    seen: dict[str, Any] = {}

    async def report_all(svc: Service) -> int:
        """Report every command published and not reported yet (the robots at their
        waypoints at once); how many."""
        todo = [(r, c) for r, c in list(svc.commands.items()) if svc.reported.get(r, 0) < c["seq"]]
        await asyncio.gather(*(svc.submit("report", _report(r, c)) for r, c in todo))
        return len(todo)

    async def run() -> None:
        svc = Service(case, fleet=30, journal=tmp_path / "j", token="t" * 20)
        real = svc.engine.run

        def blocked(job: Any) -> None:  # (the recomputation waits at the gate)
            running.set()
            assert gate.wait(30.0)
            real(job)

        svc.engine.run = blocked  # type: ignore[method-assign]
        pump = asyncio.create_task(svc.pump())
        for t in case.batches[0].tasks:
            await svc.submit("order", _order(t))
        for _ in range(4):  # (the first robots enter and move on)
            await svc.wait_change(svc.version, 0.2)
            await report_all(svc)
        await asyncio.sleep(0.1)
        gate.clear()
        running.clear()
        for t in case.batches[1].tasks:  # (a dispatch: its recomputation waits at the gate)
            await svc.submit("order", _order(t))
        while not running.is_set():
            await asyncio.sleep(0.01)
        held = {r: h.move for r, h in svc.engine.held_moves.items()}
        assert held
        r = min(held)
        before = dict(svc.commands[r])
        await svc.submit("report", _report(r, before))
        late = await svc.submit("order", _order(case.batches[2].tasks[0]))
        after = svc.commands[r]
        assert not gate.is_set()  # (still recomputing)
        assert after["seq"] == before["seq"] + 1 and (after["src"], after["dst"]) == (
            held[r].src, held[r].dst)
        # A crash now: the journal gives the same command, and keeps the order.
        j = Journal(tmp_path / "j")
        got = j.load()
        j.close()
        kinds = [kind for _, kind, _ in got.pending]  # (the batch's orders after the first)
        assert kinds[-2:] == ["report", "order"] and set(kinds[:-2]) <= {"order"}
        back = restore(case, 30, got.parts,
                       [OrderRequest(int(d["order"]), d["item"], d["start"], d["goal"], 0.0)
                        for seq, d in got.orders if seq <= got.applied],
                       mode="default", seed=0, speed=lambda r: 1.0)
        inputs = [x for x in (_input(kind, body) for _, kind, body in got.pending) if x]
        back.step(inputs, got.time, "service restarted from its journal")
        c = back.in_flight[r][0]
        assert (c.seq, c.src, c.dst) == (after["seq"], after["src"], after["dst"])
        assert late in {q.order for q in back.queue} | set(back.fleet_order)
        gate.set()
        for _ in range(400):  # (every order delivered)
            await svc.wait_change(svc.version, 0.2)
            await report_all(svc)
            if svc.view["orders"]["delivered"] == 21:
                break
        seen["view"] = svc.view
        svc.stop()
        await pump
        svc.journal.close()

    asyncio.run(asyncio.wait_for(run(), 120.0))
    assert seen["view"]["orders"]["delivered"] == 21
