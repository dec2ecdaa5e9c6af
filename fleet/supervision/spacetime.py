"""Prioritized space-time planning over the robots' own automata.

The sequential-clearance search (:mod:`fleet.supervision.clearance`) lets a robot move only if every robot
whose path crosses the target cell comes later in its priority order; as the fleet grows that
serialises it. Here each robot instead reserves *cells over time*: robots are planned one after
another, each by an A* search over (local state of its own automaton, round), where it may move
along its automaton or wait, and may not be in a cell another planned robot holds in that round.
As in the paper's rounds (DESIGN.md), a robot may follow another into the cell that robot leaves
in the same round; a swap or a rotation around a cycle is refused.

Why every plan is complete, collision-free and nonblocking:

1. A robot in the waiting area can always wait there (it is shared and unbounded). Once the last
   planned robot has left the grid (round ``H``), the grid is free, so the robot can enter and
   drive along any path of its automaton: a plan always exists, and the A* search, which tries
   waiting at every state, finds one or gives up at its budget. Giving up, it has shown that no
   plan ends before some round: the robot then waits off the grid until it could just make that
   round and is searched again from there (a few times, as long as these optional searches fit
   in a quarter of the budget), and failing that the wait-then-go plan is used.
2. Robots that stand on the grid are planned first, greedily: a robot is planned only when its
   automaton has a path avoiding the cells of every on-grid robot not yet planned, and its
   search treats those cells as walls for all time. So nobody planned before a robot ever
   enters its cell: it can always wait where it stands until round ``H`` and then leave along
   that path. Removing a robot only frees cells, so if any order of the robots has this property
   (a sequential-clearance certificate exists), the greedy choice finds one. If none does, the
   planner stops (:class:`StuckError`) and iSupCon falls back to the exhaustive core search;
   :func:`yielding_plan` instead lets robots back off to clear one robot's way and goes on
   (:mod:`fleet.supervision.yielding`, which says why this keeps the guarantee).
3. Each robot's plan is a path of its own automaton, which is acyclic and ends in delivery; the
   merged plan is one string of events from the current state to all-delivered in which no two
   robots hold a cell at once. The supervisor is its prefix closure, so every state it reaches
   can complete the plan: nonblocking by construction. Every plan is still replayed by the
   independent verifier before execution.

Incremental use (:func:`prioritized_plan` with ``keep``): the robots of the previous plan keep
their timed events as reservations and only the others are planned. New robots from the waiting
area always succeed (1.); a robot on the grid planned around kept reservations has no such
guarantee, and the caller replans from scratch if that search gives up.

Failed robots (``rescues``): a failed robot holds its cell until its rescuer docks there, and
the cell is an ordinary one afterwards. Each rescuer not kept is planned before every other robot
but the ``ahead`` ones (the cells of the robots on the grid still to plan and of the other failed
robots are walls to it: if they cut every way, :class:`StuckError` names the robots on the least
obstructed one, which the caller can plan ``ahead``, around the failed robot); then its failed
robot's cell is reserved for the rounds before the rescuer enters it, so the robots planned after
it pass there only once the rescuer has docked (or wait). A kept rescuer's docking round is read
off its kept moves.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, TypedDict

from fleet.errors import BudgetExceededError, FleetError
from fleet.models.automaton import RobotModel
from fleet.supervision.budget import Budget
from fleet.supervision.reservations import Reservations, cycle_free, plan_robot
from fleet.supervision.timed import (
    Timed,
    insert_moves,
    merge_moves,
    per_round,
    timed_moves,
    track,
)
from fleet.supervision.walks import find_path, least_walled_path
from fleet.supervision.yielding import BackedOff, Sidings, make_way
from fleet.types import Event

if TYPE_CHECKING:
    from typing_extensions import Unpack

__all__ = ["StuckError", "prioritized_plan", "yielding_plan"]

EXPANSIONS_PER_EVENT = 64
"""A* budget of one robot: this many expansions per event of its trip plus per round of the
reservations; beyond that the wait-then-go plan (always valid for a waiting robot) is used."""

DELAYED_ENTRY_TRIES = 4
"""Searches again, each with the robot waiting off the grid for as long as the last one proved
necessary, before a waiting robot falls back to the wait-then-go plan."""

OPTIONAL_SHARE = 0.25
"""Share of a search's state budget that optional work (the delayed searches) may spend in all,
and share of its time limit after which no optional work starts (:meth:`Budget.spares`): so
that trying to do better rarely leaves the searches every robot needs short (online, at 1,000
robots, delayed searches with no such limit exhausted the incremental replans, which then fell
back to replanning the whole fleet)."""


class StuckError(FleetError):
    """The prioritized planner could not plan a robot on the grid (no verdict: fall back).

    ``robots`` are the robots it could not plan; ``by_kept`` says that kept reservations (not
    the robots still to plan) cut the robot off, so re-planning kept robots can help.
    """

    def __init__(
        self, message: str, robots: tuple[int, ...] = (), by_kept: bool = False,
        rescuer: int | None = None,
    ) -> None:
        super().__init__(message)
        self.robots = robots
        self.by_kept = by_kept
        self.rescuer = rescuer
        """With ``rescuer``: ``robots`` stand on the grid on every way of that rescue robot to
        its failed robot (they have to move first, around the failed robot)."""


def prioritized_plan(
    models: Sequence[RobotModel],
    initial: Sequence[int] | None = None,
    *,
    keep: Mapping[int, Timed] | None = None,
    base: tuple[Sequence[Event], Sequence[int]] | None = None,
    budget: Budget | None = None,
    first: Sequence[int] = (),
    prefix: Mapping[int, Timed] | None = None,
    rescues: Mapping[int, int] | None = None,
    ahead: Sequence[int] = (),
) -> tuple[list[Event], list[int]]:
    """A complete collision-free plan by prioritized space-time search; ``(plan, rounds)``.

    The robots move along the automata given (see :func:`yielding_plan` for a planner that may
    let robots back off).

    Parameters
    ----------
    models, initial
        The robots' automata and their local states now.
    keep
        Robot index -> timed moves ``(round, event, state reached)`` of robots whose plan
        stays as it is (reserved first, in any order); the others are planned around them.
        The caller vouches that these moves are legal and collision-free among themselves
        (they are the rest of a verified plan); the result is verified before execution.
    base
        The plan ``(events, rounds)`` the kept moves were read from, with their rounds as its
        round numbers: its order is kept for them (its other robots' events are dropped) and
        only the rounds that gain moves are reordered.
    first
        Robot indices planned before the others of their kind (on the grid, waiting), in this
        order; the rest go longest remaining trip first.
    budget
        Counts A* expansions; its states and seconds bound the whole call.
    prefix
        Robot index -> timed moves to start its plan with (the start of its previous plan):
        followed as far as they fit the reservations made before it, then searched on from
        there (or from its start, if that fails).
    rescues
        Robot index of a rescuer -> the cell of the failed robot it docks with: that cell is held
        until the rescuer enters it (see the module docstring). The caller vouches that no kept
        robot enters the cell before then (none at all if the rescuer is not kept).
    ahead
        Robot indices on the grid planned before the rescuers, in this order (robots in a
        rescuer's way; their automata should avoid the failed robots' cells).

    Raises
    ------
    BudgetExceededError
        The budget ran out (no verdict).
    StuckError
        A robot on the grid could not be planned (no sequential-clearance order of the robots on
        the grid exists, or, with ``keep``, kept reservations cut it off): no verdict.

    Examples
    --------
    Two robots on a 3 x 3 grid, robot 1 in cell 4 and robot 2 above it in cell 1, both leaving
    by goal 7: robot 2 follows robot 1 down the column, each round moving both.

    >>> from fleet.models.layout import parse_ascii
    >>> from fleet.models.batch import build_models
    >>> from fleet.types import Task
    >>> ms = build_models(parse_ascii(["..."] * 3),
    ...                   [Task(1, 1, 7, position=4), Task(2, 1, 7, position=1)])
    >>> prioritized_plan(ms)
    ([15, 25, 15, 25, 25], [2, 2, 1])
    """
    ms = list(models)
    pos = list(initial) if initial is not None else [m.initial for m in models]
    return _prioritized(ms, pos, None, keep=keep, base=base, budget=budget, first=first,
                        prefix=prefix, rescues=rescues, ahead=ahead)


class PlanOptions(TypedDict, total=False):
    """The keyword arguments of :func:`prioritized_plan`, for :func:`yielding_plan`."""

    keep: Mapping[int, Timed] | None
    base: tuple[Sequence[Event], Sequence[int]] | None
    budget: Budget | None
    first: Sequence[int]
    prefix: Mapping[int, Timed] | None
    rescues: Mapping[int, int] | None
    ahead: Sequence[int]


def yielding_plan(
    models: Sequence[RobotModel],
    initial: Sequence[int] | None = None,
    *,
    sidings: Sidings,
    **options: Unpack[PlanOptions],
) -> tuple[list[Event], list[int], list[RobotModel], list[int]]:
    """:func:`prioritized_plan` where robots on the grid may back off to let others pass
    (:mod:`fleet.supervision.yielding`): ``(plan, rounds, models, initial)``, with the new
    automata of the robots that back off (and their local states, 0) in place of theirs.

    Robots back off only when no robot on the grid can be planned otherwise; the arguments are
    those of :func:`prioritized_plan`, with ``sidings`` the grid to back off on.

    Examples
    --------
    Two robots head-on in a one-cell corridor with a side cell (3): robot 2 backs off into it.

    >>> from fleet.models.layout import Layout, parse_ascii
    >>> from fleet.models.automaton import GridPaths, build_model
    >>> from fleet.types import Task
    >>> g = parse_ascii([".....", "##.##"])
    >>> lay = Layout(g.rows, g.cols, g.kinds, None, None, access="adjacent")
    >>> paths = GridPaths(lay)
    >>> tasks = [Task(1, 1, 5, position=2), Task(2, 5, 1, position=4)]
    >>> ms = [build_model(lay, t, paths=paths) for t in tasks]
    >>> remodel = lambda task: build_model(lay, task, paths=paths)
    >>> sd = Sidings(lay.neighbour_table, paths.passable, remodel)
    >>> plan, rounds, ms2, q = yielding_plan(ms, sidings=sd)
    >>> [c for c in ms2[1].cells[:3]]
    [4, 3, 8]
    """
    ms = list(models)
    pos = list(initial) if initial is not None else [m.initial for m in models]
    plan, rounds = _prioritized(ms, pos, sidings, **options)
    return plan, rounds, ms, pos


def _prioritized(
    models: list[RobotModel], pos: list[int], sidings: Sidings | None, *,
    keep: Mapping[int, Timed] | None = None,
    base: tuple[Sequence[Event], Sequence[int]] | None = None, budget: Budget | None = None,
    first: Sequence[int] = (), prefix: Mapping[int, Timed] | None = None,
    rescues: Mapping[int, int] | None = None, ahead: Sequence[int] = (),
) -> tuple[list[Event], list[int]]:
    """The body of :func:`prioritized_plan` (``models`` and ``pos`` updated where robots
    back off, with ``sidings``)."""
    if not models:
        return [], []
    budget = budget or Budget(None)
    delivery = models[0].delivery
    res = Reservations(delivery)
    plans: list[Timed | None] = [None] * len(models)
    for i, timed in (keep or {}).items():
        plans[i] = list(timed)
    res.reserve_kept([(i, models[i].cells, pos[i], timed) for i, timed in (keep or {}).items()])
    pending = {i: c for i, c in (rescues or {}).items() if plans[i] is None}
    for i, c in (rescues or {}).items():
        if i not in pending:
            _hold_until_docked(res, i, c, track(models[i], pos[i], plans[i] or []))
    todo = [i for i in range(len(models)) if plans[i] is None]
    on_grid = [i for i in todo if 0 < models[i].cells[pos[i]] < delivery]
    waiting = [i for i in todo if not 0 < models[i].cells[pos[i]] < delivery]
    front = {i: k for k, i in enumerate(first)}
    key = lambda i: (front.get(i, len(front)), -models[i].remaining[pos[i]],  # noqa: E731
                     models[i].robot)
    on_grid.sort(key=key)
    waiting.sort(key=key)
    walls = {models[i].cells[pos[i]] for i in on_grid}
    guaranteed = not keep
    # Robots in a rescuer's way first, around the failed robots not picked up yet.
    held = set(pending.values()) - walls
    walls |= held
    _plan_on_grid([i for i in ahead if plans[i] is None], models, pos, plans, res, walls, budget,
                  guaranteed, prefix or {},
                  rescuer=models[min(pending)].robot if pending else None)
    walls -= held
    on_grid = [j for j in on_grid if plans[j] is None]
    for i in sorted(pending, key=key):
        # A rescuer first, around everyone standing on the grid and the other failed robots.
        m, own, c = models[i], models[i].cells[pos[i]], pending.pop(i)
        walls.discard(own)
        walls_i = walls | set(pending.values())
        if find_path(m, pos[i], walls_i.__contains__, lambda c: 0) is None:
            at = {models[j].cells[pos[j]]: j for j in on_grid if j != i}
            way = _least_walled(m, pos[i], set(at), set(pending.values()))
            raise StuckError(f"rescue robot {m.robot} has no way to the failed robot in {c}",
                             tuple(models[at[x]].robot for x in way or ()), rescuer=m.robot)
        on_grid = [j for j in on_grid if j != i]
        waiting = [j for j in waiting if j != i]
        st = _plan_one(m, pos[i], res, walls_i, budget, guaranteed or not 0 < own < delivery,
                       (prefix or {}).get(i, ()))
        plans[i] = timed_moves(m, st)
        cells_on = [m.cells[s] for s in st]
        res.reserve(i, cells_on)
        _hold_until_docked(res, i, c, cells_on)
    _plan_on_grid(on_grid, models, pos, plans, res, walls, budget, guaranteed, prefix or {},
                  sidings=sidings)
    for i in waiting:
        m = models[i]
        st = _plan_one(m, pos[i], res, walls, budget, True, (prefix or {}).get(i, ()))
        plans[i] = timed_moves(m, st)
        res.reserve(i, [m.cells[s] for s in st])
    if keep and base is not None:
        return insert_moves(models, pos, plans, keep, base, res)
    return merge_moves(models, pos, plans, delivery)


def _plan_on_grid(
    on_grid: list[int], models: list[RobotModel], pos: list[int],
    plans: list[Timed | None], res: Reservations, walls: set[int], budget: Budget,
    guaranteed: bool, prefix: Mapping[int, Timed], rescuer: int | None = None,
    sidings: Sidings | None = None,
) -> None:
    """Plan the robots ``on_grid`` greedily (2. of the module docstring): a robot once its
    automaton has a path avoiding the cells of the others still to plan (``walls``), in the given
    order as far as possible. With ``rescuer`` (they are in its way) a :class:`StuckError` names
    the robots on their least obstructed ways instead. With ``sidings``, when no robot can be
    planned, robots back off to clear one's way (:func:`~fleet.supervision.yielding.make_way`;
    ``models`` and ``pos`` are updated)."""
    heads: dict[int, list[int]] = {}  # robots that backed off: their states up to the siding
    chains: dict[int, BackedOff] = {}  # and their first automata and chains
    while on_grid:
        left = []
        for i in on_grid:
            budget.check("planning the robots on the grid")
            m = models[i]
            head = heads.get(i)
            q = head[-1] if head else pos[i]
            own = m.cells[q]
            walls.discard(own)
            if find_path(m, q, walls.__contains__, lambda c: 0) is None:
                walls.add(own)
                left.append(i)
                continue
            if head:
                st = _plan_after(m, head, res, walls, budget, guaranteed)
            else:
                st = _plan_one(m, pos[i], res, walls, budget, guaranteed, prefix.get(i, ()))
            plans[i] = timed_moves(m, st)
            res.reserve(i, [m.cells[s] for s in st])
        if len(left) == len(on_grid) and sidings is not None and rescuer is None and make_way(
                left, models, pos, heads, res, walls, sidings, chains):
            on_grid = left
            continue
        if len(left) == len(on_grid):
            msg = f"no robot of {len(left)} on the grid can drive out past the others"
            if rescuer is None:
                raise StuckError(msg, tuple(models[i].robot for i in left))
            at = {models[j].cells[pos[j]]: j for j in range(len(models))
                  if plans[j] is None and models[j].cells[pos[j]] in walls}
            way = {c for i in left for c in _least_walled(models[i], pos[i], walls, set()) or ()}
            raise StuckError(msg, tuple(models[at[c]].robot for c in sorted(way) if c in at),
                             rescuer=rescuer)
        on_grid = left


def _least_walled(
    m: RobotModel, start: int, walls: set[int], forbidden: set[int]
) -> list[int] | None:
    """The cells in ``walls`` on the path of ``m`` from ``start`` through the fewest of them and
    none of ``forbidden`` (:func:`~fleet.supervision.walks.least_walled_path`)."""
    path = least_walled_path(m, start, walls, forbidden)
    return None if path is None else [c for c in path if c in walls]


def _hold_until_docked(res: Reservations, i: int, cell: int, track: Sequence[int]) -> None:
    """Reserve ``cell`` for the failed robot that rescuer ``i`` (cells ``track`` per round)
    picks up, for the rounds before the rescuer enters it (under the key ``-1 - i``)."""
    docked = next((t for t, c in enumerate(track) if c == cell), None)
    if docked is None:
        raise StuckError(f"the plan of rescuer {i} never reaches the failed robot in {cell}", ())
    res.reserve(-1 - i, [cell] * docked)


def _plan_one(
    m: RobotModel, start: int, res: Reservations, walls: set[int], budget: Budget,
    guaranteed: bool, prefix: Sequence[tuple[int, Event, int]] = (),
) -> list[int]:
    """One robot's states over rounds; with ``guaranteed``, wait-then-go if A* gives up.

    With a ``prefix`` (timed moves that fit the reservations: the start of the robot's previous
    plan) the search starts where the prefix ends, and on failure from its start."""
    if prefix:
        head = per_round(start, prefix)
        head = head[: _fitting(m, head, res, walls)]
        if len(head) > 1 and (
                states := _search(m, head[-1], len(head) - 1, res, walls, budget)[0]) is not None:
            return head[:-1] + states
    states, floor = _search(m, start, 0, res, walls, budget)
    if states is not None:
        return states
    if m.cells[start] == 0:
        # In the waiting area: no plan ends before round ``floor``, so search again with the
        # robot waiting there until it could just make that round, skipping the rounds the
        # search spent its expansions on; a few times, before waiting for the grid to clear.
        wait = 0
        for _ in range(DELAYED_ENTRY_TRIES):
            wait = max(floor - m.remaining[start], wait + 1)
            if wait >= res.horizon or not budget.spares(_cap(m, start, res), OPTIONAL_SHARE):
                break
            states, floor = _search(m, start, wait, res, walls, budget, optional=True)
            if states is not None:
                return [start] * wait + states
    return _wait_then_go(m, [start], res, walls, guaranteed)


def _plan_after(
    m: RobotModel, head: list[int], res: Reservations, walls: set[int], budget: Budget,
    guaranteed: bool,
) -> list[int]:
    """The states over rounds of a robot that backed off: ``head`` (rounds ``0..T``, to its
    siding, already reserved) and from there a search as in :func:`_plan_one`; failing that,
    with ``guaranteed``, it holds the siding (a wall to everyone planned after it backed off)
    until the grid is free and leaves then."""
    states, _ = _search(m, head[-1], len(head) - 1, res, walls, budget)
    if states is not None:
        return head[:-1] + states
    return _wait_then_go(m, head, res, walls, guaranteed)


def _cap(m: RobotModel, state: int, res: Reservations) -> int:
    """The per-robot expansion cap of a search from ``state`` (:data:`EXPANSIONS_PER_EVENT`)."""
    return EXPANSIONS_PER_EVENT * (m.remaining[state] + res.horizon + 1)


def _search(
    m: RobotModel, state: int, t0: int, res: Reservations, walls: set[int], budget: Budget,
    optional: bool = False,
) -> tuple[list[int] | None, int]:
    """:func:`plan_robot` from ``state`` at round ``t0`` with the per-robot expansion cap,
    charged to ``budget`` (and to its optional work, with ``optional``): the states from round
    ``t0`` (or ``None``) and the round before which no plan ends."""
    cap = _cap(m, state, res)
    states, used, floor = plan_robot(m, state, res, walls, max_expansions=cap, t0=t0,
                                     deadline=budget.deadline)
    if not budget.spend(used, check_clock=True, optional=optional):
        raise BudgetExceededError(
            f"space-time planning: budget ({budget.describe()}) exhausted at robot {m.robot}",
            (m.robot,),
        )
    return states, floor


def _wait_then_go(
    m: RobotModel, head: list[int], res: Reservations, walls: set[int], guaranteed: bool,
) -> list[int]:
    """When the search gave up: with ``guaranteed`` the robot waits where ``head`` ends until
    the grid is free and leaves then along a path avoiding ``walls``; else :class:`StuckError`."""
    if not guaranteed:
        raise StuckError(f"robot {m.robot} found no way past the kept reservations", (m.robot,),
                         by_kept=True)
    q = head[-1]
    tail = find_path(m, q, walls.__contains__, lambda c: 0)
    if tail is None:  # pragma: no cover - checked by the callers
        raise StuckError(f"robot {m.robot} has no path", (m.robot,))
    return head + [q] * max(res.horizon - (len(head) - 1), 0) + tail


def _fitting(m: RobotModel, head: Sequence[int], res: Reservations, walls: set[int]) -> int:
    """How many rounds of the states ``head`` (rounds 0, 1, ...) fit the reservations: no cell
    held by another robot or a wall, no swap or rotation."""
    cells, d, stride, occ = m.cells, res.delivery, res.stride, res.occ
    for t, s in enumerate(head):
        c = cells[s]
        if 0 < c < d and (c in walls or t * stride + c in occ):
            return t
        if t and cells[head[t - 1]] != c and not cycle_free(res, cells[head[t - 1]], c, t - 1):
            return t
    return len(head)
