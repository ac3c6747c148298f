"""The Link interface: one bidirectional byte stream carrying delimited frames.

A Link moves bytes, not messages: framing errors are judged by the sans-I/O
:class:`firmware_proto.Decoder`, which callers feed with what :meth:`Link.receive`
returns. This keeps one authority for errors and counters whatever the transport
(serial device, pseudo-terminal, ``socket://``, the simulator's ``sim://``).

Contract
--------
* :meth:`send` writes one whole encoded frame (delimiter included) and returns once
  the bytes are handed to the transport. Frames from concurrent senders are never
  interleaved.
* :meth:`receive` returns the next chunk of received bytes that ends with the
  0x00 delimiter — normally exactly one frame. If more than ``max_frame`` bytes
  arrive without a delimiter the accumulated bytes are returned as they are
  (no delimiter at the end), so the decoder sees and counts the oversized run;
  nothing is silently thrown away. Cancelling a pending ``receive`` loses no
  bytes: they are returned by the next call.
* :meth:`close` is idempotent. After it, ``send``/``receive`` raise
  :class:`LinkClosed`. If the transport fails underneath (device unplugged, peer
  closed), they raise :class:`LinkBroken` with the cause chained.
"""

from __future__ import annotations

import abc

from firmware_proto.constants import MAX_FRAME_WIRE_BYTES

__all__ = ["Link", "LinkBroken", "LinkClosed", "LinkError", "LinkUnavailable"]


class LinkError(Exception):
    """Base of every Link failure. ``url`` names the endpoint."""

    def __init__(self, url: str, message: str) -> None:
        self.url = url
        super().__init__(f"{url}: {message}")


class LinkUnavailable(LinkError):
    """The endpoint could not be opened (missing, busy, permission, bad URL)."""


class LinkClosed(LinkError):
    """Used after :meth:`Link.close` was called by this side."""


class LinkBroken(LinkError):
    """The transport failed underneath (peer closed, device gone); cause chained."""


class Link(abc.ABC):
    """A bidirectional frame-carrying byte stream. See the module docstring."""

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
