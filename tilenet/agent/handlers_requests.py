"""Simple requests: Ping, GetInfo, GetState, StreamState and Heartbeat.

Methods of :class:`tilenet.agent.TileAgent` (a mixin over
:class:`~tilenet.agent.tile_agent.AgentCore`), named in the dispatch table
:data:`tilenet.agent.dispatch.RULES`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from firmware_proto import messages as m
from firmware_proto.header import PROTOCOL_VERSION
from firmware_proto.messages import SCHEMA_FINGERPRINT, Message
from tilenet.agent.ports import PortState

if TYPE_CHECKING:
    from tilenet.agent.tile_agent import AgentCore as _Base
else:
    _Base = object

__all__ = ["RequestHandlers"]


class RequestHandlers(_Base):
    """Simple requests handlers of a tile agent."""

    # ------------------------------------------------------------------ simple requests

    def on_ping(self, msg: Message, ps: PortState, now: float) -> m.Body:
        b = msg.body
        assert isinstance(b, m.Ping)
        return m.Pong(b.nonce, msg.hops)

    def on_get_info(self, msg: Message, ps: PortState, now: float) -> m.Body:
        return m.Info(
            firmware=self.config.firmware,
            protocol_version=PROTOCOL_VERSION,
            schema_fingerprint=SCHEMA_FINGERPRINT,
            unique_id=self.unique_id,
            capabilities=self.config.capabilities,
        )

    def on_get_state(self, msg: Message, ps: PortState, now: float) -> m.Body:
        return self.state_report(now)

    def on_stream_state(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.StreamState)
        self._start_stream(b.rate, msg.src, now)
        return None

    def on_heartbeat(self, msg: Message, ps: PortState, now: float) -> None:
        if self.watchdog.feed(now):
            self._safe_hold = False  # faulty never-latch variant: the trip clears itself
        return None
