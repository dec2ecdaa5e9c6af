"""iSupCon: incremental supervisory control (paper Algorithm 1) in two modes.

``mode="faithful"``
    Algorithm 1 as printed, made iterative: the set R of robots still to be chosen in the current
    pass (line 6), the counter D of consecutive robot choices without a collision-free event
    (line 7), one robot chosen at a time (line 10), its events tried one after another (line 17),
    recursion into every collision-free successor (line 30) without a visited check, and trim of
    the explored automaton once the all-delivered state is reached (line 28). With ``seed=None``
    the lowest-numbered robot of R and the lowest event are chosen first; a seed picks at random.

    Read literally, backtracking at a state retries only the remaining events of the robot chosen
    there, because D keeps the value the deeper call left it with (at least n). The search can
    therefore return to the initial state without reaching the goal even when a supervisor exists;
    this implementation reports that as a :class:`~fleet.errors.NoSupervisorError` with
    ``proven=False`` rather than as a proof.

``mode="default"``
    The same contract (collision-free, nonblocking, trimmed, as many robots per round as possible)
    with searches that never backtrack exponentially: prioritized space-time planning over the
    robots' automata (:mod:`fleet.supervision.spacetime`); where it cannot plan the robots on the
    grid and the caller allows robots to back off (``sidings``), PIBT
    (:mod:`fleet.supervision.pibt`, first when most robots stand on the grid) and the space-time
    planner with robots backing off one way at a time (:mod:`fleet.supervision.yielding`); and
    the sequential-clearance search (:mod:`fleet.supervision.clearance`), whose exhaustive core
    search is the only one that concludes "no supervisor" (for the automata given). Plans are
    compacted (:func:`compact_plan`): each event moves to the earliest round allowed by its
    robot's previous event and by the order of robots in the cell it enters.

Both modes start from any joint state, take a seed, and a budget of expanded states and seconds.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from fleet.errors import BudgetExceededError, NoSupervisorError, ScenarioError
from fleet.models.automaton import RobotModel
from fleet.supervision.budget import MAX_STATES, Budget
from fleet.supervision.clearance import ENTRY_RULES, certified_plan
from fleet.supervision.compact import compact_plan
from fleet.supervision.faithful import faithful_search
from fleet.supervision.neighbourhood import improve
from fleet.supervision.pibt import pibt_plan
from fleet.supervision.retime import retime_plan
from fleet.supervision.spacetime import StuckError, prioritized_plan, yielding_plan
from fleet.supervision.supervisor import SearchStats, Supervisor
from fleet.supervision.timed import split_rounds
from fleet.supervision.yielding import Sidings
from fleet.types import Event

__all__ = [
    "MODES", "PIBT_FIRST", "SEARCHES", "isupcon", "lower_bound", "split_rounds", "compact_plan",
    "mostly_on_grid", "pibt_supervisor", "yielding_supervisor",
]

MODES = ("default", "faithful")
SEARCHES = ("auto", "spacetime", "clearance", "pibt")
"""Default-mode searches: prioritized space-time planning (:mod:`fleet.supervision.spacetime`, falling back
to the clearance search where it cannot plan the robots on the grid), the sequential-clearance
search alone (:mod:`fleet.supervision.clearance`), PIBT alone (:mod:`fleet.supervision.pibt`,
needs ``sidings``), or ``auto``: space-time, and for at most :data:`PORTFOLIO_ROBOTS` robots also
the clearance portfolio, keeping the plan with fewer rounds."""
PIBT_FIRST = 0.5
"""With sidings, the default search starts with PIBT when more than this share of the robots
stands on the grid."""
PORTFOLIO_ROBOTS = 100
"""Up to this many robots the default mode tries every entry rule and keeps the best plan."""
RETIME_ROBOTS = 25
"""Up to this many robots the default mode's plan is re-timed by CP-SAT
(:mod:`fleet.supervision.retime`); beyond, a second of its work rarely shortens it."""
RETIME_WORK = 1.0
"""CP-SAT's deterministic time for the re-timing (about 0.05-1.5 s at 10-20 robots and up to
6 s at 25 on a 2-core EPYC): the default of ``isupcon(retime=...)``."""


def lower_bound(models: Sequence[RobotModel], initial: Sequence[int] | None = None) -> int:
    """The trivial makespan bound in rounds: the longest single robot's own trip."""
    pos = initial if initial is not None else [m.initial for m in models]
    return max((m.remaining[q] for m, q in zip(models, pos, strict=True)), default=0)


def isupcon(
    models: Sequence[RobotModel],
    *,
    mode: str = "default",
    initial: Sequence[int] | None = None,
    seed: int | None = None,
    max_states: int | None = MAX_STATES,
    time_limit: float | None = None,
    d_scope: str = "global",
    entry: str = "auto",
    search: str = "auto",
    sidings: Sidings | None = None,
    pibt: bool = True,
    retime: float = RETIME_WORK,
) -> Supervisor:
    """Compute a collision-free, nonblocking supervisor for ``models``.

    Parameters
    ----------
    models
        One automaton per robot (distinct robot numbers).
    mode
        ``"default"`` or ``"faithful"`` (Algorithm 1 as printed).
    initial
        Joint state to start from (local state per robot); default: each model's initial state.
    seed
        Tie-breaking seed; ``None`` is deterministic in robot order.
    max_states, time_limit
        Budget of each search (the space-time planner, then the clearance search where it falls
        back or competes): states expanded and seconds.
    entry
        Default mode only: the order in which robots leave the waiting area, one of
        :data:`fleet.supervision.clearance.ENTRY_RULES`, or ``"auto"``: with at most
        :data:`PORTFOLIO_ROBOTS` robots every rule is tried and the plan with the fewest rounds
        kept (a few milliseconds each), above that ``"longest"`` (longest trip first).
    search
        Default mode only, one of :data:`SEARCHES`.
    sidings
        Default mode only: where space-time planning finds no robot on the grid that can drive
        out past the others, it plans again letting robots back off on this grid
        (:func:`~fleet.supervision.spacetime.yielding_plan`) before the clearance search; the
        supervisor then has the new automata of the robots that back off. PIBT
        (:mod:`fleet.supervision.pibt`) comes first there, and before everything when more than
        :data:`PIBT_FIRST` of the robots stand on the grid.
    pibt
        With ``sidings``: whether to try PIBT (``False``: the caller already did).
    retime
        Default mode only, at most :data:`RETIME_ROBOTS` robots: CP-SAT's deterministic time for
        re-timing the plan's paths (:func:`~fleet.supervision.retime.retime_plan`: the same
        paths, each cell's order of robots chosen anew; kept only if shorter and accepted by the
        verifier; the same plan on every machine); ``0`` skips it. Not for PIBT's plans.
    d_scope
        Faithful mode only. ``"global"``: D is one variable, as printed (lines 7, 16, 23).
        ``"local"``: each activation of ``isupcon`` keeps its own D, so that after a deeper call
        returns the other robots are tried too; this is the reading the proof of Theorem 1 needs
        ("the algorithm will always explore new transitions"). With a memo of dead states (an
        activation that returned: every event there collides or leads to one) it never explores
        a state twice, so it ends, and its "no supervisor" is a proof.

    Raises
    ------
    NoSupervisorError
        The search was exhausted; ``err.robots`` names the robots involved.
    BudgetExceededError
        The budget ran out before a verdict.

    Examples
    --------
    >>> from fleet.models.layout import parse_ascii
    >>> from fleet.models.batch import build_models
    >>> from fleet.types import Task
    >>> lay = parse_ascii(["....", ".#.#", "...."])
    >>> ms = build_models(lay, [Task(1, 1, 9, item=6), Task(2, 3, 11, item=8)])
    >>> sup = isupcon(ms)
    >>> sup.makespan_rounds, lower_bound(ms)
    (6, 6)
    """
    if mode not in MODES:
        raise ScenarioError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    robots = [m.robot for m in models]
    if len(set(robots)) != len(robots):
        raise ScenarioError(f"duplicate robot ids in {robots}")
    start = list(initial) if initial is not None else [m.initial for m in models]
    budget = Budget(max_states, time_limit)
    end = None if time_limit is None else budget.start + time_limit

    def left(states: int | None) -> Budget:
        """A budget for the next search of this call: ``states``, and the seconds left of
        ``time_limit`` (the limit holds for the whole call)."""
        if end is None:
            return Budget(states, None)
        return Budget(states, max(0.0, end - time.perf_counter()), of=time_limit)

    if mode == "default":
        if search not in SEARCHES:
            raise ScenarioError(f"search {search!r} is not one of {', '.join(SEARCHES)}")
        best: tuple[list[Event], list[int], SearchStats] | None = None
        if search == "pibt":
            if sidings is None:
                raise ScenarioError("search 'pibt' needs sidings (where robots may back off)")
            got = pibt_supervisor(models, start, sidings, budget, seed)
            if got is None:
                raise BudgetExceededError(
                    f"PIBT did not deliver every robot within its rounds or budget "
                    f"({budget.describe()})", tuple(robots))
            return got
        pibt_left = sidings is not None and pibt  # PIBT runs at most once per call

        def pibt_once() -> Supervisor | None:
            """PIBT with the states of a budget of its own and the time left, if not tried."""
            nonlocal pibt_left
            if not pibt_left or sidings is None:
                return None
            pibt_left = False
            return pibt_supervisor(models, start, sidings, left(max_states), seed)

        if search == "auto" and mostly_on_grid(models, start):
            # Most robots stand on the grid (MAPF rules, a fleet-wide replan mid-run): robots
            # that never back off rarely get past each other there, and PIBT is fast; the
            # searches below run only if it gives up.
            got = pibt_once()
            if got is not None:
                return got
        if search != "clearance":
            t0 = time.perf_counter()
            try:
                plan, rounds = _reordered(models, start, budget)
            except StuckError:
                # Robots on the grid without a clearance order: with sidings, some back off
                # to let others pass; else (or if that is stuck too) the clearance search
                # decides, with a budget of its own.
                # (PIBT first, fast at any size; the space-time search with robots backing off
                # one way at a time where PIBT goes round in circles, as in a dead end)
                got = pibt_once() or (yielding_supervisor(models, start, sidings, left(None))
                                      if sidings else None)
                if got is not None:
                    return got
                budget = left(max_states)
            except BudgetExceededError:
                # No verdict: PIBT (with sidings), then the clearance search decides, each with
                # the states of a budget of its own and the time left.
                got = pibt_once()
                if got is not None:
                    return got
                budget = left(max_states)
            else:
                stats = SearchStats(mode="default", method="spacetime", expanded=budget.used,
                                    seconds=time.perf_counter() - t0, certified_from=0)
                best = (plan, rounds, stats)
                if search == "spacetime" or len(models) > PORTFOLIO_ROBOTS:
                    return _retimed(models, start, best, retime, end)
        if entry == "auto":
            rules = list(ENTRY_RULES) if len(models) <= PORTFOLIO_ROBOTS else ["longest"]
        elif entry in ENTRY_RULES:
            rules = [entry]
        else:
            raise ScenarioError(f"entry rule {entry!r} is not 'auto' or one of {ENTRY_RULES}")
        waiting = any(m.cells[q] == 0 for m, q in zip(models, start, strict=True))
        fallback = best is None
        for k, rule in enumerate(rules):
            try:
                # The first rule's budget is the one left by a space-time search that fell back
                # (a fresh one), the others get their own.
                plan, rounds, stats = certified_plan(
                    models, start, seed=seed,
                    budget=budget if k == 0 and fallback else left(max_states),
                    entry=rule,
                )
            except (NoSupervisorError, BudgetExceededError):
                if fallback:
                    raise
                break  # the space-time plan stands
            # The certified search fixes paths and the order of robots in every cell;
            # compaction then moves each event to the earliest round that order allows.
            plan, rounds = compact_plan(models, start, plan, budget=left(None), rounds=rounds)
            if best is None or len(rounds) < len(best[1]):
                best = (plan, rounds, stats)
            if not waiting or stats.core:
                break  # the entry order matters only for robots still waiting, without a core
        if best is None:  # pragma: no cover - rules is never empty
            raise ScenarioError("no entry rule to try")
        return _retimed(models, start, best, retime, end)
    if d_scope not in ("global", "local"):
        raise ScenarioError(f"d_scope {d_scope!r} is not 'global' or 'local'")
    return faithful_search(models, start, seed, budget, local_d=d_scope == "local")


def _retimed(
    models: Sequence[RobotModel], start: list[int],
    best: tuple[list[Event], list[int], SearchStats], work: float, end: float | None,
) -> Supervisor:
    """The supervisor of the plan ``best``, re-timed by CP-SAT (``work``, see
    :func:`isupcon`'s ``retime``) with at most :data:`RETIME_ROBOTS` robots if that is shorter."""
    plan, rounds, stats = best
    if 0 < len(models) <= RETIME_ROBOTS and work > 0 and len(rounds) > lower_bound(models, start):
        t0 = time.perf_counter()
        got = retime_plan(models, start, plan, rounds, work=work, deadline=end)
        stats.seconds += time.perf_counter() - t0
        if got is not None:
            stats.retimed_from = len(rounds)
            plan, rounds = got
    return Supervisor.from_plan(models, start, plan, rounds, stats)


def yielding_supervisor(
    models: Sequence[RobotModel], initial: Sequence[int], sidings: Sidings, budget: Budget,
) -> Supervisor | None:
    """The supervisor of a space-time plan in which robots on the grid may back off to let
    others pass (:func:`~fleet.supervision.spacetime.yielding_plan`), compacted like the default
    mode's plans; ``None`` if it is stuck or out of budget (no verdict either way). Its automata
    are those of the plan (new ones for the robots that back off)."""
    t0 = time.perf_counter()
    start = list(initial)
    try:
        plan, rounds, ms, qs = yielding_plan(models, start, sidings=sidings, budget=budget)
    except (StuckError, BudgetExceededError):
        return None
    plan, rounds = compact_plan(ms, qs, plan, budget=budget, rounds=rounds)
    stats = SearchStats(mode="default", method="spacetime-yielding", expanded=budget.used,
                        seconds=time.perf_counter() - t0, certified_from=0)
    return Supervisor.from_plan(ms, qs, plan, rounds, stats)


def mostly_on_grid(models: Sequence[RobotModel], initial: Sequence[int]) -> bool:
    """More than :data:`PIBT_FIRST` of the robots stand on the grid (where PIBT goes first)."""
    on = sum(0 < m.cells[q] < m.delivery for m, q in zip(models, initial, strict=True))
    return on > PIBT_FIRST * len(models)


def pibt_supervisor(
    models: Sequence[RobotModel], initial: Sequence[int], sidings: Sidings, budget: Budget,
    seed: int | None = None,
) -> Supervisor | None:
    """The supervisor of a PIBT plan (:func:`~fleet.supervision.pibt.pibt_plan`: robots pushed
    out of their cells back off), compacted like the default mode's plans; ``None`` if PIBT did
    not deliver every robot within its rounds or ``budget`` (no verdict). Its automata are those
    of the plan (new ones for the robots that back off)."""
    t0 = time.perf_counter()
    got = pibt_plan(models, initial, sidings=sidings, budget=budget, seed=seed)
    if got is None:
        return None
    plan, rounds, ms, qs = got
    plan, rounds = compact_plan(ms, qs, plan, budget=budget, rounds=rounds)
    stats = SearchStats(mode="default", method="pibt", expanded=budget.used,
                        seconds=time.perf_counter() - t0, certified_from=0)
    return Supervisor.from_plan(ms, qs, plan, rounds, stats)


REORDER_PASSES = {200: 6, 500: 4}
"""Space-time passes by fleet size (at most this many robots: passes); beyond, one pass."""


def _reordered(
    models: Sequence[RobotModel], start: list[int], budget: Budget
) -> tuple[list[Event], list[int]]:
    """Prioritized space-time plans, each pass with the robots still moving in the last tenth
    of the rounds moved to the front of the priority order (the order hurt the robots that set
    the makespan);
    the plan with the fewest rounds is kept. Every pass is a complete plan, so stopping early
    (the budget) keeps the best so far. Beyond :data:`REORDER_PASSES`' sizes a pass costs
    seconds: one plan, improved by replanning neighbourhoods of it
    (:func:`~fleet.supervision.neighbourhood.improve`)."""
    passes = next((k for n, k in sorted(REORDER_PASSES.items()) if len(models) <= n), 1)
    if passes == 1:
        # Beyond the sizes with passes: one plan, then its latest robots replanned with the
        # robots in their way (fleet/supervision/neighbourhood.py), within its share of states.
        used = budget.used
        plan, rounds = prioritized_plan(models, start, budget=budget)
        plan, rounds = compact_plan(models, start, plan, budget=budget, rounds=rounds)
        return improve(models, start, plan, rounds, budget, budget.used - used)
    best: tuple[list[Event], list[int]] | None = None
    first: list[int] = []
    index = {m.robot: i for i, m in enumerate(models)}
    for k in range(passes):
        try:
            plan, rounds = prioritized_plan(models, start, budget=budget, first=first)
        except BudgetExceededError:
            if best is None:
                raise
            break
        plan, rounds = compact_plan(models, start, plan, budget=budget, rounds=rounds)
        if best is None or len(rounds) < len(best[1]):
            best = (plan, rounds)
        if k + 1 < passes and rounds:
            # The robots still moving in the last tenth of the rounds.
            tail = max(1, len(rounds) // 10)
            last = {e // 10 for e in plan[len(plan) - sum(rounds[-tail:]):]}
            lead = [index[r] for r in sorted(last) if index[r] not in first]
            if not lead:
                break
            first = lead + first
    assert best is not None
    return best
