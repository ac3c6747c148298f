"""The tile agent: one asyncio agent per tile, behaving exactly as the firmware must.

Modules: :mod:`~tilenet.agent.tile_agent` (the agent: lifecycle, ports, receive
path, tick), the request handlers by family (``handlers_enumeration``,
``handlers_requests``, ``handlers_motion``, ``handlers_neighbours``,
``handlers_config``, ``handlers_link_test``), :mod:`~tilenet.agent.staging`
(committed and staged moves), :mod:`~tilenet.agent.ports`
(a port: Link + Decoder + counters + link state), :mod:`~tilenet.agent.dispatch`
(the request table), :mod:`~tilenet.agent.watchdog`, :mod:`~tilenet.agent.neighbours`
(pose exchange and strain check), :mod:`~tilenet.agent.streaming` (state stream
pacing), :mod:`~tilenet.agent.persistence` (calibration/config store),
:mod:`~tilenet.agent.config` and :mod:`~tilenet.agent.faults` (deliberate
misbehaviours for the conformance self-test).
"""

from tilenet.agent.config import AgentConfig
from tilenet.agent.faults import NO_FAULTS, AgentFaults
from tilenet.agent.persistence import JsonFileStore, MemoryStore, StoreError, TileStore
from tilenet.agent.tile_agent import AgentCounters, TileAgent

__all__ = [
    "NO_FAULTS",
    "AgentConfig",
    "AgentCounters",
    "AgentFaults",
    "JsonFileStore",
    "MemoryStore",
    "StoreError",
    "TileAgent",
    "TileStore",
]
