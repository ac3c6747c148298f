"""A tile's link ports: Link + Decoder + transmit queue + counters + link state.

A tile has five ports: four cardinal UARTs named in its **own** frame
(N = the tile's +y side) and USB. Each connected port owns

* its :class:`firmware_proto.link.Link` and a :class:`firmware_proto.Decoder`
  (one decoder per port: a frame never spans two links, and errors are counted
  per port, by kind);
* a bounded transmit queue drained by a writer task, so a slow or stalled
  outgoing link never blocks the reception of another (the firmware's TX ring
  buffer). A full queue drops the new frame and counts it (``tx_dropped``);
* the link state fail-over routing needs: a port is *up* when it is connected,
  not disabled by the test-only LinkDisable command, not broken, and something
  intact was heard on it within ``link_timeout`` seconds (neighbours exchange
  NeighbourPose periodically, so a silent cable is a cut cable).

No I/O happens here except in :meth:`Port.writer`; the reader lives in the
agent because what a frame means is the agent's business.
"""

from __future__ import annotations

import asyncio
from collections import deque

from firmware_proto.addresses import UNASSIGNED, Port
from firmware_proto.codec import Decoder
from firmware_proto.link import Link, LinkBroken, LinkClosed

__all__ = ["CARDINAL", "PortState"]

#: The four cardinal ports in N, E, S, W order (physical, tile frame).
CARDINAL: tuple[Port, Port, Port, Port] = (Port.N, Port.E, Port.S, Port.W)


class PortState:
    """One port of a tile (see the module docstring). Times are loop seconds."""

    __slots__ = (
        "_wake",
        "broken",
        "decoder",
        "disabled",
        "last_rx",
        "link",
        "miswired",
        "neighbour",
        "neighbour_port",
        "port",
        "rx_frames",
        "tx_dropped",
        "tx_frames",
        "tx_limit",
        "tx_queue",
    )

    def __init__(
        self, port: Port, link: Link | None, *, tx_limit: int = 64, decoder: Decoder | None = None
    ) -> None:
        self.port = port
        self.link = link
        #: Bytes → frames for this port (a fault may give a misbehaving one).
        self.decoder = decoder if decoder is not None else Decoder()
        self.tx_queue: deque[bytes] = deque()
        self.tx_limit = tx_limit
        self._wake: asyncio.Event | None = None
        #: Loop time an intact frame was last received, or None if never.
        self.last_rx: float | None = None
        #: Test-only LinkDisable: behave as if the cable were cut.
        self.disabled = False
        #: The transport failed underneath (peer tile killed, device gone).
        self.broken = False
        #: Address of the neighbour heard on this port (UNASSIGNED if none).
        self.neighbour = UNASSIGNED
        #: The neighbour's physical port at the other end, 255 if unknown.
        self.neighbour_port = 255
        #: An Assign on this port contradicted the first one.
        self.miswired = False
        self.rx_frames = 0
        self.tx_frames = 0
        self.tx_dropped = 0

    def is_up(self, now: float, link_timeout: float) -> bool:
        """Usable for routing at ``now``: connected, enabled, and heard recently."""
        last = self.last_rx
        return (
            last is not None
            and not self.disabled
            and not self.broken
            and self.link is not None
            and now - last <= link_timeout
        )

    def send(self, frame: bytes) -> bool:
        """Queue one encoded frame; False (and counted) if it had to be dropped."""
        if self.link is None or self.disabled or self.broken:
            return False
        if len(self.tx_queue) >= self.tx_limit:
            self.tx_dropped += 1
            return False
        self.tx_queue.append(frame)
        wake = self._wake
        if wake is not None:
            wake.set()
        return True

    async def writer(self) -> None:
        """Drain the transmit queue into the link until the link is closed.

        A broken link drops what is queued (the firmware's TX buffer is lost
        with the cable) and marks the port broken; the agent's reader clears
        the mark when the link works again.
        """
        link = self.link
        if link is None:
            return
        wake = self._wake = asyncio.Event()
        queue = self.tx_queue
        try:
            while True:
                while queue:
                    frame = queue.popleft()
                    try:
                        await link.send(frame)
                    except LinkBroken:
                        self.broken = True
                        self.tx_dropped += len(queue) + 1
                        queue.clear()
                        break
                    self.tx_frames += 1
                wake.clear()
                await wake.wait()
        except LinkClosed:
            return
        finally:
            self._wake = None
