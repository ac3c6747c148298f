"""A Link over pyserial-asyncio: device paths, pseudo-terminals and ``socket://host:port``.

URL forms
---------
* ``/dev/ttyACM0``, ``/dev/pts/7``, ``COM3`` — a device path (a pty slave works too).
* ``serial:///dev/ttyACM0?baud=115200`` — the same, explicitly; ``baud`` sets the UART
  rate (meaningless on native USB CDC such as a Teensy's USB port, and on ptys).
* ``socket://host:port`` — a raw TCP byte stream (e.g. ``ser2net``, or a bridge).

Device ports are opened exclusively (``flock``): a second opener — including another
program using pyserial's ``exclusive=True`` — gets :class:`PortBusy`. The lock is
advisory, so a program that ignores it (``cat``, ``screen``) is not kept out.

Uses the maintained fork ``serial_asyncio_fast`` when it is importable, else
``serial_asyncio``: both call our protocol with the bytes read, and end the transport
with ``connection_lost(exc)`` when the device reports an error (EIO on unplug).
"""

from __future__ import annotations

import asyncio
import errno
import importlib
import re
import socket
import urllib.parse
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any, cast

import serial

from firmware_proto.constants import DEFAULT_BAUD, MAX_FRAME_WIRE_BYTES
from firmware_proto.link.base import (
    BadLinkURL,
    Link,
    LinkBroken,
    LinkClosed,
    LinkUnavailable,
    PortBusy,
    PortNotFound,
    PortPermissionDenied,
)
from firmware_proto.link.chunks import ChunkBuffer


def _import_backend() -> ModuleType:
    try:
        return importlib.import_module("serial_asyncio_fast")
    except ImportError:  # pragma: no cover - the fork is a declared dependency
        return importlib.import_module("serial_asyncio")


_serial_asyncio = _import_backend()

__all__ = ["SerialLink", "SerialTarget", "open_serial_link", "parse_serial_url"]

#: Which pyserial-asyncio implementation is in use (``serial_asyncio_fast`` or ``serial_asyncio``).
BACKEND: str = _serial_asyncio.__name__

_SERIAL_FORM = "a device path, serial://PATH[?baud=N] or socket://HOST:PORT"
_SOCKET_FORM = "socket://HOST:PORT with PORT in 1..65535"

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


@dataclass(frozen=True)
class SerialTarget:
    """What a serial URL names: a pyserial URL plus the options parsed out of it."""

    pyserial_url: str
    is_socket: bool
    baudrate: int | None


def parse_serial_url(url: str) -> SerialTarget:
    """Parse a device path, ``serial://`` or ``socket://`` URL; raise :class:`BadLinkURL`."""
    if not url:
        raise BadLinkURL(url, "empty URL", expected=_SERIAL_FORM)
    if url.startswith("socket://"):
        parts = urllib.parse.urlsplit(url)
        try:
            port = parts.port
        except ValueError as exc:
            raise BadLinkURL(url, f"bad port ({exc})", expected=_SOCKET_FORM) from exc
        if not parts.hostname or port is None or not 0 < port < 65536:
            raise BadLinkURL(url, "missing host or port", expected=_SOCKET_FORM)
        if parts.query or parts.path not in ("", "/"):
            raise BadLinkURL(url, "socket URLs take no path or options", expected=_SOCKET_FORM)
        return SerialTarget(f"socket://{parts.hostname}:{port}", is_socket=True, baudrate=None)
    baudrate: int | None = None
    path = url
    if url.startswith("serial://"):
        path, _, query = url[len("serial://") :].partition("?")
        for key, values in urllib.parse.parse_qs(query, keep_blank_values=True).items():
            if key != "baud" or len(values) != 1 or not re.fullmatch(r"[1-9][0-9]*", values[0]):
                raise BadLinkURL(url, f"bad option {key}={values}", expected=_SERIAL_FORM)
            baudrate = int(values[0])
    elif "://" in url:
        raise BadLinkURL(url, "not a serial URL", expected=_SERIAL_FORM)
    if not path:
        raise BadLinkURL(url, "no device path", expected=_SERIAL_FORM)
    return SerialTarget(path, is_socket=False, baudrate=baudrate)


class _Protocol(asyncio.Protocol):
    """Hands transport callbacks to the owning :class:`SerialLink`."""

    def __init__(self, link: SerialLink) -> None:
        self._link = link

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._link._transport = cast(asyncio.Transport, transport)

    def data_received(self, data: bytes) -> None:
        self._link._on_data(data)

    def eof_received(self) -> bool:
        # A socket peer closed its side: treat as broken (returning False closes ours).
        self._link._on_lost(EOFError("peer closed the connection"))
        return False

    def connection_lost(self, exc: Exception | None) -> None:
        self._link._on_lost(exc)
        self._link._lost.set()

    def pause_writing(self) -> None:
        self._link._writable.clear()

    def resume_writing(self) -> None:
        self._link._writable.set()


class SerialLink(Link):
    """A :class:`Link` over one pyserial-asyncio transport. Open with :func:`open_serial_link`."""

    def __init__(self, url: str, *, max_frame: int = MAX_FRAME_WIRE_BYTES) -> None:
        self.url = url
        self.max_frame = max_frame
        self._chunks = ChunkBuffer(max_frame)
        self._transport: asyncio.Transport | None = None
        self._data = asyncio.Event()
        self._writable = asyncio.Event()
        self._writable.set()
        self._lost = asyncio.Event()
        self._closed = False
        self._broken = False
        self._cause: BaseException | None = None
        self._pending_reported = False
        self._reading_paused = False

    # -- transport callbacks ---------------------------------------------------------
    def _on_data(self, data: bytes) -> None:
        self._chunks.feed(data)
        self._data.set()
        if len(self._chunks) > _READ_HIGH_WATER and self._transport is not None:
            self._transport.pause_reading()
            self._reading_paused = True

    def _on_lost(self, exc: BaseException | None) -> None:
        if not self._closed and not self._broken:
            self._broken = True
            self._cause = exc if exc is not None else EOFError("transport closed underneath")
        self._data.set()
        self._writable.set()

    def _protocol(self) -> _Protocol:
        return _Protocol(self)

    # -- Link API ----------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return not self._closed and not self._broken

    def _raise_if_unusable(self) -> None:
        if self._closed:
            raise LinkClosed(self.url, "link was closed")
        if self._broken:
            raise LinkBroken(self.url, f"transport failed: {self._cause}") from self._cause

    async def send(self, frame: bytes) -> None:
        self._raise_if_unusable()
        transport = self._transport
        assert transport is not None
        if transport.is_closing():
            # The transport failed but has not told us yet (its close runs in a thread):
            # writes would be silently ignored, so wait for the verdict and report it.
            await self._await_lost()
            self._raise_if_unusable()
        # One write call per frame: the transport queues it whole, so concurrent
        # senders can never interleave bytes.
        transport.write(frame)
        if transport.is_closing():
            # The write itself failed (EIO on an unplugged device): the frame is lost.
            await self._await_lost()
            self._raise_if_unusable()
        if not self._writable.is_set():
            await self._writable.wait()
            self._raise_if_unusable()

    async def receive(self) -> bytes:
        while True:
            if self._closed:
                raise LinkClosed(self.url, "link was closed")
            chunk = self._chunks.take()
            if chunk is not None:
                if self._reading_paused and len(self._chunks) < _READ_LOW_WATER:
                    self._reading_paused = False
                    if self._transport is not None and not self._transport.is_closing():
                        self._transport.resume_reading()
                return chunk
            if self._broken:
                pending = b""
                if not self._pending_reported:
                    self._pending_reported = True
                    pending = self._chunks.take_pending()
                raise LinkBroken(
                    self.url, f"transport failed: {self._cause}", pending=pending
                ) from self._cause
            self._data.clear()
            await self._data.wait()

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._data.set()
        self._writable.set()
        transport = self._transport
        if transport is None:
            return
        if not transport.is_closing():
            transport.close()
        try:
            # Returning only once the port is released lets a caller re-open it at once.
            await self._await_lost()
        except asyncio.CancelledError:
            transport.abort()
            raise
        if not self._lost.is_set():
            transport.abort()

    async def _await_lost(self) -> None:
        """Wait for ``connection_lost``, at most :data:`_LOST_GRACE` s.

        The bound guards against a transport that ends without calling it (reported for
        pyserial-asyncio on some USB unplugs); then we treat the transport as failed.
        """
        try:
            async with asyncio.timeout(_LOST_GRACE):
                await self._lost.wait()
        except TimeoutError:
            self._on_lost(ConnectionError("transport closed without reporting why"))


def _root_os_error(exc: BaseException) -> BaseException:
    """The first exception in the cause chain that carries an errno (pyserial often wraps)."""
    seen: BaseException | None = exc
    while seen is not None:
        if getattr(seen, "errno", None) is not None:
            return seen
        seen = seen.__cause__ or seen.__context__
    return exc


def _unavailable(url: str, exc: BaseException) -> LinkUnavailable:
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


async def open_serial_link(
    url: str,
    *,
    baudrate: int | None = None,
    exclusive: bool = True,
    max_frame: int = MAX_FRAME_WIRE_BYTES,
) -> SerialLink:
    """Open a device path, ``serial://`` or ``socket://`` URL as a :class:`SerialLink`.

    ``baudrate`` (bit/s, 8N1) overrides the URL's ``baud`` option; the default is
    :data:`firmware_proto.constants.DEFAULT_BAUD`. Raises :class:`PortNotFound`,
    :class:`PortBusy`, :class:`PortPermissionDenied`, :class:`BadLinkURL` or
    :class:`LinkUnavailable` (cause chained).
    """
    target = parse_serial_url(url)
    loop = asyncio.get_running_loop()
    link = SerialLink(url, max_frame=max_frame)
    kwargs: dict[str, Any] = {}
    if not target.is_socket:
        kwargs["baudrate"] = baudrate or target.baudrate or DEFAULT_BAUD
        kwargs["exclusive"] = exclusive
    factory = cast(Callable[[], asyncio.Protocol], link._protocol)
    try:
        transport, _ = await _serial_asyncio.create_serial_connection(
            loop, factory, target.pyserial_url, **kwargs
        )
    except (serial.SerialException, OSError) as exc:
        raise _unavailable(url, exc) from exc
    except ValueError as exc:
        raise BadLinkURL(url, str(exc), expected=_SERIAL_FORM) from exc
    _unregister_writer_when_drained(transport)
    link._transport = cast(asyncio.Transport, transport)
    return link


def _unregister_writer_when_drained(transport: Any) -> None:
    """Work around serial_asyncio_fast 0.16: after a write the kernel took only in part,
    its ``_write_ready`` drains the rest but leaves the writer registered, so the loop
    calls it again on every iteration with an empty buffer — an AssertionError traceback
    each time and a busy loop (home-assistant-libs/pyserial-asyncio-fast PR #36, open).
    Seen on a pty whose reader (a loaded ``tilenet sim serve``) falls behind."""
    write_ready = getattr(type(transport), "_write_ready", None)
    if BACKEND != "serial_asyncio_fast" or write_ready is None:
        return

    def guarded() -> None:
        if transport._write_buffer:
            write_ready(transport)
        else:
            transport._remove_writer()

    transport._write_ready = guarded
