"""The verifier's per-robot, per-cell check of a one-path plan against its event-by-event walk.

``_linear_clean`` decides a plan robot by robot and cell by cell (numpy); ``_walk_linear`` replays
it event by event and names the problems. On random plans, legal or not (random walks of the
robots' automata, interleaved at random, with obstacles, failed robots' cells, events of unknown
robots and broken rounds), the first must find a plan clean exactly when the second finds no
problem.
"""

from __future__ import annotations

import random

from hypothesis import event, given, settings
from hypothesis import strategies as st
from strategies import instances

from fleet.errors import UnreachableError
from fleet.models.batch import build_models
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.verify import (
    VerificationReport,
    _docks,
    _linear_clean,
    _walk_linear,
    verify_supervisor,
)


def _random_plan(models, rng: random.Random, finish: bool):
    """Events of random walks through each automaton, interleaved at random; with ``finish``
    every walk runs to delivery."""
    state = [m.initial for m in models]
    plan: list[int] = []
    live = list(range(len(models)))
    while live and len(plan) < 400:
        i = rng.choice(live)
        succ = models[i].succ[state[i]]
        if not succ or (not finish and rng.random() < 0.05):
            live.remove(i)
            continue
        e, b = rng.choice(succ)
        plan.append(e)
        state[i] = b
    return plan


def _rounds(n: int, rng: random.Random) -> list[int]:
    out = []
    while n > 0:
        k = rng.randint(1, min(n, 3))
        out.append(k)
        n -= k
    return out


@settings(max_examples=300, deadline=None)
@given(inst=instances(robots=(2, 4), rows=(3, 6), cols=(2, 6)), seed=st.integers(0, 10**6),
       finish=st.booleans(), damage=st.sampled_from(
           ["none", "none", "swap", "drop", "foreign", "rounds", "blocked", "dock"]))
def test_fast_check_agrees_with_the_walk(inst, seed, finish, damage):
    layout, tasks = inst
    rng = random.Random(seed)
    try:
        models = build_models(layout, tasks)
    except UnreachableError:
        return  # no automaton to walk
    plan = _random_plan(models, rng, finish)
    if damage == "swap" and len(plan) > 1:
        k = rng.randrange(len(plan) - 1)
        plan[k], plan[k + 1] = plan[k + 1], plan[k]
    elif damage == "drop" and plan:
        del plan[rng.randrange(len(plan))]
    elif damage == "foreign":
        plan.insert(rng.randint(0, len(plan)), 999 * 10 + 5)
    rounds = [1] * len(plan) if damage != "rounds" else _rounds(len(plan) + rng.choice([0, 1]), rng)
    blocked = frozenset()
    if damage == "blocked":
        blocked = frozenset(rng.sample(layout.aisle_cells(), 1))
    until = {}
    if damage == "dock":
        until = {rng.choice(layout.aisle_cells()): rng.choice([models[0].robot, 12345])}
    sup = Supervisor.from_plan(models, [m.initial for m in models], plan, rounds)
    docks = _docks(sup.models, until)
    walk = VerificationReport()
    _walk_linear(sup, layout, blocked, walk, docks)
    event(f"{damage}: {'clean' if walk.ok else 'rejected'}")
    # Twice: the second run reads the transitions remembered by the first.
    for _ in range(2):
        assert _linear_clean(sup, layout, blocked, docks) == walk.ok, walk.problems
    full = verify_supervisor(sup, layout=layout, blocked=blocked, until_docked=until)
    assert full.ok == walk.ok and full.problems[:1] == walk.problems[:1]
    # The rest of the plan from a later state: the remembered walks are reused from there.
    k = rng.randint(0, len(plan))
    state = [m.initial for m in models]
    index = {m.robot: i for i, m in enumerate(models)}
    for e in plan[:k]:
        i = index.get(e // 10)
        nxt = None if i is None else next((b for ee, b in models[i].succ[state[i]] if ee == e), None)
        if nxt is None:
            return  # no state to cut at
        state[i] = nxt
    rest = Supervisor.from_plan(models, state, plan[k:], [1] * (len(plan) - k))
    walk = VerificationReport()
    _walk_linear(rest, layout, blocked, walk, docks)
    assert _linear_clean(rest, layout, blocked, docks) == walk.ok, walk.problems
