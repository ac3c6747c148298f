"""The Link layer (asyncio allowed here, never in the sans-I/O core).

:class:`Link` is the interface every user holds; :class:`TransportLink` is the template
a backend subclasses (it supplies write / release and reports bytes-arrived / lost);
:mod:`firmware_proto.link.testing` is the contract suite every backend runs.
"""

from firmware_proto.link.asyncio_link import AsyncioLink
from firmware_proto.link.base import (
    BadLinkURL,
    Link,
    LinkBroken,
    LinkClosed,
    LinkError,
    LinkUnavailable,
    PortBusy,
    PortNotFound,
    PortPermissionDenied,
    UnknownLinkScheme,
)
from firmware_proto.link.chunks import ChunkBuffer
from firmware_proto.link.reconnect import Backoff, ReconnectingLink, usb_serial_number_locator
from firmware_proto.link.registry import (
    ENTRY_POINT_GROUP,
    LinkFactory,
    known_schemes,
    open_link,
    register_scheme,
    scheme_of,
    split_realtime,
)
from firmware_proto.link.serial_link import SerialLink, open_serial_link, parse_serial_url
from firmware_proto.link.transport import TransportLink
from firmware_proto.link.unix_link import UnixLink, open_unix_link, parse_unix_url

__all__ = [
    "ENTRY_POINT_GROUP",
    "AsyncioLink",
    "Backoff",
    "BadLinkURL",
    "ChunkBuffer",
    "Link",
    "LinkBroken",
    "LinkClosed",
    "LinkError",
    "LinkFactory",
    "LinkUnavailable",
    "PortBusy",
    "PortNotFound",
    "PortPermissionDenied",
    "ReconnectingLink",
    "SerialLink",
    "TransportLink",
    "UnixLink",
    "UnknownLinkScheme",
    "known_schemes",
    "open_link",
    "open_serial_link",
    "open_unix_link",
    "parse_serial_url",
    "parse_unix_url",
    "register_scheme",
    "scheme_of",
    "split_realtime",
    "usb_serial_number_locator",
]
