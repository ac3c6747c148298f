"""Host-side request/response session over one :class:`~firmware_proto.link.Link` (asyncio).

A :class:`HostSession` is what a host program (the conformance suite, the
coordinator, the bring-up CLI) uses to talk to a tile array through the tile its
USB cable is plugged into:

* :meth:`HostSession.request` sends one request and awaits *its* reply — the frame
  with ``Flags.RESPONSE``, the request's ``seq``, sent by the request's destination
  (or by a forwarder that nacks NO_ROUTE / HOP_LIMIT) and of a type that answers
  that request (:data:`REPLY_TYPES`, plus Ack/Nack). Without a reply it retransmits
  the same frame (same ``seq``, ``Flags.RETRANSMIT`` set) on the spec's schedule:
  first timeout from :func:`firmware_proto.timing.ack_timeout_s`, each retry
  :data:`~firmware_proto.timing.RETRY_BACKOFF` times longer, at most
  :data:`~firmware_proto.timing.MAX_RETRIES` retries (docs/protocol.md,
  Reliability). A tile executes a retransmission once and answers it again, so
  retrying is safe for every command.
* :meth:`HostSession.call` is the typed form: it returns the reply body, raises
  :class:`Nacked` for a Nack and :class:`UnexpectedReply` for any other type.
* Frames that answer no pending request — state streams, unsolicited
  NeighbourReports, anything else a tile sends on its own — go to the bounded
  queue :attr:`HostSession.unsolicited` (oldest dropped and counted when full).
  A second reply to an already answered request is not queued: it is counted in
  :attr:`SessionStats.duplicate_replies` (a conformance signal: something executed
  or forwarded a frame twice).
* Sequence numbers start at a random value per session (``first_seq`` fixes
  it for deterministic tests): tiles de-duplicate by (source, seq) for 2 s and
  answer a repeat from their cache without executing it, so a program started
  right after another must not reuse its seqs. A reply from the destination
  that carries our seq but answers another request (a cached Ack of another
  type, a Pong with another nonce) is counted in
  :attr:`SessionStats.stale_replies` and the request is resent under a fresh seq.
* Decoder errors are counted by kind in :attr:`HostSession.decoder` and the last
  few kept in :attr:`HostSession.protocol_errors`; they never end the session.

Concurrency: one receive task, owned by the session's TaskGroup, reads the link
for the session's whole life; any number of tasks may call :meth:`request`
concurrently (each request owns its ``seq``). There are no timeout parameters
below the retry policy: a caller that wants a deadline for a whole exchange wraps
it in ``asyncio.timeout()``. Every time is read from the running loop, so the
session runs unchanged in virtual time (``looptime``).

If the link fails underneath (LinkBroken) or is closed, every pending and later
request raises :class:`SessionClosed` with the link error chained; the session
does not reopen links (wrap the link in a ReconnectingLink for that).

Example::

    async with open_session("/dev/ttyACM0") as session:
        pong = await session.call(Ping(7), dst=LOCAL, expect=Pong)
"""

from __future__ import annotations

import asyncio
import contextlib
import secrets
from collections import OrderedDict, deque
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Self, TypeVar

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, HOST, LOCAL, is_tile_address, tile_coord
from firmware_proto.codec import Decoder, encode
from firmware_proto.enums import NackCode
from firmware_proto.errors import ProtocolError
from firmware_proto.header import DEFAULT_HOP_LIMIT, Flags
from firmware_proto.link.base import Link, LinkError
from firmware_proto.timing import MAX_RETRIES, RETRY_BACKOFF, ack_timeout_s

__all__ = [
    "REPLY_TYPES",
    "HostSession",
    "Nacked",
    "ReplyTimeout",
    "RetryPolicy",
    "SessionClosed",
    "SessionError",
    "SessionStats",
    "UnexpectedReply",
    "expect_body",
    "open_session",
]

B = TypeVar("B", bound=m.Body)

#: Request type id → the typed reply bodies that answer it (Ack and Nack answer any request).
REPLY_TYPES: dict[int, tuple[type[m.Body], ...]] = {
    m.GetNeighbours.TYPE: (m.NeighbourReport,),
    m.Ping.TYPE: (m.Pong,),
    m.GetInfo.TYPE: (m.Info,),
    m.SetPose.TYPE: (m.PoseTaken,),
    m.StagePose.TYPE: (m.PoseTaken,),
    m.GetState.TYPE: (m.StateReport,),
    m.GetCalibration.TYPE: (m.Calibration,),
    m.GetConfig.TYPE: (m.ConfigValue,),
    m.SetConfig.TYPE: (m.ConfigValue,),
}
#: Request types whose reply is typed, so the tile answers even without ACK_REQUESTED.
TYPED_REPLY_REQUESTS: frozenset[int] = frozenset(REPLY_TYPES)
#: Nack codes a forwarder (not the destination) may send back.
_FORWARDER_CODES = frozenset({NackCode.NO_ROUTE, NackCode.HOP_LIMIT})
#: Worst-case reply size used for the first timeout (a StateReport), wire bytes.
_WORST_REPLY_BYTES = 120
#: How many answered requests are remembered to recognise duplicate replies.
_COMPLETED_MEMORY = 1024
#: How many times one exchange moves to a fresh seq after stale replies.
_MAX_REKEYS = 3


# --------------------------------------------------------------------------- errors


class SessionError(Exception):
    """Base of every HostSession failure."""


class SessionClosed(SessionError):
    """The session is closed, or its link failed underneath (cause chained)."""


class ReplyTimeout(SessionError):
    """No reply after every attempt.

    ``request`` is the frame sent (first attempt), ``attempts`` how many times it
    was sent, ``waited_s`` the total time waited (loop seconds).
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


# --------------------------------------------------------------------------- policy, stats


@dataclass(frozen=True, slots=True)
class RetryPolicy:
    """When to retransmit an unanswered request.

    ``first_timeout_s``: the first attempt's timeout in seconds, or ``None`` for the
    spec's :func:`~firmware_proto.timing.ack_timeout_s` for the destination's
    distance from the root (needs :attr:`HostSession.root`; 0 hops otherwise).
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
    """Counters of what the receive task saw (frames, not bytes)."""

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
    #: Replies from the destination with our seq that answer another request: the
    #: tile's duplicate cache answering a seq an earlier session used (see HostSession).
    stale_replies: int = 0
    #: Requests resent under a fresh seq after a stale reply.
    rekeyed: int = 0


class _StaleReply(Exception):
    """Internal: the destination answered our seq only with replies to another request."""

    def __init__(self, request: m.Message) -> None:
        self.request = request
        super().__init__(f"only stale replies to seq {request.seq}")


@dataclass(slots=True)
class _Pending:
    """A request awaiting its reply: what the reply must match.

    ``body`` is the request's body when known (None for hand-built frames); it
    lets a Pong be matched by nonce. ``stale`` is set when the destination sent
    a reply with our seq that answers something else (:meth:`is_stale`).
    """

    dst: int
    request_type: int
    future: asyncio.Future[m.Message]
    body: m.Body | None = None
    stale: bool = False

    def accepts(self, reply: m.Message) -> bool:
        body = reply.body
        if not _answers(reply, self.request_type):
            return False
        request = self.body
        if isinstance(request, m.Ping) and isinstance(body, m.Pong) and body.nonce != request.nonce:
            return False
        if self.dst == LOCAL or reply.src == self.dst:
            return True
        # A forwarder on the way may refuse a frame it cannot pass on.
        return isinstance(body, m.Nack) and body.code in _FORWARDER_CODES

    def is_stale(self, reply: m.Message) -> bool:
        """``reply`` comes from our destination with our seq but answers something else.

        That is a tile answering from its duplicate cache: an earlier request
        (an earlier session's, usually) used the same (HOST, seq) within the
        tile's de-duplication window, so this request was never executed.
        """
        return (self.dst == LOCAL or reply.src == self.dst) and not self.accepts(reply)


@dataclass(slots=True)
class _Answered:
    """An answered request, remembered to recognise further replies to it."""

    request_type: int
    dst: int
    count: int = 1


# --------------------------------------------------------------------------- session


class HostSession:
    """Requests and replies over one Link; see the module docstring.

    ``address`` is the source address of our frames (HOST). ``root`` (settable) is
    the address of the tile the USB cable is attached to, once known; it only
    sharpens the first reply timeout. ``hop_limit`` goes in every request header.
    The session does not own the link: close it yourself (or use :func:`open_session`).

    ``first_seq`` is the sequence number the session counts up from (its first
    request carries ``first_seq + 1``). The default, None, draws it at random
    (:mod:`secrets`): a tile remembers (HOST, seq) for DEDUP_WINDOW_S (2 s) and
    answers a repeat with the *cached* reply without executing it, so two host
    programs run back to back that both started at the same seq would get the
    first one's replies. Pass an int only where determinism matters (tests).
    """

    def __init__(
        self,
        link: Link,
        *,
        address: int = HOST,
        retry: RetryPolicy | None = None,
        hop_limit: int = DEFAULT_HOP_LIMIT,
        unsolicited_capacity: int = 1024,
        first_seq: int | None = None,
    ) -> None:
        if unsolicited_capacity < 1:
            raise ValueError(f"unsolicited_capacity must be ≥ 1, got {unsolicited_capacity}")
        self.link = link
        self.address = address
        self.retry = retry or RetryPolicy()
        self.hop_limit = hop_limit
        self.root: int | None = None
        self.baud: float = 1_000_000.0
        self.decoder = Decoder()
        self.stats = SessionStats()
        #: The last protocol errors the decoder returned (newest last).
        self.protocol_errors: deque[ProtocolError] = deque(maxlen=64)
        #: Frames that answered no pending request, oldest first.
        self.unsolicited: asyncio.Queue[m.Message] = asyncio.Queue(unsolicited_capacity)
        self._seq = (secrets.randbelow(0x10000) if first_seq is None else first_seq) & 0xFFFF
        self._pending: dict[int, _Pending] = {}
        self._answered: OrderedDict[tuple[int, int], _Answered] = OrderedDict()
        self._captures: list[list[m.Message]] = []
        self._stack: contextlib.AsyncExitStack | None = None
        self._receiver: asyncio.Task[None] | None = None
        self._failure: BaseException | None = None
        self._closed = False

    # -- lifetime -------------------------------------------------------------------------
    async def __aenter__(self) -> Self:
        if self._stack is not None:
            raise RuntimeError("HostSession is not re-entrant")
        stack = contextlib.AsyncExitStack()
        group = await stack.enter_async_context(asyncio.TaskGroup())
        self._stack = stack
        self._receiver = group.create_task(self._receive_loop(), name=f"session rx {self.link.url}")
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._closed = True
        self._fail_pending(SessionClosed("session closed"))
        if self._receiver is not None:
            self._receiver.cancel()
        stack, self._stack = self._stack, None
        if stack is not None:
            await stack.__aexit__(exc_type, exc, tb)

    @property
    def is_open(self) -> bool:
        """True while the session is entered and its link works."""
        return self._stack is not None and not self._closed and self._failure is None

    # -- sequence numbers -----------------------------------------------------------------
    def next_seq(self) -> int:
        """A fresh sequence number (u16, wraps), never one with a request in flight."""
        for _ in range(0x10000):
            self._seq = (self._seq + 1) & 0xFFFF
            if self._seq not in self._pending:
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

    # -- sending ----------------------------------------------------------------------------
    def _check_usable(self) -> None:
        if self._failure is not None:
            raise SessionClosed(f"link failed: {self._failure}") from self._failure
        if self._closed or self._stack is None:
            raise SessionClosed("session is not open (use `async with`)")

    async def send_raw(self, data: bytes) -> None:
        """Write arbitrary bytes (a whole frame, a fragment, noise) to the link."""
        self._check_usable()
        try:
            await self.link.send(data)
        except LinkError as exc:
            raise SessionClosed(f"send failed: {exc}") from exc

    async def send(self, message: m.Message) -> None:
        """Send one frame, expecting nothing back (e.g. a broadcast)."""
        await self.send_raw(encode(message))
        self.stats.sent += 1

    async def broadcast(self, body: m.Body) -> m.Message:
        """Send ``body`` to every tile (dst BROADCAST, never answered); returns the frame."""
        message = self.make(body, dst=BROADCAST)
        await self.send(message)
        return message

    async def keep_alive(self, period_s: float) -> None:
        """Broadcast Heartbeat every ``period_s`` seconds until cancelled.

        The tiles' watchdog (docs/protocol.md §8.2) trips after HEARTBEAT_TIMEOUT
        without one, so run this in the caller's TaskGroup for as long as the array
        must keep moving; §8.2 advises a period of at most timeout/3. Deadlines are
        absolute (no drift); a missed one is skipped, not burst.
        """
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        loop = asyncio.get_running_loop()
        due = loop.time()
        while True:
            await self.broadcast(m.Heartbeat())
            due += period_s
            now = loop.time()
            if due <= now:
                due = now + period_s
            await asyncio.sleep(due - now)

    def first_timeout_s(self, message: m.Message) -> float:
        """The first attempt's timeout for ``message``, seconds (see :class:`RetryPolicy`)."""
        if self.retry.first_timeout_s is not None:
            return self.retry.first_timeout_s
        hops = 0
        if self.root is not None and is_tile_address(message.dst):
            (r0, c0), (r1, c1) = tile_coord(self.root), tile_coord(message.dst)
            hops = abs(r1 - r0) + abs(c1 - c0)
        return ack_timeout_s(hops, len(encode(message)), _WORST_REPLY_BYTES, self.baud)

    async def exchange(self, message: m.Message, *, retransmit: bool = True) -> m.Message:
        """Send ``message`` and return its reply frame (Ack, Nack or typed reply).

        Retransmits per :attr:`retry` when ``retransmit``; otherwise waits one
        attempt's timeout. Raises :class:`ReplyTimeout`, :class:`SessionClosed`.
        ``message.seq`` must not be in flight already.

        If an attempt times out and meanwhile the destination answered with a
        reply to a *different* request (its duplicate cache holds this seq from
        an earlier session, so it did not execute ours, and a retransmission
        would fetch the same cached reply), the request is sent again under a
        fresh seq (at most three times; counted in :attr:`SessionStats.rekeyed`). The reply is then
        remembered under the original seq too, so :meth:`replies_to` finds it.
        """
        if message.dst == BROADCAST:
            raise ValueError("broadcasts are never answered: use send() or broadcast()")
        self._check_usable()
        if message.seq in self._pending:
            raise SessionError(f"seq {message.seq} already has a request in flight")
        loop = asyncio.get_running_loop()
        timeouts = self.retry.timeouts(self.first_timeout_s(message))
        if not retransmit:
            timeouts = timeouts[:1]
        started = loop.time()
        original = message
        attempts = 0
        for _ in range(_MAX_REKEYS + 1):
            try:
                reply = await self._attempts(message, timeouts)
            except _StaleReply:
                attempts += 1
                self.stats.rekeyed += 1
                message = _with_seq(message, self.next_seq())
                continue
            if message is not original:
                self._alias(original, reply)
            return reply
        raise ReplyTimeout(original, attempts, loop.time() - started)

    async def _attempts(self, message: m.Message, timeouts: tuple[float, ...]) -> m.Message:
        """Send ``message`` on the retry schedule; its reply. Raises
        :class:`ReplyTimeout` and (internal) :class:`_StaleReply`."""
        loop = asyncio.get_running_loop()
        future: asyncio.Future[m.Message] = loop.create_future()
        pending = _Pending(message.dst, message.type, future, body=message.body)
        self._pending[message.seq] = pending
        started = loop.time()
        frame = encode(message)
        attempts = 0
        try:
            for i, wait_s in enumerate(timeouts):
                if i:
                    if not message.flags & Flags.RETRANSMIT:
                        frame = encode(_with_flags(message, message.flags | Flags.RETRANSMIT))
                    self.stats.retransmissions += 1
                await self.send_raw(frame)
                self.stats.sent += 1
                attempts += 1
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(wait_s):
                        return await asyncio.shield(future)
                if pending.stale:
                    # Retransmitting this seq would only fetch the cached reply again.
                    raise _StaleReply(message)
            raise ReplyTimeout(message, attempts, loop.time() - started)
        finally:
            self._pending.pop(message.seq, None)
            if not future.done():
                future.cancel()

    def _alias(self, original: m.Message, reply: m.Message) -> None:
        entry = self._answered.get((reply.src, reply.seq))
        if entry is not None:
            self._answered[(original.dst, original.seq)] = entry

    async def exchange_frame(
        self, frame: bytes, *, seq: int, dst: int, request_type: int, wait_s: float
    ) -> m.Message | None:
        """Send hand-built ``frame`` once and return the reply matching (dst, seq, type).

        For frames :func:`~firmware_proto.codec.encode` cannot build (another
        version, an unknown type, a bad CRC): no retransmission; ``None`` if
        nothing answered within ``wait_s`` seconds.
        """
        self._check_usable()
        if seq in self._pending:
            raise SessionError(f"seq {seq} already has a request in flight")
        future: asyncio.Future[m.Message] = asyncio.get_running_loop().create_future()
        self._pending[seq] = _Pending(dst, request_type, future)
        try:
            await self.send_raw(frame)
            self.stats.sent += 1
            try:
                async with asyncio.timeout(wait_s):
                    return await asyncio.shield(future)
            except TimeoutError:
                return None
        finally:
            self._pending.pop(seq, None)
            if not future.done():
                future.cancel()

    def _request_message(self, body: m.Body, dst: int, ack: bool | None) -> m.Message:
        want_ack = body.TYPE not in TYPED_REPLY_REQUESTS if ack is None else ack
        return self.make(body, dst=dst, flags=Flags.ACK_REQUESTED if want_ack else Flags.NONE)

    async def request(
        self,
        body: m.Body,
        *,
        dst: int,
        ack: bool | None = None,
        retransmit: bool = True,
    ) -> m.Message:
        """Send ``body`` to ``dst`` and return the reply frame (a Nack is returned, not raised).

        ``ack`` sets ``Flags.ACK_REQUESTED``; by default it is set for commands whose
        reply would otherwise be nothing (Hold, Stop, ...), so every request is answered.
        """
        message = self._request_message(body, dst, ack)
        return await self.exchange(message, retransmit=retransmit)

    async def call(
        self,
        body: m.Body,
        *,
        dst: int,
        expect: type[B],
        retransmit: bool = True,
    ) -> B:
        """Send ``body`` and return the reply body of type ``expect``.

        Raises :class:`Nacked` (a Nack arrived and ``expect`` is not Nack),
        :class:`UnexpectedReply`, :class:`ReplyTimeout`, :class:`SessionClosed`.
        """
        message = self._request_message(body, dst, None)
        reply = await self.exchange(message, retransmit=retransmit)
        return expect_body(message, reply, expect)

    async def command(self, body: m.Body, *, dst: int, retransmit: bool = True) -> m.Ack:
        """Send a command with ACK_REQUESTED; return its Ack (raise :class:`Nacked` on a Nack)."""
        message = self._request_message(body, dst, True)
        reply = await self.exchange(message, retransmit=retransmit)
        return expect_body(message, reply, m.Ack)

    # -- observing --------------------------------------------------------------------------
    @contextlib.contextmanager
    def capture(self) -> Iterator[list[m.Message]]:
        """Record every frame received while the block runs (replies included)."""
        seen: list[m.Message] = []
        self._captures.append(seen)
        try:
            yield seen
        finally:
            self._captures.remove(seen)

    def replies_to(self, message: m.Message) -> int:
        """How many replies to ``message`` arrived so far (0 if it is not remembered)."""
        entry = self._answered.get((message.dst, message.seq))
        return entry.count if entry is not None else 0

    def drain_unsolicited(self) -> list[m.Message]:
        """Take every frame waiting in :attr:`unsolicited`."""
        out: list[m.Message] = []
        while True:
            try:
                out.append(self.unsolicited.get_nowait())
            except asyncio.QueueEmpty:
                return out

    # -- receiving --------------------------------------------------------------------------
    async def _receive_loop(self) -> None:
        link = self.link
        try:
            while True:
                chunk = await link.receive()
                for item in self.decoder.feed(chunk):
                    if isinstance(item, m.Message):
                        self._dispatch(item)
                    else:
                        self.protocol_errors.append(item)
        except LinkError as exc:
            # Not raised into the TaskGroup: that would cancel whichever task owns
            # the session at some unrelated await. Requests see it as SessionClosed.
            if not self._closed:
                self._failure = exc
                self._fail_pending(SessionClosed(f"link failed: {exc}"), cause=exc)

    def _fail_pending(self, error: SessionClosed, cause: BaseException | None = None) -> None:
        for pending in self._pending.values():
            if not pending.future.done():
                error_i = SessionClosed(str(error))
                error_i.__cause__ = cause
                pending.future.set_exception(error_i)
                # Mark retrieved: a request whose waiter is already gone must not warn.
                pending.future.exception()

    def _dispatch(self, message: m.Message) -> None:
        stats = self.stats
        stats.received += 1
        for seen in self._captures:
            seen.append(message)
        if message.src == self.address:
            stats.echoes += 1
            return
        if message.flags & Flags.RESPONSE:
            pending = self._pending.get(message.seq)
            if pending is not None and not pending.future.done():
                if pending.accepts(message):
                    pending.future.set_result(message)
                    stats.replies += 1
                    self._remember(message, pending)
                    return
                if pending.is_stale(message) and (message.src, message.seq) not in self._answered:
                    stats.stale_replies += 1
                    pending.stale = True
            answered = self._answered.get((message.src, message.seq))
            if answered is not None and _answers(message, answered.request_type):
                answered.count += 1
                stats.duplicate_replies += 1
                return
        stats.unsolicited += 1
        queue = self.unsolicited
        if queue.full():
            queue.get_nowait()
            stats.unsolicited_dropped += 1
        queue.put_nowait(message)

    def _remember(self, reply: m.Message, request: _Pending) -> None:
        key = (reply.src, reply.seq)
        answered = self._answered
        answered[key] = _Answered(request.request_type, request.dst)
        if request.dst != reply.src:
            # A LOCAL request is answered from the tile's own address; index it both ways
            # so replies_to(request) finds it.
            answered[(request.dst, reply.seq)] = answered[key]
        while len(answered) > _COMPLETED_MEMORY:
            answered.popitem(last=False)


def _answers(reply: m.Message, request_type: int) -> bool:
    body = reply.body
    if isinstance(body, (m.Ack, m.Nack)):
        return body.request_type == request_type
    return isinstance(body, REPLY_TYPES.get(request_type, ()))


def _with_seq(message: m.Message, seq: int) -> m.Message:
    """``message`` under another seq, as a first transmission (RETRANSMIT cleared)."""
    return m.Message(
        message.body,
        seq=seq,
        src=message.src,
        dst=message.dst,
        flags=message.flags & ~Flags.RETRANSMIT,
        hops=message.hops,
        hop_limit=message.hop_limit,
    )


def _with_flags(message: m.Message, flags: Flags) -> m.Message:
    return m.Message(
        message.body,
        seq=message.seq,
        src=message.src,
        dst=message.dst,
        flags=flags,
        hops=message.hops,
        hop_limit=message.hop_limit,
    )


def expect_body(request: m.Message, reply: m.Message, expect: type[B]) -> B:
    """``reply.body`` if it is an ``expect``; else raise Nacked or UnexpectedReply."""
    body = reply.body
    if isinstance(body, expect):
        return body
    if isinstance(body, m.Nack):
        raise Nacked(request, reply)
    raise UnexpectedReply(request, reply, (expect,))


@contextlib.asynccontextmanager
async def open_session(url: str, **options: Any) -> AsyncIterator[HostSession]:
    """Open the Link at ``url`` (:func:`firmware_proto.link.open_link`) and a session on it.

    ``options`` go to the link factory, except ``retry``, ``hop_limit``,
    ``address`` and ``first_seq`` which go to :class:`HostSession`. The link is closed on exit.
    """
    from firmware_proto.link.registry import open_link

    session_options = {
        k: options.pop(k) for k in ("retry", "hop_limit", "address", "first_seq") if k in options
    }
    link = await open_link(url, **options)
    try:
        async with HostSession(link, **session_options) as session:
            yield session
    finally:
        await link.close()
