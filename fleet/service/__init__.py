"""The scheduling service: orders in, commands out, reports back (``fleet serve``).

:mod:`.engine` executes the controller's plans by the robots' reports (no network in it).
"""

from fleet.service.engine import LiveFleet
from fleet.service.messages import (
    Command,
    Cycle,
    EventRequest,
    OrderRequest,
    QueueState,
    Report,
)

__all__ = ["Command", "Cycle", "EventRequest", "LiveFleet", "OrderRequest", "QueueState",
           "Report"]
