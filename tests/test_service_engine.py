"""The service's engine: plans executed by reports, checked by the trajectory checker and
against the controller's own run of the same scenario."""

from __future__ import annotations

from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.config.io import load_scenario
from fleet.errors import RequestError
from fleet.operations.records import OrderStatus
from fleet.operations.run import run_scenario
from fleet.service.engine import LiveFleet
from fleet.service.messages import EventRequest, OrderRequest, Report
from tests.conftest import ROOT
from tests.service_sim import case_inputs, drive

CASE = ROOT / "scenarios" / "case_study.yaml"


@pytest.fixture(scope="module")
def case():
    return load_scenario(CASE)


def _trips(orders):
    return Counter((o.item, o.start, o.goal) for o in orders if o.status is OrderStatus.DELIVERED)


def test_case_study_by_reports_matches_the_controller(case) -> None:
    d = drive(case, 30, case_inputs(case), seed=3, speed=(0.7, 1.3), delay=0.3)
    orders = d.engine.state.orders.values()
    assert Counter(o.status for o in orders) == {OrderStatus.DELIVERED: 30}
    assert d.trajectory.collisions == 0 and d.trajectory.cell_order_violations == 0
    assert d.trajectory.min_separation >= 0.5
    ref = run_scenario(case, policy="dependency")
    assert _trips(orders) == _trips(ref.orders.values())
    assert not d.engine.records.rejected_plans
    # (the engine hands its reported moves on and keeps no history of them: over a day of
    # hundreds of robots that would grow by gigabytes)
    assert len(d.moves) > 30 * 10 and d.engine.moves == []
    assert d.engine.records.moves == [] and d.engine.records.log == []


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), delay=st.sampled_from([0.0, 0.5, 3.0]),
       lo=st.floats(0.3, 1.0))
def test_any_speeds_and_delays_keep_the_robots_apart(case, seed, delay, lo) -> None:
    """Whatever order the reports come in, the commands follow a verified plan: the checker
    finds no two robots closer than the safety distance and every order is delivered."""
    d = drive(case, 30, case_inputs(case), seed=seed, speed=(lo, 1.5), delay=delay)
    assert d.trajectory.collisions == 0 and d.trajectory.cell_order_violations == 0
    assert all(o.status is OrderStatus.DELIVERED for o in d.engine.state.orders.values())


def test_a_robot_failure_is_rescued_and_its_order_delivered(case) -> None:
    inputs = [x for x in case_inputs(case) if isinstance(x[1], OrderRequest)][:10]
    inputs.append((6.0, EventRequest("failure", 4)))
    d = drive(case, 10, inputs, seed=1)
    eng = d.engine
    assert not d.refused, d.refused
    assert eng.state.removed and 4 in eng.state.removed  # picked up by its rescuer
    view = eng.robots_view({})
    # (carried off: no cell nor point in the service's state any more, and when it went)
    assert view[4]["status"] == "failed" and view[4]["cell"] is None and view[4]["x"] is None
    assert view[4]["removed"] == eng.state.removed[4]
    assert all(v["removed"] is None and v["cell"] is not None for r, v in view.items() if r != 4)
    assert eng.wanted() == []  # the rescue and replacement robots have finished
    assert all(o.status is OrderStatus.DELIVERED for o in eng.state.orders.values())
    assert len(eng.state.orders) == 10
    assert d.trajectory.collisions == 0
    rescuers = [r for r in eng.state.rescuer_of if r > 10]
    assert rescuers
    with pytest.raises(RequestError, match="only the fleet's robots 1..10 fail"):
        eng.check_event("failure", rescuers[0])  # rescue robots do not break down in the model


def test_orders_wait_for_a_box_to_be_cleared(case) -> None:
    lay = case.layout
    eng = LiveFleet(case, 5)
    item = 12  # a shelf cell: picked from 2 above and 22 below
    assert lay.above(item) == 2 and lay.below(item) == 22
    inputs = [(0.0, EventRequest("box", 2)), (0.0, OrderRequest(1, item, arrival=0.0)),
              (50.0, EventRequest("clear", 2))]
    d = drive(case, 5, inputs[:2], engine=eng, until=10.0)
    assert eng.order_status(1)["note"] == "waits for a clear: the known boxes cut its way"
    d = drive(case, 5, inputs[2:], engine=eng, start=10.0, before=d.moves)
    o = eng.state.orders[eng.fleet_order[1]]
    assert o.status is OrderStatus.DELIVERED and o.dispatched == 50.0
    assert d.trajectory.collisions == 0


def test_bad_requests_are_refused_with_their_status(case) -> None:
    eng = LiveFleet(case, 3)
    with pytest.raises(RequestError) as e:
        eng.check_order(11, None, None)  # an aisle cell
    assert e.value.status == 422 and "item 11 is not a pickable shelf cell" in str(e.value)
    with pytest.raises(RequestError, match="start 21 is not an allowed start cell"):
        eng.check_order(12, 21, None)
    with pytest.raises(RequestError, match="cell 12 is not an aisle cell"):
        eng.check_event("box", 12)
    with pytest.raises(RequestError, match="robot 2 is not active"):
        eng.check_event("failure", 2)
    with pytest.raises(RequestError, match="no command 1"):
        eng.check_report(Report(1, 1, 0.0, 0.0))
    with pytest.raises(RequestError) as e:
        eng.order_status(7)
    assert e.value.status == 404


def test_a_restored_engine_has_the_same_state_and_finishes_the_run(case, tmp_path) -> None:
    """Stop the drive half-way, write the state to a journal, restore an engine from it: the
    same parts, and driving it on delivers every order without a collision."""
    from fleet.service.journal import Journal
    from fleet.service.snapshot import move_from_row, move_row, parts, restore

    inputs = case_inputs(case)
    half = drive(case, 30, inputs, seed=5, until=45.0)
    eng = half.engine
    assert eng.in_flight and eng.state.orders  # mid-run
    j = Journal(tmp_path / "j", {"scenario": case.name, "fleet": 30})
    everything = parts(eng, sorted(eng.state.orders))
    j.add_cycle([], half.end, everything, [move_row(m) for m in half.moves])
    got = j.load(moves=True)
    back = restore(case, 30, got.parts, list(eng.queue), mode="default", seed=5,
                   speed=lambda r: 1.0)
    assert parts(back, sorted(back.state.orders)) == everything
    assert [move_from_row(r) for r in got.moves] == half.moves
    rest = [(t, x) for t, x in inputs if t > 45.0]
    cyc = back.step([], half.end, "restored")
    assert cyc.recomputations == 1 and not (set(c.robot for c in cyc.commands) & set(eng.in_flight))
    d = drive(case, 30, rest, seed=5, engine=back, start=half.end, before=half.moves)
    assert all(o.status is OrderStatus.DELIVERED for o in back.state.orders.values())
    assert len(back.state.orders) == 30
    assert d.trajectory.collisions == 0 and d.trajectory.cell_order_violations == 0


def test_held_moves_are_recorded_as_made_released_at_reports_and_restored(case, tmp_path
                                                                          ) -> None:
    """At a dispatch the moving robots' next moves are held behind their moves in flight: the
    fleet state has the robots in the held moves' target cells, the new plan starts there, and
    the journal keeps them, so that a restored engine releases them too."""
    from fleet.service.journal import Journal
    from fleet.service.snapshot import parts, restore

    inputs = case_inputs(case)
    half = drive(case, 30, inputs, seed=5, until=20.0)  # (the second batch's dispatch)
    eng = half.engine
    assert len(eng.held_moves) >= 2
    for r, h in eng.held_moves.items():
        cmd = eng.in_flight[r][0]
        assert cmd.dst == h.move.src and eng.state.robots[r].cell == h.move.dst
        m = eng.state.robots[r].model
        assert m is not None and m.cells[eng.state.robots[r].state] == h.move.dst
    j = Journal(tmp_path / "j", {"scenario": case.name, "fleet": 30})
    everything = parts(eng, sorted(eng.state.orders))
    j.add_cycle([], half.end, everything, [])
    back = restore(case, 30, j.load().parts, list(eng.queue), mode="default", seed=5,
                   speed=lambda r: 1.0)
    assert {r: h.move for r, h in back.held_moves.items()} == {
        r: h.move for r, h in eng.held_moves.items()}
    assert parts(back, sorted(back.state.orders)) == everything
    rest = [(t, x) for t, x in inputs if t > 20.0]
    for engine in (eng, back):
        held = set(engine.held_moves)
        d = drive(case, 30, rest, seed=5, engine=engine, start=half.end, before=half.moves)
        assert not engine.held_moves
        assert held <= {mv.robot for mv in d.moves[len(half.moves):] if mv.command > half.end}
        assert all(o.status is OrderStatus.DELIVERED for o in engine.state.orders.values())
        assert d.trajectory.collisions == 0 and d.trajectory.cell_order_violations == 0


def test_a_robot_that_fails_at_the_report_its_held_move_waits_for_gives_it_up(case) -> None:
    """The failed robot stays in the cell it reached (not the held move's target), gets no
    command, and its order is still delivered by the rescue without a collision."""
    inputs = case_inputs(case)
    half = drive(case, 30, inputs, seed=5, until=20.0)
    eng = half.engine
    r = min(eng.held_moves)
    cmd, h = eng.in_flight[r][0], eng.held_moves[r]
    t = half.end + 0.5
    cyc = eng.step([Report(r, cmd.seq, cmd.x, cmd.y, failed=True)], t)
    assert r not in eng.held_moves and r not in eng.in_flight
    assert r not in {c.robot for c in cyc.commands} and cyc.recomputations >= 1
    rb = eng.state.robots[r]
    assert rb.status.value == "failed" and rb.cell == cmd.dst == h.move.src
    assert eng.state.failed_cells[r] == cmd.dst and rb.phase == h.before[1]
    rest = [(x, y) for x, y in inputs if x > 20.0]
    d = drive(case, 30, rest, seed=5, engine=eng, start=t, before=half.moves)
    assert all(o.status is OrderStatus.DELIVERED for o in eng.state.orders.values())
    assert d.trajectory.collisions == 0 and d.trajectory.cell_order_violations == 0


def test_a_failure_the_model_ignores_lets_the_held_move_go_ahead(case) -> None:
    """A robot above the fleet (a rescue or replacement robot: the model does not fail those)
    reporting a failure at the report its held move waits for: the held move is commanded and
    the fleet goes on (it had dropped the plan and stopped until the next change)."""
    inputs = case_inputs(case)
    half = drive(case, 30, inputs, seed=5, until=20.0)
    eng = half.engine
    r = max(eng.held_moves)
    cmd, h = eng.in_flight[r][0], eng.held_moves[r]
    eng.fleet = r - 1  # (robot r is above the fleet now)
    t = half.end + 0.5
    cyc = eng.step([Report(r, cmd.seq, cmd.x, cmd.y, failed=True)], t)
    assert [(c.src, c.dst) for c in cyc.commands if c.robot == r] == [(h.move.src, h.move.dst)]
    assert eng.sup is not None and eng.state.robots[r].status.value == "active"
    d = drive(case, 30, [(x, y) for x, y in inputs if x > 20.0], seed=5, engine=eng, start=t,
              before=half.moves)
    assert all(o.status is OrderStatus.DELIVERED for o in eng.state.orders.values())
    assert d.trajectory.collisions == 0 and d.trajectory.cell_order_violations == 0


def test_every_delivery_report_names_its_order_for_the_journal(case) -> None:
    """The order whose pick or delivery time a report sets is listed for the journal (a
    delivery is recorded when commanded; its report's time reached the journal only if the
    cycle happened to write the order)."""
    d = drive(case, 30, case_inputs(case), seed=3, recompute_time=1.0)
    delivered = {o.order for o in d.engine.state.orders.values()
                 if o.status is OrderStatus.DELIVERED}
    assert len(delivered) == 30 and delivered <= d.engine.timed_orders


def test_reports_taken_while_a_plan_is_recomputed_release_the_held_moves(case) -> None:
    """As the service runs a dispatch's recomputation (deferred, 3 s of service time here),
    the reports that release held moves are taken meanwhile; the run is the controller's, with
    the robots apart."""
    taken: list[Report] = []
    d = drive(case, 30, case_inputs(case), seed=3, speed=(0.7, 1.3), delay=0.3,
              recompute_time=3.0, taken=taken)
    orders = d.engine.state.orders.values()
    assert len(taken) >= 3
    assert Counter(o.status for o in orders) == {OrderStatus.DELIVERED: 30}
    assert d.trajectory.collisions == 0 and d.trajectory.cell_order_violations == 0
    assert d.trajectory.min_separation >= 0.5
    assert _trips(orders) == _trips(run_scenario(case, policy="dependency").orders.values())


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), delay=st.sampled_from([0.0, 0.5, 3.0]),
       lo=st.floats(0.3, 1.0), took=st.sampled_from([0.2, 1.0, 4.0]), fail=st.booleans())
def test_recomputations_that_take_time_keep_the_robots_apart(case, seed, delay, lo, took,
                                                             fail) -> None:
    """Whatever the recomputations' time, and with a robot failing, no two robots come
    closer than the safety distance and every order is delivered (with a failure: or given up
    with a reason, as a failed robot in an item's only access cell makes it, whatever the
    recomputations' time; or handed back when the failed robot cut its robot off, and then
    served again as a new record: one record per order that is not a handed-back one)."""
    inputs = case_inputs(case)
    if fail:
        inputs = sorted([*inputs, (23.0, EventRequest("failure", 1 + seed % 12))],
                        key=lambda x: x[0])
    d = drive(case, 30, inputs, seed=seed, speed=(lo, 1.5), delay=delay, recompute_time=took)
    assert d.trajectory.collisions == 0 and d.trajectory.cell_order_violations == 0
    every = d.engine.state.orders.values()
    back = [o for o in every if o.status is OrderStatus.RETURNED]
    assert fail or not back
    assert all("handed back" in o.note for o in back)
    orders = [o for o in every if o.status is not OrderStatus.RETURNED]
    assert len(orders) == 30 and sorted(d.engine.fleet_order) == list(range(1, 31))
    done = [OrderStatus.DELIVERED] + ([OrderStatus.IMPOSSIBLE] if fail else [])
    assert all(o.status in done and (o.status is OrderStatus.DELIVERED or o.note)
               for o in orders)


def test_a_recomputation_reads_nothing_the_reports_taken_meanwhile_change(case) -> None:
    """The plan of a deferred recomputation is the same whether it is computed before or after
    the reports taken meanwhile (the service runs the two at once, in two threads)."""
    inputs = case_inputs(case)
    batch = [x for t, x in inputs if t == 20.0]
    got = []
    for first in (True, False):
        eng = drive(case, 30, inputs, seed=5, until=19.9).engine
        cyc = eng.step(batch, 20.0, defer=True)
        job = cyc.job
        assert job is not None and not cyc.recomputations and eng.held_moves
        reports = [Report(r, eng.in_flight[r][0].seq, eng.in_flight[r][0].x,
                          eng.in_flight[r][0].y) for r in sorted(eng.held_moves)]
        if first:
            eng.run(job)
        released, left = eng.take_reports(reports, 20.5)
        assert left == []
        if not first:
            eng.run(job)
        assert job.plan is not None
        after = eng.finish(job, [], 21.0)
        got.append((job.plan.sup.plan, [(c.robot, c.event) for c in released],
                    [(c.robot, c.event) for c in after.commands]))
    assert got[0] == got[1] and got[0][1]


def test_a_cycle_found_quick_neither_recomputes_nor_dispatches(case, monkeypatch) -> None:
    """is_quick (the service runs such a cycle in its loop thread) is never wrong about a
    cycle, over two case-study days with a box and a failure; and most cycles are quick."""
    seen = []
    step = LiveFleet.step

    def checked(self, inputs, now, cause=None, *, defer=False):  # type: ignore[no-untyped-def]
        quick = self.is_quick(inputs, now, cause)
        out = step(self, inputs, now, cause, defer=defer)
        seen.append((quick, bool(out.recomputations or out.job)))
        return out

    monkeypatch.setattr(LiveFleet, "step", checked)
    inputs = case_inputs(case)
    drive(case, 30, inputs, seed=3, speed=(0.7, 1.3), delay=0.3, recompute_time=1.0)
    drive(case, 30, sorted([*inputs, (23.0, EventRequest("failure", 4))], key=lambda x: x[0]),
          seed=4)
    drive(case, 30, inputs, seed=5, engine=LiveFleet(case, 30, window=2.0))  # (dispatch due)
    assert not [x for x in seen if x == (True, True)]
    assert sum(q for q, _ in seen) >= 0.8 * len(seen)


def test_a_stopping_service_answers_the_inputs_it_will_not_take(case, tmp_path) -> None:
    """An input queued behind the last cycle when the service stops, and one sent after, get a
    503 (neither journaled nor acknowledged: their clients retry once the service is back);
    the inputs a cycle took are journaled."""
    import asyncio

    from fleet.service.journal import Journal
    from fleet.service.server import Service

    async def run() -> list[object]:
        svc = Service(case, fleet=30, journal=tmp_path / "j", token="t" * 20)
        # (every cycle in a worker thread, as one that recomputes runs: the loop waits for it
        # with the lock held, and serves the requests meanwhile)
        svc.engine.is_quick = lambda *a, **k: False  # type: ignore[method-assign]
        pump = asyncio.create_task(svc.pump())
        await svc.submit("register", {"robot": 1, "speed": 1.0})
        taken = asyncio.create_task(svc.submit("register", {"robot": 2, "speed": 1.0}))
        while not svc.lock.locked():  # (the loop is in its cycle for robot 2)
            await asyncio.sleep(0)
        queued = asyncio.create_task(svc.submit("register", {"robot": 3, "speed": 1.0}))
        await asyncio.sleep(0)
        svc.stop()
        await pump
        late = svc.submit("register", {"robot": 4, "speed": 1.0})
        out = await asyncio.wait_for(asyncio.gather(taken, queued, late, return_exceptions=True),
                                     30.0)
        svc.journal.close()
        return out

    taken, queued, late = asyncio.run(run())
    assert taken is None
    for got in (queued, late):
        assert isinstance(got, RequestError) and got.status == 503 and "stopping" in str(got)
    j = Journal(tmp_path / "j")
    assert sorted(j.load().registered) == [1, 2]
    j.close()


def test_a_long_poll_waiting_at_the_stop_gets_a_503(case, tmp_path) -> None:
    """A robot's long-poll still waiting when the service stops is answered 503 ("stopping":
    its client polls again once the service is back), not with an empty answer that reads as a
    poll that timed out."""
    import asyncio

    import httpx

    from fleet.service.app import create_app
    from fleet.service.server import STOPPING, Service

    async def run() -> httpx.Response:
        svc = Service(case, fleet=30, journal=tmp_path / "j", token="t" * 20)
        pump = asyncio.create_task(svc.pump())
        await svc.submit("register", {"robot": 1, "speed": 1.0})
        auth = {"Authorization": f"Bearer {svc.robot_token(1)}"}
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=create_app(svc)),
                                     base_url="http://service") as http:
            poll = asyncio.create_task(http.get("/api/robots/1/command?wait=30", headers=auth))
            while 1 not in svc._robot_wake:  # (the poll is waiting: robot 1 has no order)
                await asyncio.sleep(0.01)
            svc.stop()
            got = await asyncio.wait_for(poll, 30.0)
        await pump
        svc.journal.close()
        return got

    got = asyncio.run(run())
    assert got.status_code == 503 and got.json() == {"error": STOPPING}


def test_a_journal_loads_its_orders_and_registrations_not_its_history(tmp_path) -> None:
    """A restart reads the orders, the registrations and the inputs after the last cycle; the
    reports before it and the moves are read only when asked (a day holds millions)."""
    import json
    import sqlite3

    from fleet.service.journal import Journal

    j = Journal(tmp_path / "j", {"scenario": "s", "fleet": 3})
    report = {"robot": 1, "seq": 1, "x": 0.0, "y": 0.0}
    j.add_cycle([("register", 0.0, {"robot": 1, "speed": 1.5}), ("order", 0.0, {"order": 1}),
                 ("report", 1.0, report)], 1.0, {"robot:1": "{}"}, [[1, 2]])
    j.add_cycle([("report", 2.0, {**report, "seq": 2}), ("order", 2.0, {"order": 2})], 2.0,
                {}, [[3, 4]])
    j.close()
    with sqlite3.connect(tmp_path / "j") as db:  # (an input journaled after the last cycle)
        db.execute("insert into inputs(wall, t, kind, body) values (?, ?, ?, ?)",
                   (9e9, 3.0, "report", json.dumps({**report, "seq": 3})))
    db.close()
    j = Journal(tmp_path / "j", {"scenario": "s", "fleet": 3})
    got = j.load()
    assert [d["order"] for _, d in got.orders] == [1, 2] and got.registered == {1: 1.5}
    assert got.moves == [] and got.parts == {"robot:1": {}}
    assert [(kind, d["seq"]) for _, kind, d in got.pending] == [("report", 3)]
    assert got.time == 3.0
    assert j.load(moves=True).moves == [[1, 2], [3, 4]]
    j.close()


def test_a_replanned_plan_reuses_the_kept_robots_walks_and_is_the_plan_walked_afresh(
        case, monkeypatch) -> None:
    """ReportedPlan.of does not walk again the robots whose automaton, state and events a
    change left as they were: the plan it builds so is the plan walked from scratch, field for
    field, and the kept walks are really used (the test would not notice otherwise)."""
    from fleet.service.execution import ReportedPlan

    of, reuse = ReportedPlan.of.__func__, ReportedPlan._reuse
    reused, compared = [], []

    def spy_reuse(self, sup, index, groups, walked, cols):
        walk = reuse(self, sup, index, groups, walked, cols)
        reused.append((len(groups) - len(walk), len(walk)))
        return walk

    def spy_of(cls, sup, delivery, previous=None):
        got = of(cls, sup, delivery, previous)
        fresh = of(cls, sup, delivery)
        assert got.after.tolist() == fresh.after.tolist()
        assert (got.src, got.dst, got.lead, got.of_robot) == (
            fresh.src, fresh.dst, fresh.lead, fresh.of_robot)
        compared.append(previous is not None)
        return got

    monkeypatch.setattr(ReportedPlan, "of", classmethod(spy_of))
    monkeypatch.setattr(ReportedPlan, "_reuse", spy_reuse)
    inputs = case_inputs(case) + [(40.0, EventRequest("box", 54)), (90.0, EventRequest(
        "clear", 54)), (60.0, EventRequest("failure", 7))]
    d = drive(case, 30, sorted(inputs, key=lambda x: x[0]), seed=1, speed=(0.7, 1.3), delay=0.3)
    assert sum(compared) >= 3
    assert sum(k for k, _ in reused) > 0 and sum(w for _, w in reused) > 0
    assert d.trajectory.collisions == 0


@pytest.mark.parametrize("seed", [1, 4])
def test_ready_looks_only_at_released_robots_and_finds_what_a_full_scan_finds(
        case, monkeypatch, seed) -> None:
    """ReportedPlan.ready looks only at the robots a report may have released; at every cycle
    of a day with a box, a clear and a failure it returns what a scan of every robot of the
    plan returns (the oracle, the rule of the module docstring), and it looks at fewer robots
    than the scan over the run."""
    from fleet.service.execution import ReportedPlan

    ready = ReportedPlan.ready
    looked, scanned, calls = [], [], []

    def full_scan(plan, moving, vacate):
        out = []
        for r, ps in plan.of_robot.items():
            k = plan.next[r]
            if k == len(ps) or r in moving:
                continue
            p = ps[k]
            q = plan.lead[p]
            if (q >= 0 and q not in plan.reported) or (q < 0 and plan.dst[p] in vacate):
                continue
            out.append((r, p))
        return out

    def checked(self, moving, vacate):
        want = full_scan(self, moving, vacate)
        looked.append(len(self.check))
        scanned.append(len(self.of_robot))
        got = ready(self, moving, vacate)
        assert got == want
        calls.append(bool(got))
        return got

    monkeypatch.setattr(ReportedPlan, "ready", checked)
    inputs = case_inputs(case) + [(40.0, EventRequest("box", 54)), (90.0, EventRequest(
        "clear", 54)), (60.0, EventRequest("failure", 7))]
    d = drive(case, 30, sorted(inputs, key=lambda x: x[0]), seed=seed, speed=(0.7, 1.3),
              delay=0.3)
    assert len(calls) > 100 and any(calls)
    assert sum(looked) < sum(scanned) / 2
    assert d.trajectory.collisions == 0
    assert all(o.delivered is not None for o in d.engine.state.orders.values()
               if o.order <= 30)


def test_a_robot_whose_moves_change_order_is_walked_again(monkeypatch) -> None:
    """Two robots keep automaton and state across a replan; one keeps its moves, the other
    takes its shortest paths in another order (same number of moves): the first is read off
    the previous plan, the second walked again, and the plan is the one walked afresh."""
    from fleet.models.automaton import build_model
    from fleet.models.layout import parse_ascii
    from fleet.service.execution import ReportedPlan
    from fleet.supervision.supervisor import Supervisor
    from fleet.types import Task

    lay = parse_ascii(["...", "...", "...", "..."])
    a = build_model(lay, Task(robot=1, start=1, goal=12))
    b = build_model(lay, Task(robot=2, start=3, goal=10))
    first = [15, 13, 13, 15, 15, 15, 15, 25, 27, 27, 25, 25, 25, 25]
    old = ReportedPlan.of(Supervisor.from_plan([a, b], [a.initial, b.initial], first,
                                               [1] * len(first)), lay.delivery)
    old.commit(0)
    old.next[1] += 1
    old.commit(7)
    old.next[2] += 1
    # robot 1 as before; robot 2 goes south first, then west (was: west, then south)
    again = [13, 13, 15, 15, 15, 15, 25, 25, 25, 27, 27, 25]
    sup = Supervisor.from_plan([a, b], old.state, again, [1] * len(again))
    walked = []
    reuse = ReportedPlan._reuse

    def spy(self, *args):
        walk = reuse(self, *args)
        walked.append([r for r, _, _ in walk])
        return walk

    monkeypatch.setattr(ReportedPlan, "_reuse", spy)
    got = ReportedPlan.of(sup, lay.delivery, old)
    monkeypatch.undo()
    fresh = ReportedPlan.of(sup, lay.delivery)
    assert walked == [[2]]
    assert got.table.tolist() == fresh.table.tolist()
    assert (got.src, got.dst, got.lead, got.of_robot) == (fresh.src, fresh.dst, fresh.lead,
                                                           fresh.of_robot)
    assert [got.commit(p).dst for p in got.of_robot[2]] == [6, 9, 12, 11, 10, 13]


def test_the_journal_log_is_copied_into_the_database_by_its_own_thread(tmp_path) -> None:
    """A commit never checkpoints (SQLite's automatic checkpoint is off on the writer): a
    thread of the journal does, on its own connection, and stops with the journal."""
    import json
    import sqlite3
    import threading

    from fleet.service.journal import Journal, _checkpoint

    j = Journal(tmp_path / "j", {"scenario": "s", "fleet": 3}, sync="normal")
    assert j._db.execute("pragma wal_autocheckpoint").fetchone() == (0,)
    thread = j._checkpoints._thread
    assert thread.is_alive() and thread in threading.enumerate()
    for k in range(50):
        j.add_cycle([("report", float(k), {"robot": 1, "seq": k})], float(k),
                    {"robot:1": json.dumps({"pad": "x" * 5000, "k": k})}, [[k]])
    db = sqlite3.connect(tmp_path / "j", isolation_level=None)
    log, done = _checkpoint(db)
    assert log > 0 and done == log  # (every page of the log is in the database now)
    db.close()
    j.close()
    assert not thread.is_alive()
    reader = Journal(tmp_path / "j")  # (read only: no thread)
    assert reader.load().parts["robot:1"]["k"] == 49 and reader._checkpoints is None
    reader.close()


def test_a_journal_whose_checkpoint_thread_has_no_connection_checkpoints_in_its_commits(
        tmp_path, monkeypatch) -> None:
    """If the checkpoint thread cannot open its connection, the writer keeps SQLite's
    automatic checkpoints, so that the log stays bounded (it had grown until the journal
    closed), and the journal works as before."""
    import json
    import sqlite3

    import fleet.service.journal as jm

    real = sqlite3.connect
    calls = []

    def connect(*a, **k):
        calls.append(a)
        if len(calls) == 2:  # (the writer's is the first, the thread's the second)
            raise sqlite3.OperationalError("unable to open database file")
        return real(*a, **k)

    monkeypatch.setattr(jm.sqlite3, "connect", connect)
    j = jm.Journal(tmp_path / "j", {"scenario": "s", "fleet": 3}, sync="normal")
    assert len(calls) == 2 and j._checkpoints is None
    assert j._db.execute("pragma wal_autocheckpoint").fetchone() == (1000,)
    for k in range(400):  # (about 1,600 pages of log: past the automatic checkpoint's 1,000)
        j.add_cycle([("report", float(k), {"robot": 1, "seq": k})], float(k),
                    {"robot:1": json.dumps({"pad": "x" * 15000, "k": k})}, [[k]])
    assert (tmp_path / "j-wal").stat().st_size < 1200 * 4096
    j.close()
    monkeypatch.setattr(jm.sqlite3, "connect", real)
    reader = jm.Journal(tmp_path / "j")
    assert reader.load().parts["robot:1"]["k"] == 399
    reader.close()


def test_an_order_whose_robot_a_box_cuts_off_is_served_again_after_the_clear() -> None:
    """Row 4 is a wall with two gaps; goal 29 lies behind gap 22. A box on 22 at t = 3 cuts
    off the robot taking item 13 to goal 29 (the order names it; the item's own ends, 6 and
    34, are not cut, so the shelf check does not hold the order): it leaves by a goal it can
    reach, and its order, which was reported impossible for good, goes back to the queue,
    held while 22 is blocked (dispatched again at once, it went to a robot in the waiting
    area that could not reach 29: impossible); after the clear it is dispatched again and
    delivered, every move without a collision, and a restored engine holds it as the running
    one does."""
    import json

    from fleet.config.io import SCENARIO_DIR
    from fleet.service.snapshot import parts, restore

    sc = load_scenario(SCENARIO_DIR / "box_cuts_only_path.yaml")
    eng = LiveFleet(sc, 2)
    inputs = [(0.0, OrderRequest(1, 13, start=6, goal=29)), (3.0, EventRequest("box", 22))]
    half = drive(sc, 2, inputs, engine=eng, until=40.0)
    assert not eng.stations.held_by_boxes(13, {22})
    first = [o for o in eng.state.orders.values() if o.status is OrderStatus.RETURNED]
    assert len(first) == 1 and "handed back" in first[0].note
    status = eng.order_status(1)
    assert 1 not in eng.fleet_order and status["status"] == "held"
    assert status["note"].startswith("handed back") and "(22)" in status["note"]
    assert eng.cut[1] == {22}
    saved = {k: json.loads(v) for k, v in parts(eng, list(eng.state.orders)).items()}
    again = restore(sc, 2, saved, [OrderRequest(1, 13, 6, 29)], mode="default", seed=0,
                    speed=lambda r: 1.0)
    assert again.cut == eng.cut and [q.order for q in again.queue] == [1]
    d = drive(sc, 2, [(60.0, EventRequest("clear", 22))], engine=eng, start=40.0,
              before=half.moves)
    o = eng.state.orders[eng.fleet_order[1]]
    assert o.status is OrderStatus.DELIVERED and o.dispatched >= 60.0 and o.goal == 29
    assert not eng.cut and d.trajectory.collisions == 0
