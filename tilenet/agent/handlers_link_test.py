"""Test-only request: LinkDisable (needs the link-disable capability).

Methods of :class:`tilenet.agent.TileAgent` (a mixin over
:class:`~tilenet.agent.tile_agent.AgentCore`), named in the dispatch table
:data:`tilenet.agent.dispatch.RULES`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from firmware_proto import messages as m
from firmware_proto.addresses import Port
from firmware_proto.enums import Capability, NackCode
from firmware_proto.messages import Message
from tilenet.agent.dispatch import Refused
from tilenet.agent.ports import PortState

if TYPE_CHECKING:
    from tilenet.agent.tile_agent import AgentCore as _Base
else:
    _Base = object

__all__ = ["LinkTestHandlers"]


class LinkTestHandlers(_Base):
    """Test-only request handlers of a tile agent."""

    # ------------------------------------------------------------------ test-only

    def on_link_disable(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.LinkDisable)
        if not self.config.capabilities & Capability.LINK_DISABLE:
            raise Refused(NackCode.NOT_CAPABLE, int(Capability.LINK_DISABLE), "no LINK_DISABLE")
        target = self.ports[Port(b.port)]
        target.disabled = b.disabled
        if b.disabled:
            target.tx_queue.clear()
            self.neighbours.forget(self._port_dir[target.port])
        self._refresh_links(now)
        return None
