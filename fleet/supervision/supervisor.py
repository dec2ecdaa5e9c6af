"""The supervisor SUP = (Q, Sigma, delta, q0, q_inf) computed by iSupCon.

States are numbered; state 0 is the initial joint state and :attr:`Supervisor.marked` the
all-delivered state. Joint states are not stored for every state (a 1,000-robot plan has 10^5
states of 10^3 robots each): they are replayed from the initial joint state along a spanning tree
of the transition graph, and cached for small supervisors.

The *plan* is the one string from the initial to the marked state that the executor follows; its
*rounds* partition it into runs of events of distinct robots that are executed together on the
physical level (DESIGN.md, "Specification and supervisor").
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fleet.models.automaton import TO_GOAL, TO_ITEM, RobotModel
from fleet.types import Event, RobotId

__all__ = ["PathEdges", "Supervisor", "SearchStats"]


class PathEdges(Sequence[tuple[int, Event, int]]):
    """The transitions of a one-path supervisor, ``(k, plan[k], k + 1)``, as a view of its
    plan: a 1,000-robot plan has 10^5 of them, and the default mode makes one on every change.

    >>> list(PathEdges([13, 25]))
    [(0, 13, 1), (1, 25, 2)]
    """

    __slots__ = ("plan",)

    def __init__(self, plan: list[Event]) -> None:
        self.plan = plan

    def __len__(self) -> int:
        return len(self.plan)

    def __getitem__(self, k: Any) -> Any:
        if isinstance(k, slice):
            return [self[j] for j in range(*k.indices(len(self.plan)))]
        e = self.plan[k]
        k = k if k >= 0 else k + len(self.plan)
        return (k, e, k + 1)

    def __iter__(self) -> Iterator[tuple[int, Event, int]]:
        return ((k, e, k + 1) for k, e in enumerate(self.plan))

    def __eq__(self, other: object) -> bool:
        return list(self) == list(other) if isinstance(other, Sequence) else NotImplemented

    __hash__ = None  # type: ignore[assignment]


@dataclass
class SearchStats:
    """What a search did: for reports and benchmarks."""

    mode: str = "default"
    method: str = "clearance"
    """Default mode: the search that produced the plan (``spacetime`` or ``clearance``)."""
    expanded: int = 0
    """Joint states expanded (events tried from them)."""
    seconds: float = 0.0
    backtracks: int = 0
    dead_states: int = 0
    certified_from: int = -1
    """Plan index from which the sequential-clearance certificate held (-1: never needed)."""
    core: tuple[RobotId, ...] = ()
    """Robots of the uncertified core that needed the exhaustive search."""
    retimed_from: int = 0
    """Rounds of the plan before CP-SAT re-timed it (0: not re-timed; ``isupcon(retime=...)``)."""


@dataclass(eq=False)
class Supervisor:
    """A nonblocking, collision-free supervisor over the robots' models.

    Parameters
    ----------
    models
        Robot models in a fixed order; joint states are tuples of local states in this order.
    initial
        The initial joint state (local state index of each robot).
    edges
        Transitions ``(source, event, target)`` between state numbers ``0..num_states-1``.
    num_states, marked
        Number of states and the all-delivered state.
    plan
        The events of the path the executor follows, from state 0 to ``marked``.
    rounds
        Lengths of the rounds; ``sum(rounds) == len(plan)``.
    """

    models: tuple[RobotModel, ...]
    initial: tuple[int, ...]
    edges: Sequence[tuple[int, Event, int]]
    num_states: int
    marked: int
    plan: list[Event]
    rounds: list[int]
    stats: SearchStats = field(default_factory=SearchStats)
    _adj: list[list[tuple[Event, int]]] | None = field(default=None, repr=False)
    _tree: list[tuple[int, Event]] | None = field(default=None, repr=False)

    @classmethod
    def from_plan(
        cls,
        models: Sequence[RobotModel],
        initial: Sequence[int],
        plan: Sequence[Event],
        rounds: Sequence[int],
        stats: SearchStats | None = None,
    ) -> Supervisor:
        """A supervisor whose language is the prefixes of one plan (a path of states)."""
        path = list(plan)
        return cls(
            tuple(models),
            tuple(initial),
            PathEdges(path),
            len(path) + 1,
            len(path),
            path,
            list(rounds),
            stats or SearchStats(),
        )

    # -- structure --------------------------------------------------------------------------
    @property
    def robots(self) -> tuple[RobotId, ...]:
        return tuple(m.robot for m in self.models)

    @property
    def num_transitions(self) -> int:
        return len(self.edges)

    @property
    def makespan_rounds(self) -> int:
        """Number of rounds of the plan: the discrete measure of time efficiency."""
        return len(self.rounds)

    def adjacency(self) -> list[list[tuple[Event, int]]]:
        if self._adj is None:
            adj: list[list[tuple[Event, int]]] = [[] for _ in range(self.num_states)]
            for s, e, t in self.edges:
                adj[s].append((e, t))
            self._adj = adj
        return self._adj

    def enabled(self, state: int) -> list[Event]:
        """Events the supervisor enables at ``state`` (``Sigma(q)`` of paper 3.2)."""
        return sorted(e for e, _ in self.adjacency()[state])

    def step(self, state: int, event: Event) -> int:
        """The state reached from ``state`` by ``event``; ``KeyError`` if it is disabled."""
        for e, t in self.adjacency()[state]:
            if e == event:
                return t
        raise KeyError(f"event {event} is not enabled at supervisor state {state}")

    def round_events(self) -> list[list[Event]]:
        """The plan cut into its rounds."""
        out, i = [], 0
        for n in self.rounds:
            out.append(self.plan[i : i + n])
            i += n
        return out

    # -- joint states -----------------------------------------------------------------------
    def _spanning_tree(self) -> list[tuple[int, Event]]:
        if self._tree is None:
            tree: list[tuple[int, Event]] = [(-1, 0)] * self.num_states
            seen = [False] * self.num_states
            seen[0] = True
            adj = self.adjacency()
            queue = deque([0])
            while queue:
                s = queue.popleft()
                for e, t in adj[s]:
                    if not seen[t]:
                        seen[t] = True
                        tree[t] = (s, e)
                        queue.append(t)
            self._tree = tree
        return self._tree

    def joint_state(self, state: int) -> tuple[int, ...]:
        """Local state of every robot at supervisor ``state`` (replayed from the initial state)."""
        tree = self._spanning_tree()
        events: list[Event] = []
        s = state
        while s != 0:
            parent, e = tree[s]
            if parent < 0:
                raise KeyError(f"supervisor state {state} is not reachable")
            events.append(e)
            s = parent
        pos = list(self.initial)
        index = {m.robot: i for i, m in enumerate(self.models)}
        for e in reversed(events):
            i = index[e // 10]
            pos[i] = self.models[i].after(pos[i], e)
        return tuple(pos)

    def joint_cells(self, state: int) -> tuple[int, ...]:
        """Cell of every robot at supervisor ``state``."""
        js = self.joint_state(state)
        return tuple(m.cells[q] for m, q in zip(self.models, js, strict=True))

    def plan_cells(self) -> list[tuple[int, ...]]:
        """Cells of all robots after each round (first entry: the initial cells)."""
        index = {m.robot: i for i, m in enumerate(self.models)}
        pos = list(self.initial)
        cells = [m.cells[q] for m, q in zip(self.models, pos, strict=True)]
        out = [tuple(cells)]
        for rnd in self.round_events():
            for e in rnd:
                i = index[e // 10]
                pos[i] = self.models[i].after(pos[i], e)
                cells[i] = self.models[i].cells[pos[i]]
            out.append(tuple(cells))
        return out

    # -- export -----------------------------------------------------------------------------
    def state_name(self, state: int) -> str:
        js = self.joint_state(state)
        return "_".join(m.label(q) for m, q in zip(self.models, js, strict=True))

    def state_names(self) -> list[str]:
        """:meth:`state_name` of every state, in one pass over the breadth-first spanning tree
        (each state's joint state is its parent's with one robot moved), with every robot's
        state labels computed once: linear in the size of the output."""
        tree = self._spanning_tree()
        labels = [_labels(m) for m in self.models]
        index = {m.robot: i for i, m in enumerate(self.models)}
        children: list[list[int]] = [[] for _ in range(self.num_states)]
        for t in range(1, self.num_states):
            parent = tree[t][0]
            if parent < 0:
                raise KeyError(f"supervisor state {t} is not reachable")
            children[parent].append(t)
        joint: list[list[int] | None] = [None] * self.num_states
        joint[0] = list(self.initial)
        names = [""] * self.num_states
        order = [0]
        for s in order:  # breadth-first: a parent before its children
            js = joint[s]
            assert js is not None
            names[s] = "_".join(lab[q] for lab, q in zip(labels, js, strict=True))
            for t in children[s]:
                e = tree[t][1]
                i = index[e // 10]
                nxt = list(js)
                nxt[i] = self.models[i].after(js[i], e)
                joint[t] = nxt
                order.append(t)
            joint[s] = None  # only the frontier's joint states are kept
        return names

    def to_gen(self, name: str = "SUP") -> str:
        """The supervisor in libFAUDES ``.gen`` format (all events controllable)."""
        alphabet = sorted(e for m in self.models for e in m.events)
        lines = [f'<Generator name="{name}" ftype="System">', "<Alphabet>"]
        lines += [f'"{e}" +C+' for e in alphabet]
        lines += ["</Alphabet>", "<States>"]
        names = self.state_names()
        lines += [f'"{n}"' for n in names]
        lines += ["</States>", "<TransRel>"]
        lines += [f'"{names[s]}" "{e}" "{names[t]}"' for s, e, t in self.edges]
        lines += ["</TransRel>", "<InitStates>", f'"{names[0]}"', "</InitStates>"]
        lines += ["<MarkedStates>", f'"{names[self.marked]}"', "</MarkedStates>", "</Generator>"]
        return "\n".join(lines) + "\n"

    def to_dot(self, name: str = "SUP") -> str:
        """The supervisor as a Graphviz digraph; states are labelled with the robots' cells."""
        lines = [f'digraph "{name}" {{', "  rankdir=LR;", '  node [shape=circle, fontsize=9];']
        lines.append('  init [shape=point];')
        names = self.state_names()
        for s in range(self.num_states):
            shape = ', shape=doublecircle' if s == self.marked else ""
            lines.append(f'  s{s} [label="{names[s]}"{shape}];')
        lines.append("  init -> s0;")
        lines += [f'  s{s} -> s{t} [label="{e}"];' for s, e, t in self.edges]
        lines.append("}")
        return "\n".join(lines) + "\n"

    def export(self, path: str | Path) -> None:
        """Write ``.gen`` or ``.dot`` according to the file's suffix."""
        p = Path(path)
        if p.suffix == ".gen":
            text = self.to_gen(p.stem)
        elif p.suffix in (".dot", ".gv"):
            text = self.to_dot(p.stem)
        else:
            from fleet.errors import ScenarioError

            raise ScenarioError(f"--export {p}: unknown format {p.suffix!r} (use .gen or .dot)")
        tmp = p.with_name(p.name + ".part")
        tmp.write_text(text)
        tmp.replace(p)


def _labels(m: RobotModel) -> list[str]:
    """:meth:`RobotModel.label` of every state of ``m``, computed together."""
    to_item = {c for c, p in zip(m.cells, m.phases, strict=True) if p == TO_ITEM}
    return [f"{c}'" if p == TO_GOAL and c in to_item else str(c)
            for c, p in zip(m.cells, m.phases, strict=True)]
