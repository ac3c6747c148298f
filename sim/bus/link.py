"""A :class:`firmware_proto.link.Link` that is one end of a simulated cable."""

from __future__ import annotations

import asyncio

from firmware_proto.constants import MAX_FRAME_WIRE_BYTES
from firmware_proto.link import ChunkBuffer, Link, LinkBroken, LinkClosed
from sim.bus.faults import FaultCounters
from sim.bus.wire import Direction

__all__ = ["EndDead", "SimLink"]


class EndDead(ConnectionError):
    """Cause chained to :class:`LinkBroken` when an end is dead (its tile killed)."""


class SimLink(Link):
    """One end of a cable: sends on ``outbound``, receives what ``inbound`` delivers.

    ``send`` never blocks (no transmit-buffer limit or flow control is modelled): the
    frame is queued on the wire at once and serialised behind earlier frames.
    An end that is *dead* (its node killed, or for a USB cable either node killed)
    raises :class:`LinkBroken` from :class:`EndDead`; after the bus restarts the node
    the same object works again with an empty receive buffer.
    """

    def __init__(
        self,
        url: str,
        node: str,
        outbound: Direction,
        *,
        max_frame: int = MAX_FRAME_WIRE_BYTES,
    ) -> None:
        self.url = url
        self.node = node
        self.max_frame = max_frame
        self._outbound = outbound
        self._chunks = ChunkBuffer(max_frame)
        self._data = asyncio.Event()
        self._closed = False
        self._dead: EndDead | None = None

    # -- driven by the bus ---------------------------------------------------------------
    def _accept(self, data: bytes) -> bool:
        """Take delivered bytes; False (bytes lost) if this end is dead or closed."""
        if self._closed or self._dead is not None:
            return False
        self._chunks.feed(data)
        self._data.set()
        return True

    def _kill(self, reason: str) -> None:
        self._dead = EndDead(reason)
        self._chunks.clear()
        self._data.set()

    def _revive(self) -> None:
        self._dead = None
        self._chunks.clear()

    # -- Link API ------------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return not self._closed and self._dead is None

    @property
    def counters(self) -> FaultCounters:
        """Counters of this end's outbound direction."""
        return self._outbound.counters

    def _check(self) -> None:
        if self._closed:
            raise LinkClosed(self.url, "link was closed")
        if self._dead is not None:
            raise LinkBroken(self.url, str(self._dead)) from self._dead

    async def send(self, frame: bytes) -> None:
        self._check()
        self._outbound.transmit(bytes(frame))

    async def receive(self) -> bytes:
        while True:
            self._check()
            chunk = self._chunks.take()
            if chunk is not None:
                return chunk
            self._data.clear()
            await self._data.wait()

    async def close(self) -> None:
        self._closed = True
        self._chunks.clear()
        self._data.set()
