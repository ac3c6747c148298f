"""Enumeration requests: Enumerate, Assign and GetNeighbours, and the identity they give a tile.

Methods of :class:`tilenet.agent.TileAgent` (a mixin over
:class:`~tilenet.agent.tile_agent.AgentCore`), named in the dispatch table
:data:`tilenet.agent.dispatch.RULES`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from firmware_proto import messages as m
from firmware_proto.addresses import (
    HOST,
    LOCAL,
    MAX_COORD,
    Port,
    direction_of_port,
    is_tile_address,
    neighbour_coord,
    tile_address,
    tile_coord,
    yaw_from_link,
)
from firmware_proto.enums import NackCode
from firmware_proto.messages import Message
from tilenet.agent.dispatch import Refused
from tilenet.agent.ports import CARDINAL, PortState

if TYPE_CHECKING:
    from tilenet.agent.tile_agent import AgentCore as _Base
else:
    _Base = object

__all__ = ["EnumerationHandlers"]


class EnumerationHandlers(_Base):
    """Enumeration requests handlers of a tile agent."""

    # ------------------------------------------------------------------ enumeration

    def _take_identity(
        self, address: int, yaw: int, root: int, rows: int, cols: int, now: float
    ) -> None:
        self.address = address
        self._set_yaw(yaw)
        self.root = root
        self.grid_rows = rows
        self.grid_cols = cols
        self.neighbours.entries.clear()  # filed under directions that depended on the yaw
        self._neighbour_links.clear()
        self._links_up = frozenset()
        self._refresh_links(now)
        self._rebuild_ctx()
        self._send_link_state(now)

    def _send_assigns(self, exclude: Port | None, depth: int) -> None:
        assert self.root is not None
        for p in CARDINAL:
            if p is exclude or self.ports[p].link is None:
                continue
            body = m.Assign(
                direction=direction_of_port(p, self.yaw_turns),
                sender_port=int(p),
                root=self.root,
                rows=self.grid_rows,
                cols=self.grid_cols,
                depth=min(depth, 255),
            )
            self._send_on(
                p, Message(body, seq=self._next_seq(), src=self.address, dst=LOCAL, hop_limit=1)
            )

    def _report_neighbours(self, now: float) -> None:
        msg = Message(self.neighbour_report(now), seq=self._next_seq(), src=self.address, dst=HOST)
        if self.host_attached:
            self._send_on(Port.USB, msg)
        else:
            self._originate(msg, now)

    def on_enumerate(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.Enumerate)
        if (b.rows and b.row >= b.rows) or (b.cols and b.col >= b.cols):
            raise Refused(
                NackCode.BAD_VALUE, 0, f"root ({b.row}, {b.col}) outside {b.rows}×{b.cols}"
            )
        address = tile_address(b.row, b.col)
        self.host_attached = ps.port is Port.USB
        for p in CARDINAL:
            self.ports[p].miswired = False
        self._take_identity(address, b.yaw, address, b.rows, b.cols, now)
        self._send_assigns(None, 1)
        self._report_neighbours(now)
        return None

    def on_assign(self, msg: Message, ps: PortState, now: float) -> None:
        b = msg.body
        assert isinstance(b, m.Assign)
        if ps.port is Port.USB or b.direction is Port.USB or not is_tile_address(msg.src):
            raise Refused(
                NackCode.BAD_VALUE, 0, "Assign must come from a tile over a cardinal link"
            )
        row, col = neighbour_coord(*tile_coord(msg.src), b.direction)
        yaw = yaw_from_link(b.direction, ps.port)
        ps.neighbour = msg.src
        ps.neighbour_port = b.sender_port
        if not (0 <= row <= MAX_COORD and 0 <= col <= MAX_COORD):
            ps.miswired = True
            raise Refused(NackCode.BAD_VALUE, 0, f"assigned coordinate ({row}, {col}) off the grid")
        address = tile_address(row, col)
        if not self.enumerated or b.root != self.root:
            # First assignment, or a re-enumeration from another root (§7.4): take it.
            for p in CARDINAL:
                self.ports[p].miswired = False
            self.host_attached = False
            self._take_identity(address, yaw, b.root, b.rows, b.cols, now)
            self._send_assigns(ps.port, b.depth + 1)
            self._report_neighbours(now)
        elif (address, yaw) != (self.address, self.yaw_turns):
            ps.miswired = True
        return None

    def on_get_neighbours(self, msg: Message, ps: PortState, now: float) -> m.Body:
        return self.neighbour_report(now)
