"""Link-local neighbour state: NeighbourPose and LinkState (periodic, not de-duplicated).

Methods of :class:`tilenet.agent.TileAgent` (a mixin over
:class:`~tilenet.agent.tile_agent.AgentCore`), named in the dispatch table
:data:`tilenet.agent.dispatch.RULES`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from firmware_proto import messages as m
from firmware_proto.addresses import (
    LOCAL,
    UNASSIGNED,
    Port,
    direction_of_port,
    is_tile_address,
)
from firmware_proto.messages import Message
from tilenet.agent.ports import CARDINAL, PortState

if TYPE_CHECKING:
    from tilenet.agent.tile_agent import AgentCore as _Base
else:
    _Base = object

__all__ = ["NeighbourHandlers"]


class NeighbourHandlers(_Base):
    """Link-local neighbour state handlers of a tile agent."""

    # ------------------------------------------------------------------ neighbours

    def on_neighbour_pose(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.NeighbourPose)
        if ps.port is Port.USB:
            return None
        ps.neighbour = msg.src
        direction = self._port_dir[ps.port]
        self.neighbours.update(
            direction,
            msg.src,
            (b.delta, b.phi, b.r),
            (b.target_delta, b.target_phi, b.target_r),
            now,
        )
        if msg.src == UNASSIGNED and self.enumerated and self.root is not None:
            # A restarted or late neighbour: enumerate it from here.
            self._send_assign_on(ps.port)
        return None

    def on_link_state(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.LinkState)
        if ps.port is Port.USB or not is_tile_address(msg.src) or not self.enumerated:
            return None  # an unassigned sender's "array directions" mean nothing yet
        direction = self._port_dir[ps.port]
        links = frozenset(d for d, up in zip(CARDINAL, b.up, strict=True) if up)
        if self._neighbour_links.get(direction) != links:
            self._neighbour_links[direction] = links
            self._rebuild_ctx()
        return None

    def _send_assign_on(self, port: Port) -> None:
        assert self.root is not None
        body = m.Assign(
            direction=direction_of_port(port, self.yaw_turns),
            sender_port=int(port),
            root=self.root,
            rows=self.grid_rows,
            cols=self.grid_cols,
        )
        self._send_on(
            port, Message(body, seq=self._next_seq(), src=self.address, dst=LOCAL, hop_limit=1)
        )
