"""The host's request/reply exchange, I/O-free: matching, retries, stale and duplicate replies.

:class:`HostExchange` is to :class:`~firmware_proto.session.HostSession` what
h11's ``Connection`` is to a socket: it never reads a clock, a link or a task.
The caller hands it what happened and when (loop time, seconds) and does what
it answers:

* :meth:`HostExchange.start` ``(message, now) -> (frame, deadline)``: send
  ``frame`` (the request encoded once; the first timeout is sized from it) and
  call :meth:`~HostExchange.on_deadline` at ``deadline`` unless a reply came.
* :meth:`HostExchange.on_frame` ``(frame_or_message, now)`` for every frame
  received: :class:`Matched` (the reply to a pending request), :class:`Stale`,
  :class:`Duplicate`, :class:`Echo` or :class:`Unsolicited` (deliver it to the
  application's queue; so is a Stale frame), or :class:`Undecodable`.
* :meth:`HostExchange.on_deadline` ``(seq, now)``: :class:`Resend` (send its
  ``frame``, wait until its ``deadline``) or :class:`GiveUp` (raise its ``error``).

Rules (docs/protocol.md §11):

* **Matching.** A reply answers a pending request if it has Flags.RESPONSE,
  the request's seq, a body that answers the request's type
  (:func:`firmware_proto.contract.answers`; a Pong also the Ping's nonce), and
  comes from the request's destination (any tile for dst LOCAL) or is a
  forwarder's Nack NO_ROUTE / HOP_LIMIT.
* **Retries.** Without a reply the same frame is resent, same seq, with
  Flags.RETRANSMIT (encoded once for all retries), on :class:`RetryPolicy`'s
  schedule; then :class:`ReplyTimeout`.
* **Stale replies.** A reply from our destination with our seq that answers
  another request is a tile's duplicate cache answering a seq an earlier
  session used: our request was not executed, and resending the same seq
  would fetch the same cached reply. At its deadline such a request is sent
  again under a fresh seq (at most ``MAX_REKEYS`` times) instead.
* **Duplicates.** A further reply to an answered request (the last
  ``ANSWERED_MEMORY`` are remembered) is counted, not delivered: something
  executed or forwarded a frame twice.
* **Sequence numbers** count up (u16, wrapping) from a random start per
  exchange (``first_seq`` fixes it), skipping seqs in flight: tiles
  de-duplicate on (source, seq) for 2 s across host programs.
"""

from __future__ import annotations

import dataclasses
import secrets
from collections import OrderedDict
from dataclasses import dataclass
from typing import TypeVar

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, HOST, LOCAL, is_tile_address, tile_coord
from firmware_proto.codec import decode_frame, encode
from firmware_proto.constants import DELIMITER
from firmware_proto.contract import answers
from firmware_proto.enums import NackCode
from firmware_proto.errors import ProtocolError
from firmware_proto.header import DEFAULT_HOP_LIMIT, Flags
from firmware_proto.timing import MAX_RETRIES, RETRY_BACKOFF, ack_timeout_s

__all__ = [
    "ANSWERED_MEMORY",
    "MAX_REKEYS",
    "Duplicate",
    "Echo",
    "GiveUp",
    "HostExchange",
    "Matched",
    "Nacked",
    "ReplyTimeout",
    "Resend",
    "RetryPolicy",
    "SessionClosed",
    "SessionError",
    "SessionStats",
    "Stale",
    "Undecodable",
    "UnexpectedReply",
    "Unsolicited",
    "expect_body",
]

B = TypeVar("B", bound=m.Body)

#: Nack codes a forwarder (not the destination) may send back.
_FORWARDER_CODES = frozenset({NackCode.NO_ROUTE, NackCode.HOP_LIMIT})
#: Worst-case reply size used for the first timeout (a StateReport), wire bytes.
_WORST_REPLY_BYTES = 120
#: How many answered requests are remembered to recognise duplicate replies.
ANSWERED_MEMORY = 1024
#: How many times one request moves to a fresh seq after stale replies.
MAX_REKEYS = 3


# --------------------------------------------------------------------------- errors


class SessionError(Exception):
    """Base of every host exchange failure."""


class SessionClosed(SessionError):
    """The session is closed, or its link failed underneath (cause chained)."""


class ReplyTimeout(SessionError):
    """No reply after every attempt.

    ``request`` is the frame first sent, ``attempts`` how many frames were sent
    for it (retransmissions and fresh-seq resends included), ``waited_s`` the
    time from the first send to giving up (loop seconds).
    """

    def __init__(self, request: m.Message, attempts: int, waited_s: float) -> None:
        self.request = request
        self.attempts = attempts
        self.waited_s = waited_s
        super().__init__(
            f"no reply to {type(request.body).__name__} seq={request.seq} "
            f"dst=0x{request.dst:04x} after {attempts} attempt(s) over {waited_s:.3f} s"
        )


class Nacked(SessionError):
    """The request was refused: ``reply`` is the Nack frame, ``code``/``detail`` its fields."""

    def __init__(self, request: m.Message, reply: m.Message) -> None:
        assert isinstance(reply.body, m.Nack)
        self.request = request
        self.reply = reply
        self.code: NackCode = reply.body.code
        self.detail: int = reply.body.detail
        super().__init__(
            f"{type(request.body).__name__} seq={request.seq} to 0x{request.dst:04x} "
            f"nacked {self.code.name} (detail {self.detail}) by 0x{reply.src:04x}"
        )


class UnexpectedReply(SessionError):
    """The reply has a type the caller did not expect (``expected`` lists the accepted)."""

    def __init__(
        self, request: m.Message, reply: m.Message, expected: tuple[type[m.Body], ...]
    ) -> None:
        self.request = request
        self.reply = reply
        self.expected = expected
        names = ", ".join(t.__name__ for t in expected)
        super().__init__(
            f"{type(request.body).__name__} seq={request.seq}: expected {names}, "
            f"got {type(reply.body).__name__} {reply.body!r}"
        )


def expect_body(request: m.Message, reply: m.Message, expect: type[B]) -> B:
    """``reply.body`` if it is an ``expect``; else raise Nacked or UnexpectedReply."""
    body = reply.body
    if isinstance(body, expect):
        return body
    if isinstance(body, m.Nack):
        raise Nacked(request, reply)
    raise UnexpectedReply(request, reply, (expect,))


# --------------------------------------------------------------------------- policy, stats


@dataclass(frozen=True, slots=True)
class RetryPolicy:
    """When to retransmit an unanswered request.

    ``first_timeout_s``: the first attempt's timeout in seconds, or ``None`` for the
    spec's :func:`~firmware_proto.timing.ack_timeout_s` for the destination's
    distance from the root (needs :attr:`HostExchange.root`; 0 hops otherwise).
    ``min_timeout_s`` floors it (USB scheduling on a loaded host is slower than
    the wire figures). Each retry waits ``backoff`` times longer than the last.
    """

    first_timeout_s: float | None = None
    retries: int = MAX_RETRIES
    backoff: float = RETRY_BACKOFF
    min_timeout_s: float = 0.0

    def __post_init__(self) -> None:
        if self.first_timeout_s is not None and not self.first_timeout_s > 0:
            raise ValueError(f"first_timeout_s must be > 0 s, got {self.first_timeout_s}")
        if self.retries < 0:
            raise ValueError(f"retries must be ≥ 0, got {self.retries}")
        if not self.backoff >= 1.0:
            raise ValueError(f"backoff must be ≥ 1, got {self.backoff}")

    def timeouts(self, first_s: float) -> tuple[float, ...]:
        """Timeouts of each attempt, seconds, for a first timeout of ``first_s``."""
        first = max(first_s, self.min_timeout_s)
        return tuple(first * self.backoff**i for i in range(self.retries + 1))


@dataclass(slots=True)
class SessionStats:
    """Counters of the exchange (frames, not bytes)."""

    sent: int = 0
    retransmissions: int = 0
    received: int = 0
    replies: int = 0
    #: A second (or later) reply to an already answered request.
    duplicate_replies: int = 0
    #: Frames whose source is our own address: a frame we sent came back to us.
    echoes: int = 0
    unsolicited: int = 0
    unsolicited_dropped: int = 0
    #: Replies from the destination with our seq that answer another request (module doc).
    stale_replies: int = 0
    #: Requests resent under a fresh seq after a stale reply.
    rekeyed: int = 0


# --------------------------------------------------------------------------- events


@dataclass(frozen=True, slots=True)
class Matched:
    """``reply`` answers the request started under seq ``key``."""

    key: int
    reply: m.Message


@dataclass(frozen=True, slots=True)
class Stale:
    """``message`` carries the seq of request ``key`` but answers another request."""

    key: int
    message: m.Message


@dataclass(frozen=True, slots=True)
class Duplicate:
    """``message`` is a further reply to a request already answered."""

    message: m.Message


@dataclass(frozen=True, slots=True)
class Echo:
    """``message`` has our own source address: one of our frames came back."""

    message: m.Message


@dataclass(frozen=True, slots=True)
class Unsolicited:
    """``message`` answers no pending request (a stream, a report, a stray reply)."""

    message: m.Message


@dataclass(frozen=True, slots=True)
class Undecodable:
    """The frame handed to :meth:`HostExchange.on_frame` did not decode."""

    error: ProtocolError


FrameEvent = Matched | Stale | Duplicate | Echo | Unsolicited | Undecodable


@dataclass(frozen=True, slots=True)
class Resend:
    """Send ``frame`` and wait for the reply until loop time ``deadline``."""

    frame: bytes
    deadline: float


@dataclass(frozen=True, slots=True)
class GiveUp:
    """No reply will come: ``error`` is the ReplyTimeout to report.

    ``error`` is None for a hand-built frame (:meth:`HostExchange.start_frame`),
    which has no Message to name.
    """

    error: ReplyTimeout | None


# --------------------------------------------------------------------------- state


@dataclass(slots=True)
class _Request:
    """One pending request. ``message`` is None for a hand-built frame."""

    key: int
    seq: int
    dst: int
    request_type: int
    message: m.Message | None
    timeouts: tuple[float, ...]
    started: float
    first_message: m.Message | None
    attempt: int = 1
    sends: int = 1
    rekeys: int = 0
    stale: bool = False
    retransmission: bytes | None = None

    def accepts(self, reply: m.Message) -> bool:
        body = reply.body
        if not answers(reply, self.request_type):
            return False
        request = None if self.message is None else self.message.body
        if isinstance(request, m.Ping) and isinstance(body, m.Pong) and body.nonce != request.nonce:
            return False
        if self.from_destination(reply):
            return True
        # A forwarder on the way may refuse a frame it cannot pass on.
        return isinstance(body, m.Nack) and body.code in _FORWARDER_CODES

    def from_destination(self, reply: m.Message) -> bool:
        """``reply`` comes from the tile this request was sent to (any tile for LOCAL).

        With our seq but not accepted, it answers another request: it is stale.
        """
        return self.dst == LOCAL or reply.src == self.dst


@dataclass(slots=True)
class _Answered:
    request_type: int
    count: int = 1


class HostExchange:
    """Pending requests, their retry schedule and the replies seen (module docstring).

    ``address`` is the source of our frames (HOST); ``hop_limit`` goes in every
    request made by :meth:`make`. ``root`` (the USB tile's address, once known)
    and ``baud`` size the first timeout when the policy leaves it to the spec.
    """

    def __init__(
        self,
        *,
        address: int = HOST,
        retry: RetryPolicy | None = None,
        hop_limit: int = DEFAULT_HOP_LIMIT,
        first_seq: int | None = None,
    ) -> None:
        self.address = address
        self.retry = retry or RetryPolicy()
        self.hop_limit = hop_limit
        self.root: int | None = None
        self.baud: float = 1_000_000.0
        self.stats = SessionStats()
        self._seq = (secrets.randbelow(0x10000) if first_seq is None else first_seq) & 0xFFFF
        # Enumeration epochs (docs/protocol.md §7.4.4) count up from a random start, so
        # two host programs (each with its own counter, loop clocks that may both start
        # at 0 under virtual time) pick the same epoch with probability 2⁻³² only.
        self._epoch = secrets.randbits(32) if first_seq is None else first_seq << 16
        self._requests: dict[int, _Request] = {}  # by key (the seq the caller started)
        self._by_seq: dict[int, _Request] = {}  # by the seq now on the wire
        self._answered: OrderedDict[tuple[int, int], _Answered] = OrderedDict()

    # -- building requests ------------------------------------------------------------------
    def new_epoch(self) -> int:
        """A fresh enumeration epoch (u32, wraps) for the next Enumerate (§7.4.4).

        Never the one returned last, so re-enumerating in the same session always
        makes every tile take the new assignment and report again.
        """
        self._epoch = (self._epoch + 1) & 0xFFFFFFFF
        return self._epoch

    def next_seq(self) -> int:
        """A fresh sequence number (u16, wraps), never one with a request in flight."""
        for _ in range(0x10000):
            self._seq = (self._seq + 1) & 0xFFFF
            if self._seq not in self._by_seq and self._seq not in self._requests:
                return self._seq
        raise SessionError("65536 requests in flight")

    def make(
        self, body: m.Body, *, dst: int, flags: Flags = Flags.NONE, seq: int | None = None
    ) -> m.Message:
        """A request frame from us (fresh ``seq`` unless given)."""
        return m.Message(
            body,
            seq=self.next_seq() if seq is None else seq,
            src=self.address,
            dst=dst,
            flags=flags,
            hop_limit=self.hop_limit,
        )

    def first_timeout_s(self, message: m.Message, frame_bytes: int) -> float:
        """The first attempt's timeout for ``message`` (``frame_bytes`` on the wire), s."""
        if self.retry.first_timeout_s is not None:
            return self.retry.first_timeout_s
        hops = 0
        if self.root is not None and is_tile_address(message.dst):
            (r0, c0), (r1, c1) = tile_coord(self.root), tile_coord(message.dst)
            hops = abs(r1 - r0) + abs(c1 - c0)
        return ack_timeout_s(hops, frame_bytes, _WORST_REPLY_BYTES, self.baud)

    # -- starting and ending ----------------------------------------------------------------
    def start(
        self, message: m.Message, now: float, *, retransmit: bool = True
    ) -> tuple[bytes, float]:
        """Begin the exchange of request ``message`` at loop time ``now``.

        Returns the frame to send and the loop time at which to call
        :meth:`on_deadline` (with ``message.seq``) if no reply matched by then.
        ``retransmit`` false: one attempt only. Raises ValueError for a
        broadcast, SessionError if ``message.seq`` is in flight.
        """
        if message.dst == BROADCAST:
            raise ValueError("broadcasts are never answered: send them, do not exchange them")
        frame = encode(message)
        timeouts = self.retry.timeouts(self.first_timeout_s(message, len(frame)))
        request = _Request(
            key=message.seq,
            seq=message.seq,
            dst=message.dst,
            request_type=message.type,
            message=message,
            timeouts=timeouts if retransmit else timeouts[:1],
            started=now,
            first_message=message,
        )
        self._add(request)
        return frame, now + request.timeouts[0]

    def start_frame(
        self, *, seq: int, dst: int, request_type: int, now: float, wait_s: float
    ) -> float:
        """Begin an exchange for a hand-built frame (sent once, never resent); its deadline."""
        request = _Request(
            key=seq,
            seq=seq,
            dst=dst,
            request_type=request_type,
            message=None,
            timeouts=(wait_s,),
            started=now,
            first_message=None,
        )
        self._add(request)
        return now + wait_s

    def _add(self, request: _Request) -> None:
        if request.seq in self._by_seq or request.key in self._requests:
            raise SessionError(f"seq {request.seq} already has a request in flight")
        self._requests[request.key] = request
        self._by_seq[request.seq] = request
        self.stats.sent += 1

    def finish(self, key: int) -> None:
        """Forget request ``key`` (answered, given up or abandoned by its caller)."""
        request = self._requests.pop(key, None)
        if request is not None:
            self._by_seq.pop(request.seq, None)

    def pending(self) -> list[int]:
        """Keys of the requests in flight."""
        return list(self._requests)

    # -- events -----------------------------------------------------------------------------
    def on_deadline(self, key: int, now: float) -> Resend | GiveUp:
        """Request ``key`` got no reply by its deadline: what to send next, or give up."""
        request = self._requests.get(key)
        if request is None:
            raise KeyError(f"no request in flight under seq {key} (answered or finished)")
        if request.stale and request.message is not None:
            if request.rekeys < MAX_REKEYS:
                return self._rekey(request, now)
        elif request.attempt < len(request.timeouts):
            request.attempt += 1
            request.sends += 1
            self.stats.sent += 1
            self.stats.retransmissions += 1
            return Resend(
                self._retransmission(request), now + request.timeouts[request.attempt - 1]
            )
        self.finish(key)
        first = request.first_message
        if first is None:
            return GiveUp(None)
        return GiveUp(ReplyTimeout(first, request.sends, now - request.started))

    def _retransmission(self, request: _Request) -> bytes:
        assert request.message is not None
        if request.retransmission is None:
            message = request.message
            flags = message.flags | Flags.RETRANSMIT
            request.retransmission = encode(dataclasses.replace(message, flags=flags))
        return request.retransmission

    def _rekey(self, request: _Request, now: float) -> Resend:
        # Retransmitting this seq would only fetch the cached reply again.
        assert request.message is not None
        self._by_seq.pop(request.seq, None)
        seq = self.next_seq()
        flags = request.message.flags & ~Flags.RETRANSMIT
        request.message = dataclasses.replace(request.message, seq=seq, flags=flags)
        request.seq, request.attempt, request.stale = seq, 1, False
        request.rekeys += 1
        request.sends += 1
        request.retransmission = None
        self._by_seq[seq] = request
        self.stats.sent += 1
        self.stats.rekeyed += 1
        return Resend(encode(request.message), now + request.timeouts[0])

    def on_frame(self, item: m.Message | bytes, now: float) -> FrameEvent:
        """Classify one received frame (a decoded Message, or one whole frame's bytes)."""
        if isinstance(item, bytes):
            block = item[:-1] if item and item[-1] == DELIMITER else item
            decoded = decode_frame(block)
            if not isinstance(decoded, m.Message):
                return Undecodable(decoded)
            item = decoded
        stats = self.stats
        stats.received += 1
        if item.src == self.address:
            stats.echoes += 1
            return Echo(item)
        if item.flags & Flags.RESPONSE:
            event = self._on_reply(item)
            if event is not None:
                return event
        stats.unsolicited += 1
        return Unsolicited(item)

    def _on_reply(self, reply: m.Message) -> Matched | Stale | Duplicate | None:
        stats = self.stats
        key = (reply.src, reply.seq)
        request = self._by_seq.get(reply.seq)
        if request is not None:
            if request.accepts(reply):
                self.finish(request.key)
                stats.replies += 1
                self._remember(reply, request)
                return Matched(request.key, reply)
            if request.from_destination(reply) and key not in self._answered:
                stats.stale_replies += 1
                stats.unsolicited += 1
                request.stale = True
                return Stale(request.key, reply)
        answered = self._answered.get(key)
        if answered is not None and answers(reply, answered.request_type):
            answered.count += 1
            stats.duplicate_replies += 1
            return Duplicate(reply)
        return None

    # -- memory of answered requests --------------------------------------------------------
    def _remember(self, reply: m.Message, request: _Request) -> None:
        answered = self._answered
        entry = answered[(reply.src, reply.seq)] = _Answered(request.request_type)
        # A LOCAL request is answered from the tile's own address, and a rekeyed
        # one under another seq: index it under what the caller sent too, so
        # replies_to(request) finds it.
        answered[(request.dst, reply.seq)] = entry
        answered[(request.dst, request.key)] = entry
        while len(answered) > ANSWERED_MEMORY:
            answered.popitem(last=False)

    def replies_to(self, message: m.Message) -> int:
        """How many replies to ``message`` arrived so far (0 if it is not remembered)."""
        entry = self._answered.get((message.dst, message.seq))
        return entry.count if entry is not None else 0
