"""The simulated bus: many cables between named nodes, in (virtual) event-loop time.

What it models
--------------
* **Byte-accurate UART timing.** Each byte takes 10 bit times (8N1) at the cable's
  baud on its direction of the cable; bytes and frames queue behind each other
  (serialisation), each direction independently (full duplex). A per-cable latency
  (propagation plus receive-interrupt service) is added to every byte's arrival.
  Default 1 Mbaud and 1 µs.
* **USB CDC between the host and a tile** as a pure latency, no rate limit: Teensy 4
  is USB 2.0 High Speed (480 Mbit/s, 125 µs microframes), so the bulk endpoints carry
  our small frames far faster than any UART; what a host sees is scheduling latency.
  Default 125 µs per direction (one microframe; use 1 ms for a Full Speed device).
* **Seeded, i.i.d. faults** per byte (drop, bit-flip corruption, spurious inserted
  byte, sender gap) and per frame (drop, start delay) — :class:`FaultModel` — from one
  ``random.Random`` per cable direction seeded by the bus seed and the cable name, with
  :class:`FaultCounters` of everything injected.
* **Cut and restore** a cable: both directions stop; bytes that had not arrived by the
  cut are lost, bytes sent while cut are lost (even if their wire time outlasts the
  restore); neither end sees an error (a UART cannot tell).
* **Kill and restart a node** (a tile losing power, rebooting): its ends raise
  :class:`LinkBroken` and forget what they had buffered; bytes in flight to or from it
  are cut off; bytes sent to it are lost; UART peers see nothing. A USB cable's host
  end also raises LinkBroken while the tile is dead (the device vanished), after
  returning the complete frames it had already received. On restart the same Link
  objects work again, empty.

What it does NOT model
----------------------
No electrical or noise model beyond independent byte/frame faults (no bursts, no
bit slips, no framing-error bytes delivered as 0x00 or break conditions); no flow
control and no transmit-buffer limit (``send`` never blocks); no UART FIFO or receive
buffer overruns (a receiver buffers without limit until its Link is read); no clock
drift or baud mismatch between tiles; no USB bandwidth, enumeration or packet
batching (USB is a latency only); no per-byte delivery to receivers — bytes are
handed over in delimited pieces at the arrival time of each piece's last byte, which
a reader of delimited chunks cannot tell apart.

All times come from ``asyncio.get_running_loop().time()`` and ``call_at``, so the bus
runs deterministically in virtual time (``looptime``) as well as in real time.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Literal

from firmware_proto.constants import DEFAULT_BAUD
from sim.bus.faults import FaultCounters, FaultModel
from sim.bus.link import SimLink
from sim.bus.wire import Direction, TraceEvent

__all__ = ["UART_LATENCY", "USB_LATENCY", "Cable", "SimBus"]

#: Default UART latency per byte, in seconds (wire propagation + receive interrupt).
UART_LATENCY: float = 1e-6
#: Default USB CDC latency per direction, in seconds (one USB 2.0 HS microframe).
USB_LATENCY: float = 125e-6

CableKind = Literal["uart", "usb"]


@dataclass
class Cable:
    """A cable between ``a`` (port ``a_port``) and ``b`` (port ``b_port``)."""

    name: str
    kind: CableKind
    a: str
    b: str
    a_end: SimLink
    b_end: SimLink
    a_to_b: Direction
    b_to_a: Direction

    @property
    def counters(self) -> FaultCounters:
        """Both directions' counters, summed."""
        total = FaultCounters()
        total += self.a_to_b.counters
        total += self.b_to_a.counters
        return total

    def end(self, node: str) -> SimLink:
        """The end held by ``node``."""
        if node == self.a:
            return self.a_end
        if node == self.b:
            return self.b_end
        raise KeyError(f"{self.name}: no end at node {node!r} (ends: {self.a!r}, {self.b!r})")

    def cut(self) -> None:
        """Cut both directions now (call inside the running loop)."""
        for d in (self.a_to_b, self.b_to_a):
            d.connected = False
            d.truncate(reason="cut")

    def restore(self) -> None:
        """Reconnect both directions; frames sent from now on are delivered."""
        self.a_to_b.connected = True
        self.b_to_a.connected = True


class SimBus:
    """Owns the cables between named nodes; see the module docstring for what it models.

    ``seed`` makes every fault draw repeatable; ``trace=True`` records a
    :class:`TraceEvent` for every send, delivery and loss in :attr:`trace`.
    """

    def __init__(self, *, seed: int = 0, trace: bool = False) -> None:
        self.seed = seed
        self.trace: list[TraceEvent] | None = [] if trace else None
        self.cables: dict[str, Cable] = {}
        self._dead: set[str] = set()

    def _direction(
        self, name: str, *, baud: float | None, latency: float, faults: FaultModel
    ) -> Direction:
        # str seeds hash with SHA-512: stable across processes, unlike hash().
        rng = random.Random(f"{self.seed}/{name}")
        return Direction(name, baud=baud, latency=latency, faults=faults, rng=rng, trace=self.trace)

    def cable(
        self,
        a: str,
        b: str,
        *,
        a_port: str = "",
        b_port: str = "",
        baud: float | None = DEFAULT_BAUD,
        latency: float = UART_LATENCY,
        faults: FaultModel | None = None,
        faults_b_to_a: FaultModel | None = None,
        kind: CableKind = "uart",
    ) -> tuple[SimLink, SimLink]:
        """Connect node ``a`` to node ``b``; return (``a``'s end, ``b``'s end).

        ``baud`` in bit/s (8N1) or None for no rate limit; ``latency`` in seconds per
        direction; ``faults`` for a→b and, unless ``faults_b_to_a`` is given, b→a.
        Port labels (e.g. "E", "W") only name the cable: ``a:E-b:W``.
        """
        if a == b:
            raise ValueError(f"a cable needs two different nodes, got {a!r} twice")
        name = f"{a}:{a_port}-{b}:{b_port}" if (a_port or b_port) else f"{a}-{b}"
        if name in self.cables:
            raise ValueError(f"cable {name!r} already exists")
        f_ab = faults or FaultModel()
        f_ba = faults_b_to_a or f_ab
        # Each end's url names the cable from its own side.
        a_url = f"sim-cable://{a}:{a_port}->{b}:{b_port}"
        b_url = f"sim-cable://{b}:{b_port}->{a}:{a_port}"
        a_to_b = self._direction(f"{name}>", baud=baud, latency=latency, faults=f_ab)
        b_to_a = self._direction(f"{name}<", baud=baud, latency=latency, faults=f_ba)
        a_end = SimLink(a_url, a_to_b)
        b_end = SimLink(b_url, b_to_a)
        a_to_b.deliver = b_end._arrived
        b_to_a.deliver = a_end._arrived
        cable = Cable(name, kind, a, b, a_end, b_end, a_to_b, b_to_a)
        self.cables[name] = cable
        for node, end in ((a, a_end), (b, b_end)):
            if node in self._dead:
                end._kill(f"{node} is dead")
        return a_end, b_end

    def usb(
        self,
        host: str,
        tile: str,
        *,
        latency: float = USB_LATENCY,
        faults: FaultModel | None = None,
    ) -> tuple[SimLink, SimLink]:
        """A USB CDC cable: no rate limit, ``latency`` s each way. Returns (host end, tile end)."""
        return self.cable(host, tile, baud=None, latency=latency, faults=faults, kind="usb")

    def find(self, a: str, b: str) -> Cable:
        """The one cable between nodes ``a`` and ``b`` (either order)."""
        found = [c for c in self.cables.values() if {c.a, c.b} == {a, b}]
        if len(found) != 1:
            raise KeyError(f"expected one cable between {a!r} and {b!r}, found {len(found)}")
        return found[0]

    def cut(self, a: str, b: str) -> None:
        """Cut the cable between ``a`` and ``b``."""
        self.find(a, b).cut()

    def restore(self, a: str, b: str) -> None:
        """Restore the cable between ``a`` and ``b``."""
        self.find(a, b).restore()

    def is_alive(self, node: str) -> bool:
        return node not in self._dead

    def kill(self, node: str) -> None:
        """Power ``node`` off now (call inside the running loop). See the module docstring."""
        if node in self._dead:
            return
        self._dead.add(node)
        for cable in self.cables.values():
            if node not in (cable.a, cable.b):
                continue
            for d in (cable.a_to_b, cable.b_to_a):
                d.truncate(reason="dead")
            cable.end(node)._kill(f"{node} is dead")
            if cable.kind == "usb":
                peer = cable.b if node == cable.a else cable.a
                cable.end(peer)._unplug(f"USB device {node} disappeared")

    def restart(self, node: str) -> None:
        """Power ``node`` back on: its ends (and a USB host's end) work again, empty."""
        if node not in self._dead:
            return
        self._dead.discard(node)
        for cable in self.cables.values():
            if node not in (cable.a, cable.b):
                continue
            peer = cable.b if node == cable.a else cable.a
            cable.end(node)._revive()
            if cable.kind == "usb" and peer not in self._dead:
                cable.end(peer)._revive()

    def ends(self, node: str) -> dict[str, SimLink]:
        """Every end held by ``node``, by cable name."""
        return {name: c.end(node) for name, c in self.cables.items() if node in (c.a, c.b)}

    def counters(self) -> FaultCounters:
        """Every direction's counters, summed."""
        total = FaultCounters()
        for cable in self.cables.values():
            total += cable.counters
        return total
