"""The command de-duplication cache: a retransmitted request is answered, not re-run.

A request type whose contract says ``dedup`` is executed at most once per
(src, seq) inside the window (docs/protocol.md §11): the receive path asks
:meth:`ReplyCache.lookup` before executing it and :meth:`ReplyCache.store`
what it answered. A retransmission — same (src, seq) **and the same body**
(type and fields; header flags such as RETRANSMIT and the hop count do not
count) — is answered again with the stored reply (or, if it was executed
without an answer, not at all); another request reusing a (src, seq) in the
window is new: it is executed and replaces the entry.
"""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.dedup import DedupCache
from firmware_proto.messages import Message

__all__ = ["ReplyCache"]


class ReplyCache:
    """(src, seq, body) → the reply sent; ``capacity`` entries, ``window`` s each."""

    __slots__ = ("_cache",)

    def __init__(self, capacity: int) -> None:
        self._cache = DedupCache[m.Body](capacity)

    def request_key(self, msg: Message) -> object:
        """What makes two frames under one (src, seq) the same request: the body."""
        return msg.body

    def lookup(self, msg: Message, now: float) -> tuple[bool, m.Body | None]:
        """(True, stored reply or None) for a retransmission; (False, None) for a new
        request, which is recorded (time ``now``, loop s)."""
        cache = self._cache
        if cache.seen(msg.src, msg.seq, now, self.request_key(msg)):
            return True, cache.reply_for(msg.src, msg.seq)
        return False, None

    def store(self, msg: Message, reply: m.Body) -> None:
        """Remember ``reply`` as the answer to ``msg`` (looked up first)."""
        self._cache.store_reply(msg.src, msg.seq, reply)
