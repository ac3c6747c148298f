"""A :class:`TransportLink` over an ``asyncio.Transport`` (serial ports, sockets).

Every OS transport we use — pyserial-asyncio's serial transport, the event loop's TCP
and Unix-domain socket transports — speaks ``asyncio.Protocol``. :class:`AsyncioLink`
is that protocol's other side: the transport's callbacks become the template's
``_arrived`` / ``_lost`` / ``_pause_writing`` / ``_resume_writing``, and the template's
``_write`` / ``_release`` / read flow control become transport calls. A backend then
only opens its transport with :meth:`AsyncioLink.protocol` as the protocol factory.

:func:`link_unavailable` maps an ``OSError`` raised while opening to the
:class:`~firmware_proto.link.base.LinkUnavailable` subclass that names it.
"""

from __future__ import annotations

import asyncio
import errno
import socket
from typing import cast

from firmware_proto.constants import MAX_FRAME_WIRE_BYTES
from firmware_proto.link.base import (
    LinkUnavailable,
    PortBusy,
    PortNotFound,
    PortPermissionDenied,
)
from firmware_proto.link.transport import TransportLink

__all__ = ["AsyncioLink", "link_unavailable"]

# Receive buffer bounds: stop reading from the OS when nobody consumes, so the kernel
# (and, for a real UART, the device) applies its own overflow behaviour instead of us
# growing without limit.
_READ_HIGH_WATER = 64 * 1024
_READ_LOW_WATER = 16 * 1024

# Seconds to wait for a closing transport's connection_lost before giving up on it.
_LOST_GRACE = 2.0

_NOT_FOUND = {errno.ENOENT, errno.ENODEV, errno.ENXIO}
_BUSY = {errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK}
_DENIED = {errno.EACCES, errno.EPERM}


class _Protocol(asyncio.Protocol):
    """Hands transport callbacks to the owning :class:`AsyncioLink`."""

    def __init__(self, link: AsyncioLink) -> None:
        self._link = link

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._link._transport = cast(asyncio.Transport, transport)

    def data_received(self, data: bytes) -> None:
        self._link._arrived(data)

    def eof_received(self) -> bool:
        # A socket peer closed its side: treat as broken (returning False closes ours).
        self._link._lost(EOFError("peer closed the connection"))
        return False

    def connection_lost(self, exc: Exception | None) -> None:
        self._link._connection_lost(exc)

    def pause_writing(self) -> None:
        self._link._pause_writing()

    def resume_writing(self) -> None:
        self._link._resume_writing()


class AsyncioLink(TransportLink):
    """A :class:`TransportLink` whose transport is an ``asyncio.Transport``.

    Open the transport with :meth:`protocol` as its protocol factory; the link takes
    the transport from ``connection_made`` (or assign ``_transport`` once it is open).
    """

    read_high_water = _READ_HIGH_WATER
    read_low_water = _READ_LOW_WATER

    def __init__(self, url: str, *, max_frame: int = MAX_FRAME_WIRE_BYTES) -> None:
        super().__init__(url, max_frame=max_frame)
        self._transport: asyncio.Transport | None = None
        self._gone = asyncio.Event()
        self._verdict_timer: asyncio.TimerHandle | None = None

    def protocol(self) -> asyncio.Protocol:
        """A new protocol feeding this link (pass as the transport's protocol factory)."""
        return _Protocol(self)

    def _connection_lost(self, exc: BaseException | None) -> None:
        self._lost(exc)
        self._gone.set()
        if self._verdict_timer is not None:
            self._verdict_timer.cancel()
            self._verdict_timer = None

    def _write(self, frame: bytes) -> None:
        transport = self._transport
        assert transport is not None, "AsyncioLink used before its transport was opened"
        if not transport.is_closing():
            # One write call per frame: the transport queues it whole.
            transport.write(frame)
        if transport.is_closing():
            # The transport failed (EIO on an unplugged device) or is failing but has
            # not said why yet (pyserial-asyncio closes in a task): the frame is lost.
            self._await_verdict()

    def _await_verdict(self) -> None:
        """Hold senders until ``connection_lost`` reports why, at most :data:`_LOST_GRACE` s.

        The bound guards against a transport that ends without calling it (reported for
        pyserial-asyncio on some USB unplugs); then we treat the transport as failed.
        """
        if self._verdict_timer is not None or self._gone.is_set():
            return
        self._pause_writing()
        self._verdict_timer = asyncio.get_running_loop().call_later(
            _LOST_GRACE, self._lost, ConnectionError("transport closed without reporting why")
        )

    def _pause_reading(self) -> None:
        if self._transport is not None and not self._transport.is_closing():
            self._transport.pause_reading()

    def _resume_reading(self) -> None:
        if self._transport is not None and not self._transport.is_closing():
            self._transport.resume_reading()

    async def _release(self) -> None:
        if self._verdict_timer is not None:
            self._verdict_timer.cancel()
            self._verdict_timer = None
        transport = self._transport
        if transport is None:
            return
        if not transport.is_closing():
            transport.close()
        try:
            # Returning only once the port is released lets a caller re-open it at once.
            async with asyncio.timeout(_LOST_GRACE):
                await self._gone.wait()
        except TimeoutError:
            transport.abort()
        except asyncio.CancelledError:
            transport.abort()
            raise


def _root_os_error(exc: BaseException) -> BaseException:
    """The first exception in the cause chain that carries an errno (pyserial often wraps)."""
    seen: BaseException | None = exc
    while seen is not None:
        if getattr(seen, "errno", None) is not None:
            return seen
        seen = seen.__cause__ or seen.__context__
    return exc


def link_unavailable(url: str, exc: BaseException) -> LinkUnavailable:
    """The :class:`LinkUnavailable` subclass for an error raised while opening ``url``."""
    text = str(exc)
    root = _root_os_error(exc)
    code = getattr(root, "errno", None)
    if isinstance(root, ConnectionRefusedError) or code in _NOT_FOUND:
        return PortNotFound(url, f"no such port ({text})")
    if isinstance(root, socket.gaierror):
        return PortNotFound(url, f"unknown host ({text})")
    if code in _BUSY or "exclusively lock" in text:
        return PortBusy(url, f"port is in use by another process ({text})")
    if code in _DENIED:
        return PortPermissionDenied(
            url, f"permission denied ({text}); is the user in the device's group (dialout)?"
        )
    if "Inappropriate ioctl" in text:
        return LinkUnavailable(url, f"not a serial port or pty ({text})")
    return LinkUnavailable(url, f"could not open ({text})")
