"""The scheduling service: orders in, commands out, reports back (``fleet serve``).

One module per stage: :mod:`.engine` executes the controller's plans by the robots' reports
(no network in it; its messages in :mod:`.messages`, the moves it holds before a recomputation
in :mod:`.horizon`); :mod:`.journal` and :mod:`.snapshot` keep
its inputs and state in SQLite and restore them; :mod:`.server` is the asyncio loop around it,
:mod:`.app` the HTTP API (FastAPI), :mod:`.metrics` the Prometheus metrics; :mod:`.clients`
and :mod:`.feed` are the robots and the warehouse as clients. Only :mod:`.engine` and
:mod:`.messages` are imported here: the web stack loads with :mod:`.app`.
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
