"""The Link interface: one bidirectional byte stream carrying delimited frames.

A Link moves bytes, not messages: framing errors are judged by the sans-I/O
:class:`firmware_proto.Decoder`, which callers feed with what :meth:`Link.receive`
returns. This keeps one authority for errors and counters whatever the transport
(serial device, pseudo-terminal, ``socket://``, ``unix://``, the simulator's ``sim://``).

Contract
--------
* :meth:`send` writes one whole encoded frame (delimiter included) and returns once
  the bytes are handed to the transport. Frames from concurrent senders are never
  interleaved, and leave in the order their ``send`` calls started.
* :meth:`receive` returns the next chunk of received bytes that ends with the
  0x00 delimiter — normally exactly one frame. If more than ``max_frame`` bytes
  arrive without a delimiter the accumulated bytes are returned as they are
  (exactly ``max_frame`` bytes, no delimiter at the end), so the decoder sees and
  counts the oversized run; nothing is silently thrown away. Cancelling a pending
  ``receive`` loses no bytes: they are returned by the next call.
* :meth:`close` is idempotent. After it, ``send``/``receive`` raise
  :class:`LinkClosed`. If the transport fails underneath (device unplugged, peer
  closed), they raise :class:`LinkBroken` with the cause chained. Complete chunks
  that arrived before the failure are still returned first; an unterminated tail
  (a frame cut off by the failure) is not returned as a chunk — it would merge with
  the first frame after a reconnection — but handed over in
  :attr:`LinkBroken.pending`.

Who implements it
-----------------
A transport backend subclasses :class:`firmware_proto.link.transport.TransportLink`,
which implements this contract once (receive over the chunk buffer, the closed and
broken states); a backend supplies only write and release, and reports bytes-arrived
and lost. Wrappers that delegate to another Link (re-connection, the ``sim://``
array's host link) implement the four methods directly. Every backend runs the one
contract suite, :func:`firmware_proto.link.testing.check_link`.

Error tree
----------
::

    LinkError                    every Link failure; ``url`` names the endpoint
    ├── LinkUnavailable          could not be opened
    │   ├── PortNotFound         no such device / connection refused
    │   ├── PortBusy             another process holds it (exclusive open)
    │   ├── PortPermissionDenied the OS refused access (udev group, permissions)
    │   └── BadLinkURL           malformed URL; ``expected`` gives the form
    │       └── UnknownLinkScheme  no factory for the scheme; ``known`` lists them
    ├── LinkClosed               used after this side called close()
    └── LinkBroken               failed underneath (unplugged, peer closed); cause chained
"""

from __future__ import annotations

import abc

from firmware_proto.constants import MAX_FRAME_WIRE_BYTES

__all__ = [
    "BadLinkURL",
    "Link",
    "LinkBroken",
    "LinkClosed",
    "LinkError",
    "LinkUnavailable",
    "PortBusy",
    "PortNotFound",
    "PortPermissionDenied",
    "UnknownLinkScheme",
]


class LinkError(Exception):
    """Base of every Link failure. ``url`` names the endpoint."""

    def __init__(self, url: str, message: str) -> None:
        self.url = url
        super().__init__(f"{url}: {message}")


class LinkUnavailable(LinkError):
    """The endpoint could not be opened (missing, busy, permission, bad URL)."""


class PortNotFound(LinkUnavailable):
    """No device at the path (unplugged, wrong name) or nobody listening on the socket."""


class PortBusy(LinkUnavailable):
    """The port is held by another process (we open exclusively)."""


class PortPermissionDenied(LinkUnavailable):
    """The OS refused to open the device (e.g. user not in the ``dialout`` group)."""


class BadLinkURL(LinkUnavailable):
    """The URL is malformed. ``expected`` states the accepted form."""

    def __init__(self, url: str, message: str, *, expected: str) -> None:
        self.expected = expected
        super().__init__(url, f"{message}; expected {expected}")


class UnknownLinkScheme(BadLinkURL):
    """No factory is registered for the URL's scheme. ``known`` lists those that are."""

    def __init__(self, url: str, scheme: str, known: tuple[str, ...]) -> None:
        self.scheme = scheme
        self.known = known
        super().__init__(
            url,
            f"unknown link scheme {scheme!r}",
            expected="a device path or one of " + ", ".join(f"{k}://" for k in known),
        )


class LinkClosed(LinkError):
    """Used after :meth:`Link.close` was called by this side."""


class LinkBroken(LinkError):
    """The transport failed underneath (peer closed, device gone); cause chained.

    ``pending`` holds the bytes of an unterminated frame received before the failure.
    """

    def __init__(self, url: str, message: str, *, pending: bytes = b"") -> None:
        self.pending = pending
        super().__init__(url, message)


class Link(abc.ABC):
    """A bidirectional frame-carrying byte stream: the interface every user holds.

    See the module docstring for the contract; backends subclass
    :class:`~firmware_proto.link.transport.TransportLink` rather than this.
    """

    url: str
    max_frame: int = MAX_FRAME_WIRE_BYTES

    @abc.abstractmethod
    async def send(self, frame: bytes) -> None:
        """Write one encoded frame (ending in the 0x00 delimiter)."""

    @abc.abstractmethod
    async def receive(self) -> bytes:
        """Return the next delimited chunk (see the module docstring)."""

    @abc.abstractmethod
    async def close(self) -> None:
        """Close the link; idempotent."""

    @property
    @abc.abstractmethod
    def is_open(self) -> bool:
        """True until closed by this side or broken underneath."""

    async def __aenter__(self) -> Link:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.close()
