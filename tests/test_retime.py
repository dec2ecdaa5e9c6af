"""Re-timing a plan's paths by CP-SAT: checked against brute force and the verifier."""

from __future__ import annotations

from collections import deque

from hypothesis import HealthCheck, assume, given, settings
from strategies import instances, models_or_reject

from cli import main
from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.models.batch import build_models
from fleet.models.tasks import random_tasks
from fleet.supervision.baselines import optimal_makespan
from fleet.supervision.isupcon import isupcon, lower_bound
from fleet.supervision.retime import plan_paths, retime_plan, schedule
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.verify import verify_supervisor


def brute_force_schedule(models, paths):
    """Fewest steps for the robots to run their ``paths`` (local states), by breadth-first
    search over how far each robot has come; a step advances any robots by one state each, if
    no two end in one grid cell and the moves can be made one after another (a robot moves once
    its target cell is not held by a robot that has not moved yet)."""
    D = models[0].delivery
    n = len(models)
    ends = tuple(len(p) - 1 for p in paths)
    cell = [[m.cells[s] for s in p] for m, p in zip(models, paths, strict=True)]
    dist = {(0,) * n: 0}
    queue = deque([(0,) * n])
    while queue:
        k = queue.popleft()
        if k == ends:
            return dist[k]
        free = [i for i in range(n) if k[i] < ends[i]]
        for mask in range(1, 1 << len(free)):
            movers = [free[b] for b in range(len(free)) if mask >> b & 1]
            nk = list(k)
            for i in movers:
                nk[i] += 1
            after = [cell[i][nk[i]] for i in range(n)]
            grid = [c for c in after if 0 < c < D]
            if len(grid) != len(set(grid)):
                continue
            held = {cell[i][k[i]]: i for i in range(n) if 0 < cell[i][k[i]] < D}
            left = set(movers)
            while left:
                go = [i for i in left
                      if held.get(cell[i][nk[i]], i) == i or held[cell[i][nk[i]]] not in left]
                if not go:
                    break
                for i in go:
                    left.discard(i)
                    held.pop(cell[i][k[i]], None)
            if left:
                continue  # a swap or a rotation
            t = tuple(nk)
            if t not in dist:
                dist[t] = dist[k] + 1
                queue.append(t)
    return None


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances(robots=(2, 3)))
def test_retimed_plans_are_the_best_timing_of_the_same_paths(inst):
    """CP-SAT's schedule of a plan's paths is as short as brute force finds; a re-timed plan
    keeps every robot's path, passes the verifier and is shorter (else none is returned)."""
    lay, tasks = inst
    models = models_or_reject(lay, tasks)
    try:
        sup = isupcon(models, retime=0)
    except (NoSupervisorError, BudgetExceededError):
        assume(False)
        return
    start = list(sup.initial)
    paths = plan_paths(models, sup.plan, start)
    best = brute_force_schedule(models, paths)
    got = schedule(models, paths, seconds=20, workers=1, hint_steps=sup.round_events())
    assert got.status == "optimal" and got.makespan == best
    assert best <= sup.makespan_rounds
    new = retime_plan(models, start, sup.plan, sup.rounds, work=10.0)
    if new is None:
        assert best == sup.makespan_rounds
        return
    plan, rounds = new
    assert len(rounds) == best < sup.makespan_rounds
    assert plan_paths(models, plan, start) == paths
    rep = verify_supervisor(Supervisor.from_plan(models, start, plan, rounds), layout=lay)
    assert rep.ok, rep.problems


def test_the_default_mode_retimes_small_fleets_and_keeps_the_guarantee(case_layout):
    """12 robots on the case-study layout: the space-time plan takes 25 rounds, re-timed 23;
    the re-timed plan is verified, keeps the paths, is no shorter than CP-SAT's optimum over
    all plans (an independent model), and the same on a second call."""
    models = build_models(case_layout, random_tasks(case_layout, 12, 1))
    plain = isupcon(models, retime=0)
    sup = isupcon(models)
    assert plain.stats.retimed_from == 0
    assert sup.stats.retimed_from == plain.makespan_rounds == 25
    assert sup.makespan_rounds == 23 >= lower_bound(models)
    assert verify_supervisor(sup, layout=case_layout).ok
    assert plan_paths(models, sup.plan) == plan_paths(models, plain.plan)
    opt = optimal_makespan(models, time_limit=60, hint=sup.round_events(),
                           horizon=sup.makespan_rounds)
    assert opt.status == "optimal" and opt.makespan <= sup.makespan_rounds
    assert isupcon(models).plan == sup.plan


def test_no_retiming_beyond_its_fleet_size_or_at_the_lower_bound(case_layout, monkeypatch):
    import importlib

    iso = importlib.import_module("fleet.supervision.isupcon")  # (the package's isupcon is the function)
    models = build_models(case_layout, random_tasks(case_layout, 12, 1))
    monkeypatch.setattr(iso, "RETIME_ROBOTS", 11)
    assert isupcon(models).stats.retimed_from == 0
    monkeypatch.setattr(iso, "RETIME_ROBOTS", 12)
    assert isupcon(models).stats.retimed_from == 25
    one = build_models(case_layout, random_tasks(case_layout, 1, 0))
    assert isupcon(one).stats.retimed_from == 0  # a lone robot's plan is its lower bound


def test_fleet_supervise_retime_option(capsys):
    assert main(["supervise", "--batches", "2", "--verify"]) == 0
    out = capsys.readouterr().out
    assert "re-timed by CP-SAT" in out and "verified            yes" in out
    assert main(["supervise", "--batches", "2", "--retime", "0"]) == 0
    assert "re-timed" not in capsys.readouterr().out
    assert main(["supervise", "--retime", "-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--retime" in err
