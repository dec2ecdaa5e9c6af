"""A plan executed by reports: which robot may be commanded its next move now.

The plan's events in order, each with its robot, source and target cells and its *lead*: the
last earlier event that leaves its target cell (:func:`~fleet.physical.dependency.cell_leads`).
A robot's next event may be commanded once its previous command has reported and its lead has
reported; an event with no lead waits instead for a move still in flight from an earlier plan
that leaves its target cell (the engine's *vacate* cells). The events commanded are marked, and
the rest of the plan is the plan from the cells they reach (:meth:`ReportedPlan.rest`).

A plan is replaced at every change, long before most of its events are commanded, so it is
walked once as arrays (each robot's events through its automaton; a robot whose automaton,
state and events a change kept is read off the plan before) and a
:class:`~fleet.physical.moves.Move` is made only for an event when it is commanded, after a
check that it is its automaton's move from the state the robot's commanded moves reach.
"""

from __future__ import annotations

from collections.abc import Container, Mapping
from dataclasses import dataclass, field

import numpy as np

from fleet.models.automaton import RobotModel
from fleet.physical.dependency import cell_leads
from fleet.physical.moves import Move
from fleet.physical.plan_run import rest_of
from fleet.supervision.supervisor import Supervisor
from fleet.types import Cell, Event, RobotId

__all__ = ["ReportedPlan"]

_ORIGIN = (0.0, 0.0)


@dataclass
class ReportedPlan:
    """A plan under execution by reports, with its dependencies (see the module)."""

    sup: Supervisor
    index: dict[RobotId, int]
    """Robot -> its automaton's index in the plan."""
    events: np.ndarray
    """The plan's events (int64)."""
    table: np.ndarray
    """Rows: the local state each event reaches in its robot's automaton (:attr:`after`), its
    source and its target cells (int64, 3 x events)."""
    src: list[Cell]
    dst: list[Cell]
    lead: list[int]
    of_robot: dict[RobotId, list[int]]
    """Robot -> its events' plan positions, in order (robots in the order of the plan's
    automata)."""
    next: dict[RobotId, int] = field(default_factory=dict)
    """Robot -> index into ``of_robot[r]`` of its next event to command."""
    reported: set[int] = field(default_factory=set)
    """Plan positions whose moves have reported."""
    done: bytearray = field(default_factory=bytearray)
    """1 at each plan position commanded."""
    state: list[int] = field(default_factory=list)
    """Each robot's local state (in the order of the plan's automata) once its commanded moves
    report."""
    check: set[RobotId] = field(default_factory=set)
    """Robots whose next event :meth:`ready` looks at next (all at first; then those a report
    may have released: :meth:`wake`, :meth:`report`, :meth:`vacated`)."""
    on_lead: dict[int, list[RobotId]] = field(default_factory=dict)
    """Plan position -> the robots whose next event waits for its report."""
    on_cell: dict[Cell, list[RobotId]] = field(default_factory=dict)
    """Cell -> the robots whose next event waits for a move from an earlier plan to leave it."""

    @classmethod
    def of(cls, sup: Supervisor, delivery: Cell, previous: ReportedPlan | None = None
           ) -> ReportedPlan:
        """The plan of ``sup`` (its events walked through the robots' automata). ``previous``:
        the plan whose rest ``sup`` replans; a robot with the same automaton, local state and
        events left as there is not walked again (most robots keep their moves at a change)."""
        n = len(sup.plan)
        events = np.asarray(sup.plan, dtype=np.int64).reshape(n)
        robot = events // 10
        by_robot = np.argsort(robot, kind="stable")
        ordered = robot[by_robot]
        cuts = [0, *(np.flatnonzero(ordered[1:] != ordered[:-1]) + 1).tolist(), n]
        every = list(zip(ordered[cuts[:-1]].tolist() if n else [], cuts[:-1], cuts[1:],
                         strict=True))
        walked = events[by_robot]
        # (each column in robot order: states reached, source and target cells)
        cols = np.empty((3, n), dtype=np.int64)
        index = {m.robot: i for i, m in enumerate(sup.models)}
        groups = every if previous is None else previous._reuse(sup, index, every, walked, cols)
        for r, a, b in groups:
            i = index[r]
            m = sup.models[i]
            here = sup.initial[i]
            evs, succ = m.next_events, m.next_states
            states = [here]
            for e in walked[a:b].tolist():
                for ev, t in zip(evs[here], succ[here], strict=True):
                    if ev == e:
                        here = t
                        break
                else:  # pragma: no cover - a defect: every plan run was verified
                    raise RuntimeError(f"plan event {e} is not defined in robot {r}'s state "
                                       f"{here}")
                states.append(here)
            cells = list(map(m.cells.__getitem__, states))
            cols[0, a:b], cols[1, a:b], cols[2, a:b] = states[1:], cells[:-1], cells[1:]
        table = np.empty((3, n), dtype=np.int64)
        table[:, by_robot] = cols
        _, src, dst = table
        positions = by_robot.tolist()
        spans = {r: (a, b) for r, a, b in every}
        of_robot = {m.robot: positions[slice(*spans[m.robot])] for m in sup.models
                    if m.robot in spans}
        lead = cell_leads(src, dst, delivery).tolist()
        return cls(sup, index, events, table, src.tolist(), dst.tolist(), lead, of_robot,
                   dict.fromkeys(of_robot, 0), set(), bytearray(n), list(sup.initial),
                   set(of_robot))

    def _reuse(self, sup: Supervisor, index: Mapping[RobotId, int],
               groups: list[tuple[RobotId, int, int]], walked: np.ndarray, cols: np.ndarray
               ) -> list[tuple[RobotId, int, int]]:
        """Fill ``cols`` (states reached, source and target cells of ``walked``, the new plan's
        events in robot order) for the robots of ``groups`` whose events left here are theirs
        in the new plan from the same automaton and state; return the other groups."""
        walk, kept, frm = [], [], []
        for g in groups:
            r, a, b = g
            i, j = index[r], self.index.get(r)
            ps = self.of_robot.get(r)
            if (j is None or ps is None or self.sup.models[j] is not sup.models[i]
                    or self.state[j] != sup.initial[i] or len(ps) - self.next[r] != b - a):
                walk.append(g)
                continue
            kept.append(g)
            frm += ps[self.next[r]:]
        if not kept:
            return walk
        at = np.concatenate([np.arange(a, b) for _, a, b in kept])
        came = np.asarray(frm, dtype=np.int64)
        same = self.events[came] == walked[at]
        if not same.all():  # (another order of moves for some robot: walked again)
            lengths = [b - a for _, a, b in kept]
            ok = np.logical_and.reduceat(same, np.cumsum([0, *lengths[:-1]]))
            walk += [g for g, good in zip(kept, ok.tolist(), strict=True) if not good]
            keep = np.repeat(ok, lengths)
            at, came = at[keep], came[keep]
        cols[:, at] = self.table[:, came]
        return walk

    @property
    def after(self) -> np.ndarray:
        """The local state each event reaches in its robot's automaton (a row of
        :attr:`table`)."""
        return self.table[0]

    def ready(self, moving: Container[RobotId], vacate: Mapping[Cell, RobotId]
              ) -> list[tuple[RobotId, int]]:
        """Each robot not ``moving`` whose next event the reports allow, with its position
        (``vacate``: cells that moves in flight from earlier plans are leaving), in the order
        of the plan's automata. Only the robots in :attr:`check` are looked at: a robot found
        waiting is noted under the report or the cell it waits for, a moving one waits for its
        own report (:meth:`wake`), so a cycle costs the robots its reports released, not the
        fleet. The robots returned are to be commanded (the caller commands them all)."""
        out = []
        index = self.index
        for r in sorted(self.check, key=index.__getitem__):
            ps = self.of_robot[r]
            k = self.next[r]
            if k == len(ps) or r in moving:
                continue
            p = ps[k]
            q = self.lead[p]
            if q >= 0 and q not in self.reported:
                self.on_lead.setdefault(q, []).append(r)
            elif q < 0 and self.dst[p] in vacate:
                self.on_cell.setdefault(self.dst[p], []).append(r)
            else:
                out.append((r, p))
        self.check.clear()
        return out

    def wake(self, r: RobotId) -> None:
        """Robot ``r`` reported (a move of this plan or an earlier one): look at it again (if
        the plan has moves for it)."""
        if r in self.of_robot:
            self.check.add(r)

    def report(self, p: int) -> None:
        """The move at plan position ``p`` reported: the robots waiting for it are looked at
        again."""
        self.reported.add(p)
        self.check.update(self.on_lead.pop(p, ()))

    def vacated(self, cell: Cell) -> None:
        """A move from an earlier plan left ``cell``: the robots waiting for it are looked at
        again."""
        self.check.update(self.on_cell.pop(cell, ()))

    def commit(self, p: int) -> Move:
        """Command the move at plan position ``p`` (untimed: the robot's report times it); its
        robot's earlier moves must be commanded already, which keeps the moves commanded closed
        under the plan's dependencies."""
        if self.done[p]:
            raise ValueError(f"the move at plan position {p} is commanded already")
        e = int(self.events[p])
        after = int(self.after[p])
        i = self.index[e // 10]
        m, here = self.sup.models[i], self.state[i]
        # (each command checked against the automaton, from the state the robot's commanded
        # moves reach: what the robots are told is a move of the verified plan)
        if ((e, after) not in zip(m.next_events[here], m.next_states[here], strict=True)
                or m.cells[here] != self.src[p]
                or m.cells[after] != self.dst[p]):  # pragma: no cover - a defect
            raise RuntimeError(f"plan position {p}: event {e} from state {here} is not the "
                               f"automaton's move to state {after}")
        self.done[p] = 1
        self.state[i] = after
        return Move(p, e // 10, e, self.src[p], self.dst[p], 0.0, 0.0, 0.0, _ORIGIN, _ORIGIN,
                    1.0, after=after)

    def rest(self) -> tuple[Supervisor, dict[RobotId, list[tuple[int, Event, int]]],
                            dict[RobotId, list[Move]]]:
        """The events not commanded yet, as a plan from the cells the commanded moves reach;
        each robot's events in it as ``(round, event, local state reached)``; no scheduled
        moves (the reports time the moves)."""
        rest, timed, _ = rest_of(self.sup, self.state, self.done, self.events, self.after)
        return rest, timed, {}

    def model_of(self, r: RobotId) -> RobotModel:
        return self.sup.models[self.index[r]]
