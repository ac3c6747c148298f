"""The Link template: one ``receive`` and one closed/broken state for every byte transport.

A backend (serial device, socket, simulated cable …) subclasses :class:`TransportLink`
and supplies only what differs between transports — python-can's ``BusABC`` /
``_recv_internal`` split:

* ``_write(frame)`` — hand one whole frame to the transport, synchronously;
* ``_release()`` — close the transport, returning once its resource is free;

and reports what the transport does by calling

* ``_arrived(data)`` — bytes arrived (any split: the template cuts them into chunks);
* ``_lost(cause)`` — the transport failed underneath (EOF, EIO, device gone);
* optionally ``_pause_writing()`` / ``_resume_writing()`` (transmit back-pressure),
  and overriding ``_pause_reading()`` / ``_resume_reading()`` with
  :attr:`TransportLink.read_high_water` set (stop reading while nobody consumes).

The template implements the public :class:`~firmware_proto.link.base.Link` API over a
:class:`~firmware_proto.link.chunks.ChunkBuffer`, with trio's rule for resources:

* **you closed it** — after :meth:`close` every ``send``/``receive`` raises
  :class:`LinkClosed`, including a ``receive`` pending at the time; this wins over a
  failure that came before or after;
* **it broke underneath you** — after ``_lost(cause)`` they raise :class:`LinkBroken`
  chained to ``cause``; complete chunks that had arrived are still returned first, the
  unterminated tail is handed over once in :attr:`LinkBroken.pending`.

Why ``_write`` is synchronous: a frame handed over in one step can never interleave
with a concurrent sender's, and senders' frames leave in the order their ``send``
calls started — for every backend, not by each backend's care. A transport that
cannot take a frame at once queues it (as an asyncio transport does) and calls
``_pause_writing()``; ``send`` then waits until ``_resume_writing()`` or a failure.

Why cancellation loses nothing: taking a chunk from the buffer is one synchronous
step after the only suspension point (waiting for data), so a ``receive`` cancelled
at any moment leaves every byte for the next call.
"""

from __future__ import annotations

import abc
import asyncio

from firmware_proto.constants import MAX_FRAME_WIRE_BYTES
from firmware_proto.link.base import Link, LinkBroken, LinkClosed
from firmware_proto.link.chunks import ChunkBuffer

__all__ = ["TransportLink"]


class TransportLink(Link):
    """A :class:`Link` over one byte transport; subclass it (see the module docstring).

    ``url`` names the endpoint in every error; ``max_frame`` (bytes) bounds a chunk.
    """

    #: Receive flow control: once more than this many bytes are buffered unread the
    #: template calls :meth:`_pause_reading`, and :meth:`_resume_reading` when a
    #: ``receive`` brings the buffer down to :attr:`read_low_water`. None: never.
    read_high_water: int | None = None
    read_low_water: int = 0

    def __init__(self, url: str, *, max_frame: int = MAX_FRAME_WIRE_BYTES) -> None:
        self.url = url
        self.max_frame = max_frame
        self._chunks = ChunkBuffer(max_frame)
        self._data = asyncio.Event()
        self._writable = asyncio.Event()
        self._writable.set()
        self._closed = False
        # Not None once broken: what broke it (chained to every LinkBroken).
        self._cause: BaseException | None = None
        self._pending_reported = False
        self._reading_paused = False

    # -- what a backend supplies ---------------------------------------------------------
    @abc.abstractmethod
    def _write(self, frame: bytes) -> None:
        """Hand the whole ``frame`` to the transport now, without suspending.

        A failure is reported with :meth:`_lost` (``send`` then raises
        :class:`LinkBroken`), back-pressure with :meth:`_pause_writing`.
        """

    @abc.abstractmethod
    async def _release(self) -> None:
        """Close the transport; return once its resource (port, socket) is free.

        Called once, by the first :meth:`close`, after the link is marked closed.
        """

    def _pause_reading(self) -> None:
        """Stop taking bytes from the transport (see :attr:`read_high_water`)."""

    def _resume_reading(self) -> None:
        """Take bytes from the transport again."""

    # -- what a backend calls ------------------------------------------------------------
    def _arrived(self, data: bytes) -> bool:
        """Buffer bytes that arrived; False (the bytes are lost) if closed or broken."""
        if self._closed or self._cause is not None:
            return False
        chunks = self._chunks
        chunks.feed(data)
        self._data.set()
        high = self.read_high_water
        if high is not None and not self._reading_paused and len(chunks) > high:
            self._reading_paused = True
            self._pause_reading()
        return True

    def _lost(self, cause: BaseException | None, *, discard: bool = False) -> None:
        """The transport failed underneath; ``cause`` (None: plain EOF) is chained.

        The first verdict stands, and none is recorded after :meth:`close`.
        ``discard`` forgets what was buffered (a receiver that lost power).
        """
        if discard:
            self._chunks.clear()
        if self._closed or self._cause is not None:
            return
        self._cause = cause if cause is not None else EOFError("transport closed underneath")
        self._pending_reported = False
        self._data.set()
        self._writable.set()

    def _restored(self) -> None:
        """The same transport works again (a simulated node rebooted): not broken, empty."""
        self._cause = None
        self._pending_reported = False
        self._chunks.clear()

    def _pause_writing(self) -> None:
        """The transport's queue is full: ``send`` waits for :meth:`_resume_writing`."""
        self._writable.clear()

    def _resume_writing(self) -> None:
        """The transport's queue drained below its limit: waiting senders return."""
        self._writable.set()

    # -- the Link API ----------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return not self._closed and self._cause is None

    def _raise_if_unusable(self) -> None:
        if self._closed:
            raise LinkClosed(self.url, "link was closed")
        if self._cause is not None:
            raise LinkBroken(self.url, f"transport failed: {self._cause}") from self._cause

    async def send(self, frame: bytes) -> None:
        # Inline state tests: this is the hot path of every simulated tile.
        if self._closed or self._cause is not None:
            self._raise_if_unusable()
        self._write(frame)
        writable = self._writable
        if not writable.is_set():
            await writable.wait()
        if self._closed or self._cause is not None:
            self._raise_if_unusable()

    async def receive(self) -> bytes:
        chunks = self._chunks
        while True:
            if self._closed:
                raise LinkClosed(self.url, "link was closed")
            chunk = chunks.take()
            if chunk is not None:
                if self._reading_paused and len(chunks) <= self.read_low_water:
                    self._reading_paused = False
                    self._resume_reading()
                return chunk
            cause = self._cause
            if cause is not None:
                pending = b""
                if not self._pending_reported:
                    self._pending_reported = True
                    pending = chunks.take_pending()
                raise LinkBroken(self.url, f"transport failed: {cause}", pending=pending) from cause
            self._data.clear()
            await self._data.wait()

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._chunks.clear()
        self._data.set()
        self._writable.set()
        await self._release()
