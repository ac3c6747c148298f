"""Bounded (source, sequence) de-duplication cache. Pure: time is passed in.

Used twice by a tile: to flood each broadcast once, and to execute a
retransmitted command once while answering it again with the stored reply.
A command cache also remembers the request itself: a different request under a
(src, seq) still in the window (a new host session reusing a seq) is new, not a
retransmission, and replaces the entry rather than being answered with the old reply.
An entry lives ``window`` seconds (longer than a sender's whole retry schedule,
shorter than a 16-bit sequence wrap at any realistic rate); beyond ``capacity``
the oldest entry is forgotten first.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Generic, TypeVar

__all__ = ["DEDUP_CAPACITY", "DEDUP_WINDOW_S", "DedupCache"]

#: Default entry lifetime, s (≥ the 0.8 s retry span of firmware_proto.timing).
DEDUP_WINDOW_S: float = 2.0
#: Default number of (src, seq) pairs remembered.
DEDUP_CAPACITY: int = 256

T = TypeVar("T")


class DedupCache(Generic[T]):
    """Remembers recently seen (src, seq) pairs and, optionally, the reply sent."""

    __slots__ = ("_entries", "capacity", "window")

    def __init__(self, capacity: int = DEDUP_CAPACITY, window: float = DEDUP_WINDOW_S) -> None:
        if capacity < 1 or window <= 0:
            raise ValueError(f"capacity ≥ 1 and window > 0 required, got {capacity}, {window}")
        self.capacity = capacity
        self.window = window
        # (src, seq) → (time first seen s, the request's identity, the reply sent).
        self._entries: OrderedDict[tuple[int, int], tuple[float, object, T | None]] = OrderedDict()

    def __len__(self) -> int:
        return len(self._entries)

    def _expire(self, now: float) -> None:
        entries = self._entries
        while entries:
            key, (t, _, _) = next(iter(entries.items()))
            if now - t <= self.window:
                break
            del entries[key]

    def seen(self, src: int, seq: int, now: float, request: object = None) -> bool:
        """True if (src, seq) was seen within the window with an equal ``request``;
        otherwise record it (replacing any entry for another request) and return False.

        ``now`` is the caller's clock in seconds (the event loop's time).
        ``request`` is what makes a frame the same request (a command cache passes
        the message body, which carries its type; header flags such as RETRANSMIT
        and the hop count are not part of it); the default None matches any entry
        recorded with None, so plain (src, seq) de-duplication is unchanged.
        """
        self._expire(now)
        key = (src, seq)
        entries = self._entries
        entry = entries.get(key)
        if entry is not None:
            if entry[1] == request:
                return True
            # Another request under a reused seq: forget the old one (and its reply),
            # and re-record it as the newest entry so expiry stays in time order.
            del entries[key]
        entries[key] = (now, request, None)
        if len(self._entries) > self.capacity:
            self._entries.popitem(last=False)
        return False

    def store_reply(self, src: int, seq: int, reply: T) -> None:
        """Attach the reply sent for (src, seq) so a retransmission can be answered again."""
        key = (src, seq)
        if key in self._entries:
            t, request, _ = self._entries[key]
            self._entries[key] = (t, request, reply)

    def reply_for(self, src: int, seq: int) -> T | None:
        """The stored reply for (src, seq), if any (None if unknown or expired)."""
        entry = self._entries.get((src, seq))
        return None if entry is None else entry[2]
