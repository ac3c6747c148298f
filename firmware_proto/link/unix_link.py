"""A Link over a Unix-domain stream socket: ``unix:///run/tilenet/tile.sock``.

Why this transport: a tile firmware built to run on the host (the C firmware's host
build) or a simulator in another process must offer the coordinator a byte stream.
A pty works, but its owner cannot tell when a client leaves (it must hold the slave
open to survive reconnects, so it never sees the hang-up) and has only the pty's
permissions. A Unix-domain socket has a filesystem name with ordinary permissions,
one connection per client, and a clean EOF when either side goes away — so
:class:`LinkBroken` and ``reconnect=True`` behave as for a USB device that is
unplugged and comes back — without a TCP port to pick or expose on the network. The
bytes are the same 0x00-delimited frames as on USB CDC; only opening differs, so the
class is :class:`~firmware_proto.link.asyncio_link.AsyncioLink` unchanged.

URL form: ``unix://PATH`` — an absolute (``unix:///tmp/t.sock``) or relative
(``unix://t.sock``) path of a listening ``SOCK_STREAM`` socket, or ``unix://@NAME`` for
a name in Linux's abstract namespace (no file to leave behind); no query options.
A path with nobody listening, or no file, raises :class:`PortNotFound`.
"""

from __future__ import annotations

import asyncio

from firmware_proto.constants import MAX_FRAME_WIRE_BYTES
from firmware_proto.link.asyncio_link import AsyncioLink, link_unavailable
from firmware_proto.link.base import BadLinkURL

__all__ = ["UnixLink", "open_unix_link", "parse_unix_url"]

_UNIX_FORM = (
    "unix://PATH (or unix://@NAME, abstract) of a listening Unix-domain stream socket,"
    " e.g. unix:///tmp/tile.sock"
)


class UnixLink(AsyncioLink):
    """A :class:`Link` over a Unix-domain stream socket. Open with :func:`open_unix_link`."""


def parse_unix_url(url: str) -> str:
    """The socket address ``url`` names (abstract: NUL first); raise :class:`BadLinkURL`."""
    if not url.lower().startswith("unix://"):
        raise BadLinkURL(url, "not a unix:// URL", expected=_UNIX_FORM)
    path = url[len("unix://") :]
    if not path or "?" in path or "#" in path or "\x00" in path:
        raise BadLinkURL(url, "no socket path, or options given", expected=_UNIX_FORM)
    return "\x00" + path[1:] if path.startswith("@") else path


async def open_unix_link(url: str, *, max_frame: int = MAX_FRAME_WIRE_BYTES) -> UnixLink:
    """Connect to the socket ``url`` names; raise a :class:`LinkUnavailable` subclass."""
    path = parse_unix_url(url)
    link = UnixLink(url, max_frame=max_frame)
    try:
        await asyncio.get_running_loop().create_unix_connection(link.protocol, path)
    except OSError as exc:
        raise link_unavailable(url, exc) from exc
    return link
