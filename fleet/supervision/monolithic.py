"""The standard monolithic supervisor (paper appendix), computed by libFAUDES.

Plant ``G = ||_k G_k`` (synchronous product; all events controllable, each robot marked at
delivery). Specification: for every pair of robots, the product of
the two models without the states where both are in one cell other than the waiting area and
delivery; their synchronous product is ``E``. ``faudes.SupCon(G, E)`` returns the supremal
controllable nonblocking sublanguage, the optimal (maximally permissive) nonblocking supervisor.

This blows up exponentially with the number of robots: it is the baseline and the oracle for small
fleets, not a tool for 30 robots. ``faudes`` is imported lazily.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from fleet.errors import FleetError
from fleet.models.automaton import RobotModel
from fleet.supervision.supervisor import Supervisor

__all__ = ["MonolithicResult", "monolithic_supervisor", "robot_generator", "included_in"]


def _faudes() -> Any:
    try:
        import faudes
    except ImportError as exc:  # pragma: no cover - faudes is a declared dependency
        raise FleetError("the monolithic baseline needs libFAUDES: pip install faudes") from exc
    faudes.Verbosity(0)
    return faudes


@dataclass
class MonolithicResult:
    """Outcome of :func:`monolithic_supervisor`."""

    states: int
    transitions: int
    plant_states: int
    spec_states: int
    seconds: float
    generator: Any

    @property
    def empty(self) -> bool:
        """True if no nonblocking collision-free supervisor exists."""
        return self.states == 0


def robot_generator(model: RobotModel, *, initial: int | None = None) -> Any:
    """``G_k`` as a ``faudes.System`` (states ``q<index>``, events by number, all controllable)."""
    fd = _faudes()
    q0 = model.initial if initial is None else initial
    events = [str(e) for e in model.events]
    states = [f"q{s}" for s in range(model.num_states)]
    delta = [(f"q{s}", str(e), f"q{t}") for s, e, t in model.transitions()]
    return fd.System.FromLists(
        Q=states, Sigma=events, Sigmac=events, delta=delta, Q0=[f"q{q0}"], Qm=[f"q{model.marked}"]
    )


def _pair_spec(a: RobotModel, b: RobotModel, qa: int, qb: int) -> Any:
    """Collision-free product of two robots, reachable part, as a ``faudes.System``."""
    fd = _faudes()
    delivery = a.delivery

    def ok(s: int, t: int) -> bool:
        ca, cb = a.cells[s], b.cells[t]
        return ca != cb or ca in (0, delivery)

    start = (qa, qb)
    seen = {start}
    queue = deque([start])
    delta = []
    while queue:
        s, t = queue.popleft()
        nexts = [(e, (s2, t)) for e, s2 in a.succ[s]] + [(e, (s, t2)) for e, t2 in b.succ[t]]
        for e, nxt in nexts:
            if ok(*nxt):
                delta.append((f"p{s}_{t}", str(e), f"p{nxt[0]}_{nxt[1]}"))
                if nxt not in seen:
                    seen.add(nxt)
                    queue.append(nxt)
    events = [str(e) for e in a.events + b.events]
    return fd.System.FromLists(
        Q=[f"p{s}_{t}" for s, t in seen],
        Sigma=events,
        Sigmac=events,
        delta=delta,
        Q0=[f"p{qa}_{qb}"],
        Qm=[f"p{a.marked}_{b.marked}"] if (a.marked, b.marked) in seen else [],
    )


def monolithic_supervisor(
    models: Sequence[RobotModel], initial: Sequence[int] | None = None
) -> MonolithicResult:
    """Synchronous product + supremal controllable nonblocking sublanguage, via libFAUDES."""
    fd = _faudes()
    t0 = time.perf_counter()
    pos = list(initial) if initial is not None else [m.initial for m in models]
    gens = [robot_generator(m, initial=q) for m, q in zip(models, pos, strict=True)]
    plant = gens[0]
    for g in gens[1:]:
        out = fd.System()
        fd.Parallel(plant, g, out)
        plant = out
    specs = []
    for i in range(len(models)):
        for j in range(i + 1, len(models)):
            specs.append(_pair_spec(models[i], models[j], pos[i], pos[j]))
    if specs:
        spec = specs[0]
        for s in specs[1:]:
            out = fd.System()
            fd.Parallel(spec, s, out)
            spec = out
    else:
        spec = plant
    sup = fd.System()
    fd.SupCon(plant, spec, sup)
    return MonolithicResult(
        states=sup.Size(),
        transitions=sup.TransRelSize(),
        plant_states=plant.Size(),
        spec_states=spec.Size(),
        seconds=time.perf_counter() - t0,
        generator=sup,
    )


def _as_generator(sup: Supervisor, *, closed: bool) -> Any:
    fd = _faudes()
    events = [str(e) for m in sup.models for e in m.events]
    states = [f"s{s}" for s in range(sup.num_states)]
    marked = states if closed else [f"s{sup.marked}"]
    return fd.System.FromLists(
        Q=states,
        Sigma=events,
        Sigmac=events,
        delta=[(f"s{s}", str(e), f"s{t}") for s, e, t in sup.edges],
        Q0=["s0"],
        Qm=marked,
    )


def included_in(sup: Supervisor, mono: MonolithicResult) -> bool:
    """True if ``L(sup) ⊆ L(mono)`` and ``Lm(sup) ⊆ Lm(mono)`` (libFAUDES LanguageInclusion)."""
    fd = _faudes()
    if mono.empty:
        return sup.num_states == 0
    ours_m = _as_generator(sup, closed=False)
    ours_c = _as_generator(sup, closed=True)
    theirs_c = fd.System(mono.generator)
    theirs_c.InjectMarkedStates(theirs_c.States())
    return bool(fd.LanguageInclusion(ours_m, mono.generator)) and bool(
        fd.LanguageInclusion(ours_c, theirs_c)
    )
