"""Host-side request/response session over one Link: a thin asyncio driver.

:class:`HostSession` moves the frames of the I/O-free
:class:`~firmware_proto.exchange.HostExchange` (matching, retries, stale and
duplicate replies, seqs: read its rules there) over a
:class:`~firmware_proto.link.Link` and sleeps until its loop-time deadlines, so
it runs unchanged in virtual time. One receive task (owned by the session's
TaskGroup) reads the link; any number of tasks may exchange concurrently. No
timeout parameters below the retry policy: wrap a call in ``asyncio.timeout()``.
Frames that answer no pending request go to the bounded queue
:attr:`~HostSession.unsolicited` (oldest dropped, counted). A link failure fails
every pending and later request with :class:`SessionClosed` (cause chained).

Example::

    async with open_session("/dev/ttyACM0") as session:
        pong = await session.call(Ping(7), dst=LOCAL, expect=Pong)
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import deque
from collections.abc import AsyncIterator, Iterator
from typing import Any, Self, TypeVar

from firmware_proto import messages as m
from firmware_proto.addresses import BROADCAST, HOST
from firmware_proto.codec import Decoder, encode
from firmware_proto.contract import request_flags
from firmware_proto.errors import ProtocolError
from firmware_proto.exchange import (
    GiveUp,
    HostExchange,
    Matched,
    Nacked,
    ReplyTimeout,
    RetryPolicy,
    SessionClosed,
    SessionError,
    SessionStats,
    Stale,
    UnexpectedReply,
    Unsolicited,
    expect_body,
)
from firmware_proto.header import DEFAULT_HOP_LIMIT, Flags
from firmware_proto.link.base import Link, LinkError
from firmware_proto.timing import next_beat_s

__all__ = [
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


class HostSession:
    """Requests and replies over one Link (module docstring); the link is not owned.

    ``address``, ``retry``, ``hop_limit``, ``first_seq`` configure :attr:`core`, the
    :class:`~firmware_proto.exchange.HostExchange` (``first_seq`` None draws a
    random start, docs/protocol.md §11 rule 4: pass an int only in tests).
    Requests carry :func:`~firmware_proto.contract.request_flags` unless told.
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
        self.core = HostExchange(
            address=address, retry=retry, hop_limit=hop_limit, first_seq=first_seq
        )
        #: What the exchange counted (frames sent, replies, stale, duplicates...).
        self.stats: SessionStats = self.core.stats
        self.decoder = Decoder()
        #: The last protocol errors the decoder returned (newest last).
        self.protocol_errors: deque[ProtocolError] = deque(maxlen=64)
        #: Frames that answered no pending request, oldest first.
        self.unsolicited: asyncio.Queue[m.Message] = asyncio.Queue(unsolicited_capacity)
        self._waiters: dict[int, asyncio.Future[m.Message]] = {}
        self._captures: list[list[m.Message]] = []
        self._stack: contextlib.AsyncExitStack | None = None
        self._receiver: asyncio.Task[None] | None = None
        self._failure: BaseException | None = None
        self._closed = False

    # -- configuration (the exchange's) -----------------------------------------------------
    @property
    def address(self) -> int:
        """Source address of our frames (HOST)."""
        return self.core.address

    @property
    def root(self) -> int | None:
        """Address of the tile the USB cable is attached to, once known (settable)."""
        return self.core.root

    @root.setter
    def root(self, address: int | None) -> None:
        self.core.root = address

    @property
    def baud(self) -> float:
        """Link baud rate assumed for the first timeout, bit/s (settable)."""
        return self.core.baud

    @baud.setter
    def baud(self, baud: float) -> None:
        self.core.baud = baud

    # -- lifetime ---------------------------------------------------------------------------
    async def __aenter__(self) -> Self:
        if self._stack is not None:
            raise RuntimeError("HostSession is not re-entrant")
        stack = contextlib.AsyncExitStack()
        group = await stack.enter_async_context(asyncio.TaskGroup())
        self._stack = stack
        self._receiver = group.create_task(self._receive_loop(), name=f"session rx {self.link.url}")
        return self

    async def __aexit__(self, *exc_info: Any) -> None:
        self._closed = True
        self._fail_waiters(SessionClosed("session closed"))
        if self._receiver is not None:
            self._receiver.cancel()
        stack, self._stack = self._stack, None
        if stack is not None:
            # The body's own exception is not handed to the TaskGroup: it would come
            # out wrapped in an ExceptionGroup, and callers catch typed errors
            # (EndpointSetupError, Nacked, ...). It propagates as it is when we return.
            await stack.__aexit__(None, None, None)

    @property
    def is_open(self) -> bool:
        """True while the session is entered and its link works."""
        return self._stack is not None and not self._closed and self._failure is None

    def _check_usable(self) -> None:
        if self._failure is not None:
            raise SessionClosed(f"link failed: {self._failure}") from self._failure
        if self._closed or self._stack is None:
            raise SessionClosed("session is not open (use `async with`)")

    # -- sending ----------------------------------------------------------------------------
    def new_epoch(self) -> int:
        """A fresh enumeration epoch for the next Enumerate (``HostExchange.new_epoch``)."""
        return self.core.new_epoch()

    def next_seq(self) -> int:
        """A fresh sequence number (u16, wraps), never one with a request in flight."""
        return self.core.next_seq()

    def make(
        self, body: m.Body, *, dst: int, flags: Flags = Flags.NONE, seq: int | None = None
    ) -> m.Message:
        """A request frame from us (fresh ``seq`` unless given)."""
        return self.core.make(body, dst=dst, flags=flags, seq=seq)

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
        """Send ``body`` to every tile (never answered); returns the frame.

        Only types whose contract allows it (``CONTRACT.broadcast``: Hold, Commit,
        Stop, EmergencyStop, Resume, Heartbeat); others raise ValueError.
        """
        if not body.CONTRACT.broadcast:
            raise ValueError(f"{type(body).__name__} is not a broadcast request (its CONTRACT)")
        message = self.make(body, dst=BROADCAST)
        await self.send(message)
        return message

    async def keep_alive(self, period_s: float) -> None:
        """Broadcast Heartbeat every ``period_s`` seconds until cancelled: the heartbeat loop.

        Run it in the caller's TaskGroup for as long as the array must keep
        moving (the tiles' watchdog trips after HEARTBEAT_TIMEOUT without one;
        §8.2 advises a period of at most timeout/3). Beats are due on a fixed
        loop-time grid from the first; a late wake-up sends one beat and skips
        the deadlines already past (:func:`~firmware_proto.timing.next_beat_s`):
        never a burst of catch-up beats, never drift.
        """
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0 s, got {period_s}")
        loop = asyncio.get_running_loop()
        first = due = loop.time()
        while True:
            await self.broadcast(m.Heartbeat())
            # Strictly after this beat's own deadline too: a clock read a hair
            # before it (rounding) must not schedule the same beat twice.
            due = next_beat_s(first, period_s, max(loop.time(), due))
            await asyncio.sleep(due - loop.time())

    # -- exchanging -------------------------------------------------------------------------
    async def exchange(self, message: m.Message, *, retransmit: bool = True) -> m.Message:
        """Send ``message`` and return its reply frame (Ack, Nack or typed reply).

        Retransmits per :attr:`retry` when ``retransmit``; otherwise waits one
        attempt's timeout. A request answered only from a tile's duplicate cache
        is resent under a fresh seq (:mod:`firmware_proto.exchange`); the reply is
        then remembered under the original seq too, for :meth:`replies_to`.
        Raises :class:`ReplyTimeout`, :class:`SessionClosed`, SessionError if
        ``message.seq`` is in flight already, ValueError for a broadcast.
        """
        self._check_usable()
        loop = asyncio.get_running_loop()
        frame, deadline = self.core.start(message, loop.time(), retransmit=retransmit)
        reply = await self._await_reply(message.seq, frame, deadline)
        assert reply is not None, "a Message exchange gives up with a ReplyTimeout"
        return reply

    async def exchange_frame(
        self, frame: bytes, *, seq: int, dst: int, request_type: int, wait_s: float
    ) -> m.Message | None:
        """Send hand-built ``frame`` once and return the reply matching (dst, seq, type).

        For frames :func:`~firmware_proto.codec.encode` cannot build (another
        version, an unknown type, a bad CRC): no retransmission; ``None`` if
        nothing answered within ``wait_s`` seconds.
        """
        self._check_usable()
        now = asyncio.get_running_loop().time()
        deadline = self.core.start_frame(
            seq=seq, dst=dst, request_type=request_type, now=now, wait_s=wait_s
        )
        return await self._await_reply(seq, frame, deadline)

    async def _await_reply(self, key: int, frame: bytes, deadline: float) -> m.Message | None:
        """Send ``frame``, then resend on the exchange's word until a reply or it gives up."""
        loop = asyncio.get_running_loop()
        waiter = self._waiters[key] = loop.create_future()
        try:
            while True:
                await self.send_raw(frame)
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout_at(deadline):
                        return await asyncio.shield(waiter)
                if waiter.done():  # matched as the deadline fired
                    reply: m.Message = waiter.result()
                    return reply
                step = self.core.on_deadline(key, loop.time())
                if isinstance(step, GiveUp):
                    if step.error is None:
                        return None
                    raise step.error
                frame, deadline = step.frame, step.deadline
        finally:
            self._waiters.pop(key, None)
            self.core.finish(key)
            if not waiter.done():
                waiter.cancel()

    def _request_message(self, body: m.Body, dst: int, ack: bool | None) -> m.Message:
        if ack is None:
            return self.make(body, dst=dst, flags=request_flags(body))
        return self.make(body, dst=dst, flags=Flags.ACK_REQUESTED if ack else Flags.NONE)

    async def request(
        self, body: m.Body, *, dst: int, ack: bool | None = None, retransmit: bool = True
    ) -> m.Message:
        """Send ``body`` to ``dst`` and return the reply frame (a Nack is returned, not raised).

        ``ack`` sets ``Flags.ACK_REQUESTED``; by default it is set on every request
        but a query (:func:`~firmware_proto.contract.request_flags`), so each is answered.
        """
        message = self._request_message(body, dst, ack)
        return await self.exchange(message, retransmit=retransmit)

    async def call(self, body: m.Body, *, dst: int, expect: type[B], retransmit: bool = True) -> B:
        """Send ``body`` and return the reply body of type ``expect``.

        Raises :class:`Nacked` (a Nack arrived and ``expect`` is not Nack),
        :class:`UnexpectedReply`, :class:`ReplyTimeout`, :class:`SessionClosed`.
        """
        message = self._request_message(body, dst, None)
        return expect_body(message, await self.exchange(message, retransmit=retransmit), expect)

    async def command(self, body: m.Body, *, dst: int, retransmit: bool = True) -> m.Ack:
        """Send a command with ACK_REQUESTED; return its Ack (raise :class:`Nacked` on a Nack)."""
        message = self._request_message(body, dst, True)
        return expect_body(message, await self.exchange(message, retransmit=retransmit), m.Ack)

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
        return self.core.replies_to(message)

    def drain_unsolicited(self) -> list[m.Message]:
        """Take every frame waiting in :attr:`unsolicited`."""
        out: list[m.Message] = []
        while not self.unsolicited.empty():
            out.append(self.unsolicited.get_nowait())
        return out

    # -- receiving --------------------------------------------------------------------------
    async def _receive_loop(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            while True:
                for item in self.decoder.feed(await self.link.receive()):
                    if isinstance(item, m.Message):
                        self._deliver(item, loop.time())
                    else:
                        self.protocol_errors.append(item)
        except LinkError as exc:
            # Not raised into the TaskGroup: that would cancel whichever task owns
            # the session at some unrelated await. Requests see it as SessionClosed.
            if not self._closed:
                self._failure = exc
                self._fail_waiters(SessionClosed(f"link failed: {exc}"), cause=exc)

    def _deliver(self, message: m.Message, now: float) -> None:
        for seen in self._captures:
            seen.append(message)
        event = self.core.on_frame(message, now)
        if isinstance(event, Matched):
            waiter = self._waiters.get(event.key)
            if waiter is not None and not waiter.done():
                waiter.set_result(event.reply)
        elif isinstance(event, Stale | Unsolicited):
            queue = self.unsolicited
            if queue.full():
                queue.get_nowait()
                self.stats.unsolicited_dropped += 1
            queue.put_nowait(event.message)

    def _fail_waiters(self, error: SessionClosed, cause: BaseException | None = None) -> None:
        for waiter in self._waiters.values():
            if not waiter.done():
                failure = SessionClosed(str(error))
                failure.__cause__ = cause
                waiter.set_exception(failure)
                waiter.exception()  # retrieved: a waiter whose caller is gone must not warn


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
