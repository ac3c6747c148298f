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
import importlib
import re
import urllib.parse
from dataclasses import dataclass
from types import ModuleType
from typing import Any, cast

import serial

from firmware_proto.constants import DEFAULT_BAUD, MAX_FRAME_WIRE_BYTES
from firmware_proto.link.asyncio_link import AsyncioLink, link_unavailable
from firmware_proto.link.base import BadLinkURL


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


class SerialLink(AsyncioLink):
    """A :class:`Link` over one pyserial-asyncio transport. Open with :func:`open_serial_link`.

    Everything but opening is :class:`~firmware_proto.link.asyncio_link.AsyncioLink`'s.
    """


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
    try:
        transport, _ = await _serial_asyncio.create_serial_connection(
            loop, link.protocol, target.pyserial_url, **kwargs
        )
    except (serial.SerialException, OSError) as exc:
        raise link_unavailable(url, exc) from exc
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
