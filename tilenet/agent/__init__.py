"""The tile agent: one asyncio agent per tile, behaving exactly as the firmware must.

The core, in the shape the C firmware copies (``docs/architecture.md``):

* :mod:`~tilenet.agent.state` — :class:`AgentState`, everything a tile knows (plain data);
* :mod:`~tilenet.agent.context` — :class:`AgentContext` (state + services) and the
  handler signature ``handle(ctx, msg, port, now) -> Reply``;
* :mod:`~tilenet.agent.table` — the request table, message class → handler; the
  handlers by family in :mod:`tilenet.agent.handlers`;
* :mod:`~tilenet.agent.receive` — the receive path (route, de-duplicate, execute,
  answer by the message contract);
* :mod:`~tilenet.agent.motion` — the Motion service (IK, saturation, strain check,
  trajectory start/stop);
* :mod:`~tilenet.agent.network` — port I/O (sending, the one forwarding path,
  replies, link state);
* :mod:`~tilenet.agent.setpoint_loop` — the periodic tick; :mod:`~tilenet.agent.ticker`
  its clocks; :mod:`~tilenet.agent.watchdog`; :mod:`~tilenet.agent.reply_cache`
  (command de-duplication); :mod:`~tilenet.agent.reports`; :mod:`~tilenet.agent.ports`;
  :mod:`~tilenet.agent.neighbours` (pose table, strain check);
  :mod:`~tilenet.agent.streaming`; :mod:`~tilenet.agent.staging`;
  :mod:`~tilenet.agent.persistence`; :mod:`~tilenet.agent.config`.

Around it: :mod:`~tilenet.agent.tile_agent` (:class:`TileAgent`: lifecycle and the
port reader/writer tasks) and :mod:`~tilenet.agent.faults` (deliberate misbehaviours
for the conformance self-test, as wrappers around the core's parts).
"""

from tilenet.agent.config import AgentConfig
from tilenet.agent.context import AgentContext
from tilenet.agent.faults import NO_FAULTS, AgentFaults
from tilenet.agent.persistence import JsonFileStore, MemoryStore, StoreError, TileStore
from tilenet.agent.state import AgentCounters, AgentState
from tilenet.agent.tile_agent import TileAgent

__all__ = [
    "NO_FAULTS",
    "AgentConfig",
    "AgentContext",
    "AgentCounters",
    "AgentFaults",
    "AgentState",
    "JsonFileStore",
    "MemoryStore",
    "StoreError",
    "TileAgent",
    "TileStore",
]
