"""iSupCon's ``mode="faithful"``: the paper's Algorithm 1 as printed, made iterative.

The set R of robots still to be chosen in the current pass (line 6), the counter D of
consecutive robot choices without a collision-free event (line 7), one robot chosen at a time
(line 10), its events tried one after another (line 17), recursion into every collision-free
successor (line 30) without a visited check, and trim of the explored automaton once the
all-delivered state is reached (line 28); :func:`fleet.supervision.isupcon.isupcon` describes
what its giving up means (no proof, unless D is local and every choice was explored).
"""

from __future__ import annotations

import random
import time
from collections import deque
from collections.abc import Sequence

from fleet.errors import BudgetExceededError, NoSupervisorError
from fleet.models.automaton import RobotModel
from fleet.supervision.budget import Budget
from fleet.supervision.supervisor import SearchStats, Supervisor
from fleet.supervision.timed import split_rounds
from fleet.types import Event

__all__ = ["faithful_search"]


def faithful_search(
    models: Sequence[RobotModel], start: list[int], seed: int | None, budget: Budget, *,
    local_d: bool = False,
) -> Supervisor:
    """Algorithm 1 from ``start`` (see the module docstring): a supervisor, or
    :class:`~fleet.errors.BudgetExceededError`, or :class:`~fleet.errors.NoSupervisorError`
    (``proven`` False unless ``local_d`` explored every choice). ``seed=None``: the
    lowest-numbered robot and the lowest event first."""
    t0 = time.perf_counter()
    n = len(models)
    rng = random.Random(seed) if seed is not None else None
    stats = SearchStats(mode="faithful-local" if local_d else "faithful")
    q0 = tuple(start)
    goal = tuple(m.marked for m in models)
    delivery = models[0].delivery if models else 0
    if q0 == goal:
        return Supervisor.from_plan(models, q0, [], [], stats)
    ids: dict[tuple[int, ...], int] = {q0: 0}
    delta: set[tuple[int, Event, int]] = set()
    everyone = list(range(n))
    R = list(everyone)  # line 6
    D = 0  # line 7

    def choose(q: tuple[int, ...]) -> tuple[int, list[tuple[Event, int]]]:
        """Lines 10-16: choose k in R, update R, D += 1, and list Sigma_k(q_k)."""
        nonlocal R, D
        k = rng.choice(R) if rng is not None else min(R)
        if len(R) == 1:
            R = list(everyone)
        else:
            R.remove(k)
        D += 1
        evs = sorted(models[k].succ[q[k]])
        if rng is not None:
            rng.shuffle(evs)
        return k, evs

    # States whose activation returned (local D only): no collision-free way to the goal from
    # them, since every robot's every event there collides or leads to such a state (robots'
    # automata are acyclic, so is their product). Skipped like collisions, so that the search
    # never explores a state twice and ends with a proof.
    dead: set[tuple[int, ...]] = set()
    # A frame is one activation of isupcon(q): [q, k, events of k not yet tried, its own D].
    k, evs = choose(q0)
    stack: list[list] = [[q0, k, evs, 0]]
    path_events: list[Event] = []
    while stack:
        frame = stack[-1]
        q, k, evs, _ = frame
        if evs:
            e, t = evs.pop(0)  # lines 18-19
            if _blocked(models, q, k, t, delivery):
                continue  # line 20-21: collision
            nq = q[:k] + (t,) + q[k + 1 :]
            if nq in dead:
                continue  # (local D) explored before: no way on from there
            D = 0  # line 23
            stats.expanded += 1
            if not budget.spend():
                stats.seconds = time.perf_counter() - t0
                raise BudgetExceededError(
                    f"faithful iSupCon: budget ({budget.describe()}) exhausted with {len(ids)} "
                    f"states explored",
                    tuple(m.robot for m in models),
                )
            nid = ids.setdefault(nq, len(ids))  # line 25
            delta.add((ids[q], e, nid))  # line 26
            path_events.append(e)
            if nq == goal:  # lines 27-28
                stats.seconds = time.perf_counter() - t0
                return _trim(models, q0, ids, delta, path_events, stats)
            frame[3] = 0
            k2, evs2 = choose(nq)  # line 30: isupcon(q')
            stack.append([nq, k2, evs2, 0])
            continue
        if n > D:  # lines 34-35: go to line 10
            frame[1], frame[2] = choose(q)
            continue
        stack.pop()  # the activation returns
        if local_d:
            if all(_blocked(models, q, i, t, delivery) or q[:i] + (t,) + q[i + 1:] in dead
                   for i in range(n) for t in models[i].next_states[q[i]]):
                # Every event of every robot was tried here (a seeded choice of robots may
                # leave one out before D reaches n): no way on from q.
                dead.add(q)
            if stack:
                D = stack[-1][3]
        stats.backtracks += 1
        if path_events:
            path_events.pop()
    stats.seconds = time.perf_counter() - t0
    if local_d and q0 in dead:
        raise NoSupervisorError(
            f"no collision-free completion exists: faithful iSupCon (local D) explored every "
            f"choice from the initial state ({len(ids)} states)",
            tuple(m.robot for m in models),
        )
    err = NoSupervisorError(
        (f"faithful iSupCon (local D) returned to the initial state after {len(ids)} states "
         "before trying every robot's events there (the seeded choice of robots chose one "
         "twice), so this does not prove that no supervisor exists" if local_d else
         "faithful iSupCon (Algorithm 1 as printed) returned to the initial state without "
         f"reaching the goal after {len(ids)} states; its backtracking retries only the events "
         "of the robot chosen at each state, so this does not prove that no supervisor exists")
        + " (use --mode default for a verdict)",
        tuple(m.robot for m in models),
    )
    err.proven = False  # type: ignore[attr-defined]
    raise err


def _blocked(models: Sequence[RobotModel], q: tuple[int, ...], k: int, t: int, delivery: int) -> bool:
    """Whether robot ``k`` entering its state ``t`` collides with a robot of ``q`` (line 20)."""
    c = models[k].cells[t]
    return 0 < c < delivery and any(models[i].cells[q[i]] == c for i in range(len(q)) if i != k)


def _trim(
    models: Sequence[RobotModel],
    q0: tuple[int, ...],
    ids: dict[tuple[int, ...], int],
    delta: set[tuple[int, Event, int]],
    plan: list[Event],
    stats: SearchStats,
) -> Supervisor:
    """Keep the explored states that reach the all-delivered state (reachable by construction)."""
    goal_id = ids[tuple(m.marked for m in models)]
    back: dict[int, list[int]] = {}
    for s, _, t in delta:
        back.setdefault(t, []).append(s)
    keep = {goal_id}
    queue = deque([goal_id])
    while queue:
        t = queue.popleft()
        for s in back.get(t, ()):
            if s not in keep:
                keep.add(s)
                queue.append(s)
    # Renumber: the initial state stays 0, then by first discovery.
    order = sorted(keep)
    new = {old: i for i, old in enumerate(order)}
    edges = sorted((new[s], e, new[t]) for s, e, t in delta if s in keep and t in keep)
    stats.dead_states = len(ids) - len(keep)
    return Supervisor(
        tuple(models),
        q0,
        edges,
        len(order),
        new[goal_id],
        list(plan),
        split_rounds(models, plan),
        stats,
    )
