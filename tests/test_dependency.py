"""The dependency policy's incremental schedule (fleet.physical.dependency) against a plain pass.

Oracle: the policy's definition walked once over the plan in order (``_reference`` below): a
move is commanded when its robot's previous move has reported and the last earlier move out of
its target cell has reported, or has started if the robot may follow it. The incremental
schedule must give the same moves, from scratch and when it reuses the moves of a schedule it
replaces (the plan's rest after a cut, with a robot dropped from it).
"""

from __future__ import annotations

import math
import random

from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import instances

from fleet.errors import FleetError
from fleet.models.batch import build_models
from fleet.physical.dynamics import PointMass
from fleet.physical.executor import schedule
from fleet.physical.moves import Timing, can_follow, has_lift, waypoint
from fleet.physical.plan_run import PlanRun
from fleet.supervision.isupcon import isupcon
from fleet.supervision.supervisor import Supervisor


def _reference(sup, layout, pm, t0, positions, speed, delay, busy, vacate):
    """(robot, event, src, dst, command, start, report, x0, follows) of each plan event."""
    timing = Timing(pm)
    state = list(sup.initial)
    index = {m.robot: i for i, m in enumerate(sup.models)}
    pos = {m.robot: positions.get(m.robot, waypoint(layout, m, m.cells[q]))
           for m, q in zip(sup.models, sup.initial, strict=True)}
    ready = {m.robot: max(t0, busy.get(m.robot, t0)) for m in sup.models}
    count = dict.fromkeys(index, 0)
    # cell -> (start, report, event, speed, no following): moves under way first (a robot
    # moving to delivery is not followed: it has left the plan)
    last_exit: dict[int, tuple] = {c: (mv.start, mv.report, mv.event, mv.speed,
                                       mv.dst == layout.delivery) for c, mv in vacate.items()}
    out = []
    d = layout.delivery
    for e in sup.plan:
        r = e // 10
        i = index[r]
        m = sup.models[i]
        b = dict(m.succ[state[i]])[e]
        a, c = m.cells[state[i]], m.cells[b]
        lift = (a == 0 and has_lift(layout, m, 0)) or (c == d and has_lift(layout, m, d))
        k = speed.get(r, 1.0)
        by_cell, follows = t0, False
        if 0 < c < d and c in last_exit:
            s_l, rep_l, ev_l, k_l, lift_l = last_exit[c]
            lead = (0, ev_l // 10, ev_l, c, 0, 0.0, s_l, rep_l, (0.0, 0.0), (0.0, 0.0), k_l)
            follows = not lift and not lift_l and can_follow(pm, _move(lead), e, k)
            by_cell = s_l if follows else rep_l
        command = max(ready[r], by_cell)
        start = command + delay(r, count[r])
        count[r] += 1
        x1 = waypoint(layout, m, c) if not 0 < c < d else layout.centre(c)
        if lift:
            dur, stop = timing((0.0, 0.0), (0.0, 1.0), k)[0], x1
        else:
            dur, stop = timing(pos[r], x1, k)
        out.append((r, e, a, c, command, start, start + dur, pos[r], follows))
        if 0 < a < d:
            last_exit[a] = (start, start + dur, e, k, lift)
        ready[r], pos[r], state[i] = start + dur, stop, b
    return out


def _move(fields):
    from fleet.physical.moves import Move
    return Move(*fields)


def _facts(moves):
    return [(mv.robot, mv.event, mv.src, mv.dst, mv.command, mv.start, mv.report, mv.x0,
             mv.follows) for mv in moves]


@settings(max_examples=150, deadline=None)
@given(inst=instances(robots=(2, 4), rows=(3, 6), cols=(3, 6)), seed=st.integers(0, 10**6))
def test_incremental_schedule_equals_the_plain_pass(inst, seed):
    layout, tasks = inst
    rng = random.Random(seed)
    try:
        models = build_models(layout, tasks)
        sup = isupcon(models)
    except FleetError:
        return  # no supervisor to schedule
    pm = PointMass((1.0, rng.choice([1.0, 1.5])), 0.1)
    speed = {m.robot: rng.choice([1.0, 1.0, 0.8, 1.3]) for m in models}

    def delay(r, n):
        return random.Random(hash((seed, r, n))).choice([0.0, 0.0, 0.3])

    moves = schedule(sup, layout, pm, policy="dependency", speed=speed, delay=delay)
    assert _facts(moves) == _reference(sup, layout, pm, 0.0, {}, speed, delay, {}, {})
    # Cut at a random time: the rest scheduled from there reusing the untaken moves equals
    # the rest scheduled from scratch, and with one robot dropped from it too.
    run = PlanRun(sup, moves)
    # Just after a move starts: moves under way hold cells (vacate) and robots (busy).
    cut = rng.choice(moves).start + rng.choice([1e-6, 0.5]) if moves else 0.0
    taken, _, _ = run.take(cut)
    rest, timed, untaken = run.rest()
    # The rest read off the schedule's columns is the rest read off its moves.
    plain_run = PlanRun(sup, list(moves))
    plain_run.take(cut)
    rest2, timed2, untaken2 = plain_run.rest()
    assert (rest.plan, rest.rounds, rest.initial) == (rest2.plan, rest2.rounds, rest2.initial)
    assert list(timed.items()) == list(timed2.items())
    assert list(untaken.items()) == list(untaken2.items())
    busy = {mv.robot: mv.report for mv in taken if mv.report > cut}
    vacate = {mv.src: mv for mv in taken if mv.report > cut and 0 < mv.src < layout.delivery}
    where = {}
    for mv in taken:
        where[mv.robot] = mv.stop if mv.stop is not None else mv.x1
    done = {mv.robot: 0 for mv in taken}
    for mv in taken:
        done[mv.robot] += 1

    def later(r, n):  # a move keeps its delay: numbered from the start of the run
        return delay(r, done.get(r, 0) + n)

    kw = dict(policy="dependency", t0=cut, positions=where, speed=speed, delay=later,
              busy=busy, vacate=vacate)
    again = schedule(rest, layout, pm, previous=untaken, **kw)  # read off the columns
    plain = schedule(rest, layout, pm, previous=dict(untaken), **kw)  # read off the moves
    fresh = schedule(rest, layout, pm, **kw)
    assert _facts(again) == _facts(plain) == _facts(fresh) == _reference(
        rest, layout, pm, cut, where, speed, later, busy, vacate)
    if len(rest.models) > 1 and rest.plan:
        gone = rng.choice([m.robot for m in rest.models])
        keep = [i for i, m in enumerate(rest.models) if m.robot != gone]
        fewer = Supervisor.from_plan([rest.models[i] for i in keep],
                                     [rest.initial[i] for i in keep],
                                     [e for e in rest.plan if e // 10 != gone],
                                     [1] * sum(e // 10 != gone for e in rest.plan))
        again = schedule(fewer, layout, pm, previous=untaken, **kw)
        assert _facts(again) == _reference(fewer, layout, pm, cut, where, speed, later, busy,
                                           vacate)
    assert not math.isnan(sum(mv.report for mv in again))


@settings(max_examples=150, deadline=None)
@given(inst=instances(robots=(3, 5), rows=(3, 6), cols=(3, 6)), seed=st.integers(0, 10**6))
def test_a_chain_of_schedules_each_reusing_the_last_equals_fresh_ones(inst, seed):
    """Robots dropped and taken back over four schedules, each reusing the moves of the one
    before: a move reused once with another lead must not be trusted later on the old one."""
    layout, tasks = inst
    rng = random.Random(seed)
    try:
        models = build_models(layout, tasks)
    except FleetError:
        return
    state, plan, live = [m.initial for m in models], [], list(range(len(models)))
    while live and len(plan) < 300:  # any interleaving: a schedule does not need a safe plan
        i = rng.choice(live)
        if not models[i].succ[state[i]]:
            live.remove(i)
            continue
        e, state[i] = rng.choice(models[i].succ[state[i]])
        plan.append(e)
    pm = PointMass((1.0, 1.0), 0.1)

    def delay(r, n):
        return random.Random(hash((seed, r, n))).choice([0.0, 0.0, 0.5])

    last: list = []
    for _ in range(4):
        robots = set(rng.sample([m.robot for m in models], rng.randint(1, len(models))))
        mine = [i for i, m in enumerate(models) if m.robot in robots]
        sub = Supervisor.from_plan([models[i] for i in mine], [models[i].initial for i in mine],
                                   [e for e in plan if e // 10 in robots],
                                   [1] * sum(e // 10 in robots for e in plan))
        speed = {r: rng.choice([1.0, 1.0, 2.0]) for r in robots}
        previous = {r: [mv for mv in last if mv.robot == r] for r in robots}
        got = schedule(sub, layout, pm, policy="dependency", delay=delay, speed=speed,
                       previous=previous)
        assert _facts(got) == _facts(schedule(sub, layout, pm, policy="dependency",
                                              delay=delay, speed=speed))
        last = got
