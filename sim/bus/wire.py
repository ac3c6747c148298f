"""One direction of a simulated cable: serialisation, latency, faults, cut.

Timing (seconds, on the event loop clock): a frame handed over at time t starts when
the wire is free, ``start = max(t, busy_until)``; its k-th wire slot (byte or idle
gap) ends at ``start + (k + 1)·10/baud`` (8N1: start bit, 8 data bits, stop bit) and
the byte is received ``latency`` later. Received bytes are handed to the receiving end
in delimited pieces: each piece ending in 0x00 at the arrival time of that 0x00, a
trailing piece without one at the arrival of its last byte — exactly when a receiver
reading delimited chunks could first see it.
"""

from __future__ import annotations

import asyncio
import random
import zlib
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from firmware_proto.constants import BITS_PER_BYTE_8N1, DELIMITER
from sim.bus.faults import BernoulliStream, FaultCounters, FaultModel

__all__ = ["Direction", "TraceEvent"]


@dataclass(frozen=True)
class TraceEvent:
    """One recorded bus event: time (s), direction name, what, byte count, CRC-32 of bytes."""

    time: float
    direction: str
    kind: str
    nbytes: int
    crc32: int


class _Piece:
    """Bytes scheduled to arrive together.

    Byte k occupies wire slot ``slots[k]`` (or ``offset + k`` when no fault moved the
    bytes) and arrives at ``base + (slot + 1)·byte_time`` seconds.
    """

    __slots__ = ("base", "byte_time", "data", "handle", "offset", "slots")

    def __init__(
        self, data: bytes, base: float, byte_time: float, offset: int, slots: list[int] | None
    ) -> None:
        self.data = data
        self.base = base
        self.byte_time = byte_time
        self.offset = offset
        self.slots = slots
        self.handle: asyncio.TimerHandle | None = None

    def arrival(self, k: int) -> float:
        slot = self.slots[k] if self.slots is not None else self.offset + k
        return self.base + (slot + 1) * self.byte_time


def _nowhere(data: bytes) -> bool:
    return False


class Direction:
    """Sender → receiver half of a cable. Driven by :class:`sim.bus.SimBus`; not public API."""

    def __init__(
        self,
        name: str,
        *,
        baud: float | None,
        latency: float,
        faults: FaultModel,
        rng: random.Random,
        trace: list[TraceEvent] | None,
    ) -> None:
        if baud is not None and not baud > 0:
            raise ValueError(f"{name}: baud must be > 0 bit/s or None (no limit), got {baud}")
        if not latency >= 0:
            raise ValueError(f"{name}: latency must be ≥ 0 s, got {latency}")
        self.name = name
        self.baud = baud
        self.latency = latency
        self.byte_time = 0.0 if baud is None else BITS_PER_BYTE_8N1 / baud
        self.faults = faults
        self.counters = FaultCounters()
        self.connected = True
        self.busy_until = 0.0
        self._rng = rng
        #: Hands received bytes to the receiving end; False if it was dead (bytes lost).
        self.deliver: Callable[[bytes], bool] = _nowhere
        self._trace = trace
        self._in_flight: deque[_Piece] = deque()
        self._drop = BernoulliStream(rng, faults.byte_drop_rate)
        self._corrupt = BernoulliStream(rng, faults.byte_corrupt_rate)
        self._insert = BernoulliStream(rng, faults.byte_insert_rate)
        self._gap = BernoulliStream(rng, faults.byte_gap_rate)

    def _record(self, time: float, kind: str, data: bytes) -> None:
        if self._trace is not None:
            self._trace.append(TraceEvent(time, self.name, kind, len(data), zlib.crc32(data)))

    def transmit(self, frame: bytes) -> None:
        """Put ``frame`` on the wire now (called by the sending end)."""
        loop = asyncio.get_running_loop()
        now = loop.time()
        c = self.counters
        c.frames_sent += 1
        c.bytes_sent += len(frame)
        self._record(now, "send", frame)
        f = self.faults
        start = max(now, self.busy_until)
        dropped = f.frame_drop_rate > 0.0 and self._rng.random() < f.frame_drop_rate
        if f.frame_delay_rate > 0.0 and self._rng.random() < f.frame_delay_rate:
            start += self._rng.uniform(0.0, f.frame_delay_max)
            c.frames_delayed += 1
        data, slots, n_slots = self._apply_byte_faults(frame)
        self.busy_until = start + n_slots * self.byte_time
        if dropped:
            c.frames_dropped += 1
            self._record(now, "frame_dropped", frame)
            return
        if not self.connected:
            c.bytes_lost_to_cut += len(data)
            self._record(now, "lost_to_cut", data)
            return
        if not data:
            return
        base = start + self.latency
        bt = self.byte_time
        # One piece per delimiter, so a chunk ended early (a byte corrupted to 0x00)
        # arrives when its 0x00 does, not at the end of the frame.
        first = 0
        while first < len(data):
            end = data.find(DELIMITER, first)
            end = len(data) if end < 0 else end + 1
            piece_slots = None if slots is None else slots[first:end]
            self._schedule(loop, _Piece(data[first:end], base, bt, first, piece_slots))
            first = end

    def _apply_byte_faults(self, frame: bytes) -> tuple[bytes, list[int] | None, int]:
        """Return (bytes received, wire slot of each or None if unmoved, wire slots used)."""
        n = len(frame)
        if not self.faults.touches_bytes:
            return frame, None, n
        c = self.counters
        drops = set(self._drop.hits(n))
        corrupts = set(self._corrupt.hits(n))
        inserts = set(self._insert.hits(n))
        gaps = set(self._gap.hits(n))
        if not (drops or corrupts or inserts or gaps):
            return frame, None, n
        out = bytearray()
        slots: list[int] = []
        slot = 0
        for i, byte in enumerate(frame):
            if i in gaps:
                slot += self.faults.gap_bytes
                c.byte_gaps += 1
            if i in inserts:
                out.append(self._rng.randrange(256))
                slots.append(slot)
                slot += 1
                c.bytes_inserted += 1
            if i in drops:
                slot += 1
                c.bytes_dropped += 1
                continue
            if i in corrupts:
                byte ^= 1 << self._rng.randrange(8)
                c.bytes_corrupted += 1
            out.append(byte)
            slots.append(slot)
            slot += 1
        return bytes(out), slots, slot

    def _schedule(self, loop: asyncio.AbstractEventLoop, piece: _Piece) -> None:
        piece.handle = loop.call_at(piece.arrival(len(piece.data) - 1), self._arrive, piece)
        self._in_flight.append(piece)

    def _arrive(self, piece: _Piece) -> None:
        # Arrival times on one direction never decrease along ``_in_flight``, but the
        # loop does not order timers due at the same instant (a latency-only USB cable
        # schedules a whole burst for one instant): hand over every piece ahead of this
        # one first — each is due by now — so bytes always leave in wire order.
        in_flight = self._in_flight
        while True:
            head = in_flight.popleft()
            if head is not piece:
                assert head.handle is not None
                head.handle.cancel()
            self._hand_over(head.arrival(len(head.data) - 1), head.data)
            if head is piece:
                return

    def _hand_over(self, time: float, data: bytes) -> None:
        if self.deliver(data):
            self.counters.bytes_delivered += len(data)
            self._record(time, "deliver", data)
        else:
            self.counters.bytes_lost_to_dead_end += len(data)
            self._record(time, "lost_to_dead_end", data)

    def truncate(self, *, reason: str) -> None:
        """Stop everything in flight now: bytes already arrived are handed over, the rest lost.

        ``reason`` is ``"cut"`` (counted as lost to the cut) or ``"dead"`` (lost to a dead end).
        """
        now = asyncio.get_running_loop().time()
        for piece in self._in_flight:
            assert piece.handle is not None
            piece.handle.cancel()
            arrived = sum(1 for k in range(len(piece.data)) if piece.arrival(k) <= now)
            if arrived:
                self._hand_over(now, piece.data[:arrived])
            lost = piece.data[arrived:]
            if reason == "cut":
                self.counters.bytes_lost_to_cut += len(lost)
                self._record(now, "lost_to_cut", lost)
            else:
                self.counters.bytes_lost_to_dead_end += len(lost)
                self._record(now, "lost_to_dead_end", lost)
        self._in_flight.clear()
