"""Physical level and reconfiguration: the case study end to end, policies, delays, failures."""

from __future__ import annotations

import json
import math
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cli import main
from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.models.automaton import build_model
from fleet.models.batch import build_models
from fleet.models.detour import build_detour_model
from fleet.models.layout import parse_ascii
from fleet.models.tasks import random_tasks
from fleet.operations.run import run_scenario
from fleet.physical.dynamics import SAFE_SEPARATION, PointMass
from fleet.physical.executor import Move, apply_moves, can_follow, execute
from fleet.physical.trajectory import check_trajectories
from fleet.supervision.isupcon import isupcon, split_rounds
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.verify import verify_supervisor
from fleet.types import Task

CASE = load_scenario(SCENARIO_DIR / "case_study.yaml")


def _holds_after(res, cell, t):
    """Robots that enter ``cell`` at or after ``t``."""
    return [mv for mv in res.moves if mv.dst == cell and mv.start >= t - 1e-9]


@pytest.mark.parametrize("policy", ["rounds", "dependency"])
def test_case_study_end_to_end(policy):
    res = run_scenario(CASE, policy=policy)
    s = res.summary()
    assert s["deliveries"] == 30 and s["orders"] == 30 and s["impossible"] == 0
    assert len(res.recomputations) == 4
    assert [r.cause.split(" (")[0] for r in res.recomputations] == [
        "batch of 10 tasks", "batch of 10 tasks", "batch of 10 tasks", "box on 54"]
    # Each batch's recomputation plans every robot not sent to delivery by then.
    done = sorted(mv.command for mv in res.moves if mv.dst == CASE.layout.delivery)
    for k, r in enumerate(res.recomputations[:3]):
        assert r.robots == 10 * (k + 1) - sum(1 for x in done if x < r.time - 1e-9)
    assert all(r.outcome.startswith("ok") for r in res.recomputations)
    box = next(b for b in res.boxes if "detected" in b)
    assert box["cell"] == 54 and box["by"] is not None
    assert not _holds_after(res, 54, float(box["fell"]))
    assert s["min_separation"] >= 0.5
    assert s["collisions"] == 0 and s["cell_order_violations"] == 0 and s["deadlocks"] == 0
    # The paper's detection: a robot reaching the cell before the box on its own route.
    if policy == "rounds":
        assert box["at_cell"] == 44


def test_case_study_box_found_at_44_as_in_the_paper():
    res = run_scenario(CASE, policy="rounds")
    box = next(b for b in res.boxes if "detected" in b)
    assert box["at_cell"] == 44  # a robot travelling to 44, one cell above 54
    assert any(mv.robot == box["by"] and mv.dst == 44 for mv in res.moves)


@pytest.mark.parametrize("policy", ["rounds", "dependency"])
def test_box_recomputation_records_the_robots_whose_routes_used_54(monkeypatch, policy):
    """The record of the box recomputation names exactly the active robots whose automata, from
    where they stood, could still enter cell 54 (found here by a breadth-first walk over each
    automaton just before the recomputation, independently of the controller's own)."""
    import fleet.operations.control.reconfigure as reconfigure
    from fleet.operations.control.state import RobotStatus

    seen: dict[str, set[int]] = {}
    real = reconfigure._recompute

    def spy(state, change, *args, **kw):
        if change.cell == 54:
            reach = set()
            for r, rb in state.robots.items():
                if rb.status is not RobotStatus.ACTIVE or rb.model is None:
                    continue
                todo, got = [rb.state], {rb.state}
                while todo:
                    q = todo.pop()
                    for _, t in rb.model.succ[q]:
                        if t not in got:
                            got.add(t)
                            todo.append(t)
                if any(rb.model.cells[q] == 54 for q in got):
                    reach.add(r)
            seen.setdefault(change.cause, reach)
        return real(state, change, *args, **kw)

    monkeypatch.setattr(reconfigure, "_recompute", spy)
    res = run_scenario(CASE, policy=policy)
    (cause,) = seen
    (rec,) = [r for r in res.recomputations if r.cause == cause]
    assert seen[cause] and set(rec.affected) == seen[cause]


@pytest.mark.parametrize("policy", ["rounds", "dependency"])
@pytest.mark.parametrize("seed", range(4))
def test_speed_factors_and_delays_stay_safe(policy, seed):
    res = run_scenario(CASE, policy=policy, seed=seed, speed_range=(0.5, 1.5), delay_mean=0.5)
    s = res.summary()
    assert s["deliveries"] == 30
    assert s["collisions"] == 0 and s["cell_order_violations"] == 0 and s["deadlocks"] == 0
    assert s["min_separation"] >= 0.5


def test_same_seed_same_run():
    a = run_scenario(CASE, policy="dependency", seed=3, speed_range=(0.5, 1.5), delay_mean=0.3)
    b = run_scenario(CASE, policy="dependency", seed=3, speed_range=(0.5, 1.5), delay_mean=0.3)
    def simulated(r):  # everything but wall-clock compute times
        return {k: v for k, v in r.summary().items() if k != "max_recompute_seconds"}

    assert a.moves == b.moves and simulated(a) == simulated(b)
    c = run_scenario(CASE, policy="dependency", seed=4, speed_range=(0.5, 1.5), delay_mean=0.3)
    assert c.moves != a.moves


@pytest.mark.parametrize("policy", ["rounds", "dependency"])
def test_robot_failure_rescue_and_reassignment(policy):
    sc = load_scenario(SCENARIO_DIR / "robot_failure.yaml")
    res = run_scenario(sc, policy=policy)
    (fail,) = res.failures
    assert fail["robot"] == 3 and fail["rescuer"] == 11
    assert res.removed[3] > fail["time"]  # picked up by the rescuer
    assert any(mv.robot == 11 and mv.dst == fail["cell"] for mv in res.moves)
    assert any(mv.robot == 11 and mv.dst == sc.layout.delivery for mv in res.moves)
    # No order is lost: every original order is delivered, directly or by a replacement.
    s = res.summary()
    assert s["orders"] == 10 and s["deliveries"] == 10
    # Nobody but the rescuer enters the failed robot's cell after the failure.
    later = [mv for mv in _holds_after(res, fail["cell"], fail["time"]) if mv.robot != 11]
    assert not [mv for mv in later if mv.start < res.removed[3]]
    assert s["collisions"] == 0 and s["cell_order_violations"] == 0 and s["deadlocks"] == 0


@pytest.mark.parametrize("policy", ["rounds", "dependency"])
def test_box_cutting_the_only_path(policy):
    sc = load_scenario(SCENARIO_DIR / "box_cuts_only_path.yaml")
    res = run_scenario(sc, policy=policy)
    status = {r: o.status for r, o in res.orders.items()}
    assert status == {1: "impossible", 2: "impossible", 3: "impossible",
                      4: "delivered", 5: "delivered", 6: "delivered"}
    assert all("goal cell" in res.orders[r].note for r in (1, 2, 3))
    assert not _holds_after(res, 22, 3.0)
    s = res.summary()
    assert s["collisions"] == 0 and s["deadlocks"] == 0


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(2, 12), st.integers(0, 10_000), st.floats(0.0, 40.0),
       st.sampled_from(["rounds", "dependency"]), st.booleans())
def test_interrupted_execution_leaves_a_valid_rest(n, seed, cut, policy, slow):
    """After an interruption, the robots' state plus the rest of the plan is again verified."""
    lay = CASE.layout
    models = build_models(lay, random_tasks(lay, n, seed))
    sup = isupcon(models)
    rng = random.Random(seed)
    speed = {m.robot: rng.uniform(0.5, 1.5) for m in models} if slow else None
    ex = execute(sup, lay, PointMass(), policy=policy, until=cut, speed=speed)
    assume(not ex.complete)
    done = {mv.position for mv in ex.moves}
    rest = [e for p, e in enumerate(sup.plan) if p not in done]
    state = apply_moves(models, sup.initial, ex.moves)
    assert state == ex.state
    again = Supervisor.from_plan(models, state, rest, split_rounds(models, rest))
    rep = verify_supervisor(again, layout=lay)
    assert rep.ok, rep.problems
    assert all(mv.command < cut for mv in ex.moves)


def test_dependency_keeps_each_cells_order():
    lay = CASE.layout
    models = build_models(lay, random_tasks(lay, 15, 5))
    sup = isupcon(models)
    rng = random.Random(0)
    ex = execute(sup, lay, PointMass(), policy="dependency",
                 speed={m.robot: rng.uniform(0.5, 1.5) for m in models},
                 delay=lambda r, p: random.Random(r * 1000 + p).random())
    assert ex.complete
    for cell in range(1, lay.size + 1):
        plan_order = [mv.robot for mv in sorted(ex.moves, key=lambda m: m.position) if mv.dst == cell]
        time_order = [mv.robot for mv in sorted(ex.moves, key=lambda m: m.start) if mv.dst == cell]
        assert plan_order == time_order
    rep = check_trajectories(ex.moves, PointMass(), [m.robot for m in models],
                             t_end=ex.end_time, delivery=lay.delivery)
    # A follower may start with its leader (at a turn: at least 1/sqrt(2) - 2d apart).
    assert rep.collisions == 0 and rep.cell_order_violations == 0
    assert rep.min_separation >= math.sqrt(0.5) - 0.2


def test_rounds_policy_makes_rounds_wait_for_reports():
    lay = CASE.layout
    models = build_models(lay, random_tasks(lay, 10, 1))
    sup = isupcon(models)
    ex = execute(sup, lay, PointMass(), policy="rounds")
    starts = sorted({round(mv.command, 9) for mv in ex.moves})
    assert len(starts) == sup.makespan_rounds
    by_round: dict[float, list[Move]] = {}
    for mv in ex.moves:
        by_round.setdefault(round(mv.command, 9), []).append(mv)
    ends = [max(m.report for m in by_round[s]) for s in starts]
    assert all(math.isclose(e, s2) for e, s2 in zip(ends, starts[1:], strict=False))


def test_trajectory_checker_catches_a_collision():
    pm = PointMass()
    a = Move(0, 1, 13, 1, 2, 0.0, 0.0, 2.3, (0.0, 0.0), (1.0, 0.0), 1.0)
    b = Move(1, 2, 27, 3, 2, 0.0, 0.0, 2.3, (2.0, 0.0), (1.0, 0.0), 1.0)
    rep = check_trajectories([a, b], pm, [1, 2], t_end=3.0, delivery=11,
                             initial={1: (0.0, 0.0), 2: (2.0, 0.0)}, initial_cells={1: 1, 2: 3})
    assert rep.collisions == 1 and rep.cell_order_violations == 1 and rep.min_separation < 0.25


def _paths(m, s=None):
    s = m.initial if s is None else s
    if s == m.marked:
        return {()}
    return {(m.cells[t],) + p for _, t in m.succ[s] for p in _paths(m, t)}


@pytest.mark.parametrize("task", [Task(1, 7, 70, 32), Task(2, 1, 61, 59), Task(3, 3, 68, position=23),
                                  Task(4, 5, 65, 44, rescue=True)])
def test_detour_model_without_slack_is_the_shortest_path_model(task):
    blocked = {44} if task.rescue else set()
    a = build_model(CASE.layout, task, blocked=blocked)
    b = build_detour_model(CASE.layout, task, blocked=blocked, slack=0)
    assert _paths(a) == _paths(b)
    c = build_detour_model(CASE.layout, task, blocked=blocked, slack=2)
    assert _paths(a) <= _paths(c)
    if task.robot == 1:
        assert _paths(a) < _paths(c)  # e.g. round the block instead of straight on
    assert all(len(p) <= a.trip_length() + 2 for p in _paths(c))


def test_detours_resolve_a_head_on_meeting():
    lay = parse_ascii([".....", ".@.@.", "....."], start_cells=[2, 4], goal_cells=[2, 4])
    tasks = [Task(1, 2, 4, position=2), Task(2, 4, 2, position=4)]
    models = [build_detour_model(lay, t, slack=6) for t in tasks]
    sup = isupcon(models)
    assert verify_supervisor(sup, layout=lay).ok


def test_fleet_run_writes_its_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--out", str(out), "--no-animation"]) == 0
    text = capsys.readouterr().out
    assert "box on 54" in text and "deliveries             30 of 30 orders" in text
    names = {p.name for p in out.iterdir()}
    assert {"summary.json", "log.csv", "orders.csv", "trajectories.npz", "layout.png"} <= names
    doc = json.loads((out / "summary.json").read_text())
    assert doc["collisions"] == 0 and doc["deadlocks"] == 0 and doc["deliveries"] == 30
    assert len(doc["recomputation_log"]) == 4
    lines = (out / "log.csv").read_text().splitlines()
    assert lines[0] == "time,robot,kind,event,from,to" and len(lines) > 100
    assert main(["run", "--out", str(out)]) == 2  # never overwrite a finished run
    assert "already exists" in capsys.readouterr().err


def test_fleet_run_animation(tmp_path, capsys):
    sc = tmp_path / "s.yaml"
    sc.write_text("layout: {map: \"....\\n.#.#\\n....\"}\n"
                  "tasks: [{robot: 1, start: 1, item: 6, goal: 9}, {robot: 2, start: 3, item: 8, goal: 11}]\n")
    out = tmp_path / "run"
    assert main(["run", str(sc), "--out", str(out), "--policy", "dependency"]) == 0
    gif = out / "animation.gif"
    assert gif.stat().st_size > 1000 and gif.read_bytes()[:3] == b"GIF"


def test_replacement_takes_over_the_order_after_the_rescue():
    """The failed robot's order keeps its id (and so its arrival), names the failed robot, and
    passes to the replacement only once the rescuer has picked the failed robot up. (Under the
    rounds policy robot 3 has not picked its item when it fails.)"""
    sc = load_scenario(SCENARIO_DIR / "robot_failure.yaml")
    res = run_scenario(sc, policy="rounds")
    (fail,) = res.failures
    replacement = fail["replacement"]
    (order,) = [o for o in res.orders.values() if o.reassigned_from]
    assert order.order == 3 and order.reassigned_from == (3,) and order.robot == replacement
    assert order.status == "delivered" and len(res.orders) == 10
    docked = next(mv for mv in res.moves if mv.robot == fail["rescuer"] and mv.dst == fail["cell"])
    first = min(mv.command for mv in res.moves if mv.robot == replacement)
    assert first >= docked.report
    assert res.orders[3].dispatched == 0.0  # the original dispatch, not the reassignment


def test_out_of_budget_is_retried_with_more_budget_not_with_detours(monkeypatch):
    """Running out of budget is no verdict: the controller searches again with a larger budget
    before it gives any robot a detour (it used to give every robot one)."""
    import fleet.operations.control.reconfigure as controller

    monkeypatch.setattr(controller, "RECOMPUTE_STATES", 40)
    monkeypatch.setattr(controller, "pibt_supervisor", lambda *a: None)  # (else PIBT plans it)
    res = run_scenario(CASE, policy="dependency")
    first = res.recomputations[0]
    assert first.outcome.startswith(f"ok with {controller.EXTENDED_BUDGET} x the budget")
    assert "budget" in first.outcome and "detours" not in first.outcome
    s = res.summary()
    assert s["deliveries"] == 30 and s["collisions"] == 0 and s["deadlocks"] == 0


def test_rounds_start_together_as_in_the_paper():
    """Case study, rounds policy, nominal robots: followers start with their leaders, so the run
    takes about a move per round (it took 314 time units when followers waited for their
    leader's report), 0 collisions, every pair at least half a cell apart."""
    res = run_scenario(CASE, policy="rounds")
    s = res.summary()
    assert s["deliveries"] == 30 and s["collisions"] == 0 and s["cell_order_violations"] == 0
    assert s["makespan"] <= 130 and s["min_separation"] >= 0.5
    follows = [mv for mv in res.moves if mv.follows]
    assert follows
    by_cell = {}
    for mv in res.moves:
        by_cell.setdefault(mv.src, []).append(mv)
    for mv in follows:  # each starts with the move leaving its target cell, never before it
        lead = max((m for m in by_cell.get(mv.dst, ()) if m.start <= mv.start + 1e-9),
                   key=lambda m: m.start)
        assert math.isclose(lead.start, mv.start) or mv.start > lead.start


@pytest.mark.parametrize("seed", range(5))
def test_rounds_with_speed_factors_and_delays_keep_half_a_cell(seed):
    res = run_scenario(CASE, policy="rounds", seed=seed, speed_range=(0.5, 1.5), delay_mean=0.5)
    s = res.summary()
    assert s["deliveries"] == 30 and s["collisions"] == 0 and s["cell_order_violations"] == 0
    assert s["min_separation"] >= 0.5


@settings(deadline=None)
@given(
    st.tuples(st.floats(0.2, 3.0), st.floats(0.2, 3.0)),  # gains per axis
    st.floats(0.02, 0.3),  # stop distance
    st.floats(0.3, 2.0), st.floats(0.3, 2.0),  # speed factors of leader and follower
    st.sampled_from([(1, 0), (0, 1), (-1, 0), (0, -1)]),  # leader's direction
    st.sampled_from([(1, 0), (0, 1), (-1, 0), (0, -1)]),  # follower's direction
    st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
    st.floats(0.0, 2.0),  # the follower's extra delay
)
def test_a_follower_allowed_to_start_with_its_leader_keeps_its_distance(
        gain, d, k_lead, k_fol, dl, df, offsets, late):
    """Oracle: the two closed-form trajectories sampled densely; whenever ``can_follow`` allows
    the start together, they stay at least SAFE_SEPARATION apart."""
    assume(dl != (-df[0], -df[1]))  # the follower would come from the leader's target
    a = (0.0, 0.0)  # the cell the leader leaves and the follower enters
    b = (a[0] + dl[0], a[1] + dl[1])
    c = (a[0] - df[0], a[1] - df[1])
    pm = PointMass(gain, d)
    code = {(1, 0): 3, (-1, 0): 7, (0, 1): 5, (0, -1): 1}
    # Start points within the stop distance of the cells' centres.
    r = d / math.sqrt(2)
    a0 = (a[0] + offsets[0] * r, a[1] + offsets[1] * r)
    c0 = (c[0] + offsets[2] * r, c[1] + offsets[3] * r)
    lead = Move(0, 1, 10 + code[dl], 1, 2, 0.0, 0.0, 5.0, a0, b, k_lead)
    assume(can_follow(pm, lead, 20 + code[df], k_fol))
    t = np.linspace(0, 30, 3001)
    f_lead = np.exp(-np.outer(t, pm.F) * k_lead)
    tf = np.clip(t - late, 0, None)
    f_fol = np.exp(-np.outer(tf, pm.F) * k_fol)
    x_lead = np.array(b) + f_lead * (np.array(a0) - np.array(b))
    x_fol = np.array(a) + f_fol * (np.array(c0) - np.array(a))
    dist = np.hypot(*(x_lead - x_fol).T)
    assert dist.min() >= SAFE_SEPARATION - 1e-9


def test_plots_of_a_huge_map_stay_a_few_megapixels(tmp_path):
    """A 1000 x 1000 map is drawn at most 16 x 10 inches (it was half an inch a cell: 60,000
    pixels a side, which ran out of memory), a small one at half an inch a cell."""
    from analysis.run_outputs import MAX_FIGURE_INCHES, figure_size

    w, h = figure_size(1000, 1000)
    assert w <= MAX_FIGURE_INCHES[0] and h <= MAX_FIGURE_INCHES[1] + 1
    assert figure_size(7, 10) == (5.0, 4.5)
    w, h = figure_size(63, 161)
    assert w == pytest.approx(16.0) and h < 10


def test_a_robot_parked_in_its_shelf_by_a_box_resumes_when_the_box_clears():
    """A box falls below the shelf cell a robot is picking from: it cannot leave and parks.
    When the box is cleared it resumes and delivers (it used to hold the shelf cell for good,
    and every later order of that item was impossible)."""
    from fleet.config.scenario import scenario_from_dict
    from fleet.operations.records import OrderStatus
    from fleet.operations.run import run_scenario

    sc = scenario_from_dict({
        "layout": {"map": "...\n.#.\n..."},
        "tasks": [{"robot": 1, "start": 2, "item": 5, "goal": 7}],
        "events": [{"at": 2.5, "box": 8, "detect": "immediate"}, {"at": 20, "clear": 8}]})
    res = run_scenario(sc)
    (order,) = res.orders.values()
    assert order.status is OrderStatus.DELIVERED and order.delivered > 20
    assert "resumed at t=20.0" in order.note and "cannot leave item cell 5" in order.note
    s = res.summary()
    assert s["collisions"] == 0 and s["deadlocks"] == 0 and s["impossible"] == 0
    assert [(src, dst) for t, _, kind, _, src, dst in res.log if kind == "command" and t >= 20][0] \
        == (5, 8)
