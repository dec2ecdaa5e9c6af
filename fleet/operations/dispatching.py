"""The world's dispatcher policies: which queued order an idle robot serves next.

A policy is ``policy(queue, world) -> index`` of the order to serve in ``queue`` (entries
``(order number, item, arrival)`` in arrival order); ``world`` is the running world, whose
scenario (``world.sc``) a policy may read. :data:`DISPATCH_POLICIES` names them for the
scenarios' ``world.dispatch``; add an entry to plug in another.
"""

from __future__ import annotations

from typing import Any

from fleet.types import Cell

__all__ = ["DISPATCH_POLICIES"]


def _fifo(queue: list[tuple[int, Cell | None, float]], world: Any) -> int:
    """First in, first out."""
    return 0


def _shortest(queue: list[tuple[int, Cell | None, float]], world: Any) -> int:
    """The queued order with the shortest trip (item nearest the start row), ties first in."""
    cols = world.sc.layout.cols

    def row(k: int) -> int:
        item = queue[k][1]
        return (item - 1) // cols if item is not None else 0

    return min(range(len(queue)), key=lambda k: (row(k), k))


DISPATCH_POLICIES = {"fifo": _fifo, "shortest": _shortest}
"""Dispatcher policies: ``policy(queue, world) -> index of the order to serve next``. Add an
entry to plug in another policy."""
