"""A run of a scenario: its timed changes fed to the fleet controller.

See :mod:`fleet.operations.control` for the reconfiguration semantics and the decisions made there.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable

from fleet.config.scenario import Scenario, TimedEvent
from fleet.operations.control import Controller
from fleet.operations.records import OrderRecord, Recomputation, RunResult
from fleet.physical.dynamics import PointMass

__all__ = ["Recomputation", "OrderRecord", "RunResult", "run_scenario"]


def run_scenario(
    sc: Scenario,
    *,
    policy: str = "rounds",
    mode: str = "default",
    seed: int = 0,
    speed_range: tuple[float, float] | None = None,
    delay_mean: float = 0.0,
    check: bool = True,
    progress: Callable[[str], None] | None = None,
) -> RunResult:
    """Run a scenario end to end: batches, boxes, clears and failures at their times.

    Parameters
    ----------
    policy
        Execution policy, ``"rounds"`` or ``"dependency"``.
    mode
        iSupCon mode for every (re)computation.
    seed
        Seeds speed factors and delays (the plan itself is deterministic).
    speed_range, delay_mean
        Optional per-robot speed factors drawn uniformly from the range, and exponential delays
        with this mean before each commanded move.
    check
        Run the trajectory checker over the whole run (``result.trajectory``).
    """
    w = Controller(sc, policy, mode, seed, PointMass(sc.dynamics.gain, sc.dynamics.stop_distance),
                   rng=random.Random(seed), speed_range=speed_range, delay_mean=delay_mean,
                   say=progress or (lambda msg: None))
    changes: list[tuple[float, int, object]] = []
    for k, b in enumerate(sc.batches):
        changes.append((b.at, k, b))
    for k, e in enumerate(sc.events):
        changes.append((e.at, len(sc.batches) + k, e))
    changes.sort(key=lambda x: (x[0], x[1]))
    for tc, _, change in changes:
        w.advance(tc)
        if isinstance(change, TimedEvent):
            w.apply(change, tc)
        else:
            w.dispatch(list(change.tasks), tc)  # type: ignore[attr-defined]
    w.advance(math.inf)
    return w.result(sc.name, check=check)
