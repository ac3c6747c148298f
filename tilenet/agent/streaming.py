"""State streaming paced to the link budget (sans-I/O: times are passed in).

A host asks a tile to stream StateReport at some rate. Every report of every
tile crosses the root's link to the host, so the rate a tile may use is the
link budget shared by the whole array:
:func:`firmware_proto.budget.max_stream_rate_hz` (n_tiles, baud, share) —
``share`` of the link's frames/s of worst-case StateReports, divided by the
number of tiles. The pacer grants ``min(requested, that cap)`` and the agent
reports the granted rate (GetConfig STREAM_RATE).

Deadlines are absolute (``next_due += period``) so the stream keeps its rate
without drift; a stream that fell behind by more than one period skips the
missed frames rather than bursting them.
"""

from __future__ import annotations

from firmware_proto.budget import max_stream_rate_hz

__all__ = ["StreamPacer", "stream_rate_cap"]


def stream_rate_cap(n_tiles: int, baud: float, share: float) -> float:
    """Highest StateReport rate per tile, Hz, for ``n_tiles`` sharing one ``baud`` link."""
    return max_stream_rate_hz(max(1, n_tiles), baud, share)


class StreamPacer:
    """Decides when the next state frame of a stream is due (times in loop s)."""

    __slots__ = ("granted_hz", "next_due", "period")

    def __init__(self) -> None:
        self.period = 0.0
        self.granted_hz = 0.0
        self.next_due: float | None = None

    @property
    def active(self) -> bool:
        return self.next_due is not None

    def start(self, rate_hz: float, cap_hz: float, now: float) -> float:
        """Start (or retime) the stream at ``min(rate_hz, cap_hz)``; returns the
        granted rate in Hz (0 when ``rate_hz`` ≤ 0: the stream stops)."""
        granted = min(rate_hz, cap_hz)
        if granted <= 0:
            self.stop()
            return 0.0
        self.granted_hz = granted
        self.period = 1.0 / granted
        self.next_due = now
        return granted

    def stop(self) -> None:
        self.next_due = None
        self.granted_hz = 0.0
        self.period = 0.0

    def due(self, now: float) -> bool:
        """True if a frame should be sent at ``now``; advances the deadline."""
        due = self.next_due
        if due is None or now < due:
            return False
        nxt = due + self.period
        if nxt <= now:
            # Fell behind by more than a period: skip, do not burst.
            nxt = now + self.period
        self.next_due = nxt
        return True
