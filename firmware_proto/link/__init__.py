"""The Link layer (asyncio allowed here, never in the sans-I/O core)."""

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

__all__ = [
    "ENTRY_POINT_GROUP",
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
    "UnknownLinkScheme",
    "known_schemes",
    "open_link",
    "open_serial_link",
    "parse_serial_url",
    "register_scheme",
    "scheme_of",
    "split_realtime",
    "usb_serial_number_locator",
]
