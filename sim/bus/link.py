"""A :class:`firmware_proto.link.Link` that is one end of a simulated cable."""

from __future__ import annotations

from firmware_proto.constants import MAX_FRAME_WIRE_BYTES
from firmware_proto.link import TransportLink
from sim.bus.faults import FaultCounters
from sim.bus.wire import Direction

__all__ = ["EndDead", "SimLink"]


class EndDead(ConnectionError):
    """Cause chained to :class:`LinkBroken` when an end is dead (its tile killed)."""


class SimLink(TransportLink):
    """One end of a cable: sends on ``outbound``, receives what the peer's direction delivers.

    ``send`` never blocks (no transmit-buffer limit or flow control is modelled): the
    frame is queued on the wire at once and serialised behind earlier frames.
    An end that is *dead* (its node killed, or for a USB cable either node killed)
    raises :class:`LinkBroken` from :class:`EndDead`; after the bus restarts the node
    the same object works again with an empty receive buffer. Bytes delivered to a
    closed or dead end are lost (the bus counts them).
    """

    def __init__(
        self,
        url: str,
        outbound: Direction,
        *,
        max_frame: int = MAX_FRAME_WIRE_BYTES,
    ) -> None:
        super().__init__(url, max_frame=max_frame)
        self._outbound = outbound

    @property
    def counters(self) -> FaultCounters:
        """Counters of this end's outbound direction."""
        return self._outbound.counters

    # -- the template's backend surface ----------------------------------------------------
    def _write(self, frame: bytes) -> None:
        self._outbound.transmit(bytes(frame))

    async def _release(self) -> None:
        """Nothing to release: later deliveries to a closed end are lost and counted."""

    # -- driven by the bus -------------------------------------------------------------------
    def _kill(self, reason: str) -> None:
        """This end's node lost power: broken, and what it had buffered is gone."""
        self._lost(EndDead(reason), discard=True)

    def _unplug(self, reason: str) -> None:
        """The device at the far end of this USB cable vanished: broken, buffer kept."""
        self._lost(EndDead(reason))

    def _revive(self) -> None:
        self._restored()
