"""A Link that re-opens its port when the device disappears and comes back.

Semantics
---------
* Opening fails fast: if the port is not there at first, :meth:`ReconnectingLink.open`
  raises the underlying :class:`LinkUnavailable`.
* When the transport breaks (USB unplug: EIO; socket peer gone) every operation in
  flight — a pending ``receive`` and any ``send`` racing with the failure — raises
  :class:`LinkBroken` (cause chained): frames in flight may be lost and the caller
  must know. Nothing is retried on the caller's behalf.
* The next ``send`` or ``receive`` re-opens the port transparently, waiting with
  exponential backoff (:class:`Backoff`) until the device is back. It waits without
  limit: bound it at the call site (``async with asyncio.timeout(...)``), as with any
  other wait. ``close`` ends the waiting with :class:`LinkClosed`.
* Each attempt first re-opens the same URL (a ``/dev/serial/by-id/...`` path follows
  the device by itself). If that fails with :class:`PortNotFound` and ``relocate`` is
  given, it is asked for the device's new path — :func:`usb_serial_number_locator`
  finds a USB device by serial number when it re-enumerates as, e.g., ``ttyACM1``.
* A malformed URL (:class:`BadLinkURL`) is never retried.

No background task is involved: re-opening happens inside the caller's own
``send``/``receive``, so cancellation and deadlines apply to it as to any call.
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from firmware_proto.link.base import (
    BadLinkURL,
    Link,
    LinkClosed,
    LinkUnavailable,
    PortNotFound,
)

__all__ = ["Backoff", "ReconnectingLink", "usb_serial_number_locator"]

Opener = Callable[[str], Awaitable[Link]]


@dataclass(frozen=True)
class Backoff:
    """Delays between re-open attempts, in seconds: ``initial·factorⁿ`` capped at ``maximum``."""

    initial: float = 0.05
    factor: float = 2.0
    maximum: float = 2.0

    def __post_init__(self) -> None:
        if not (0 < self.initial <= self.maximum and self.factor >= 1):
            raise ValueError(f"need 0 < initial ≤ maximum and factor ≥ 1, got {self}")

    def delay(self, attempt: int) -> float:
        """Delay before re-open attempt ``attempt`` (0-based), in seconds."""
        return float(min(self.maximum, self.initial * self.factor**attempt))


def usb_serial_number_locator(path: str) -> Callable[[], str | None] | None:
    """Return a function finding ``path``'s USB device by serial number, or None.

    None when ``path`` is not a USB serial device with a serial number (ptys,
    sockets, on-board UARTs), since then there is nothing to follow.
    """
    from serial.tools import list_ports

    real = os.path.realpath(path)
    serial_number = next(
        (
            p.serial_number
            for p in list_ports.comports()
            if p.serial_number and os.path.realpath(p.device) == real
        ),
        None,
    )
    if serial_number is None:
        return None

    def locate() -> str | None:
        for port in list_ports.comports():
            if port.serial_number == serial_number:
                return str(port.device)
        return None

    return locate


class ReconnectingLink(Link):
    """Wraps a Link opener; re-opens after :class:`LinkBroken`. See the module docstring."""

    def __init__(
        self,
        url: str,
        opener: Opener,
        *,
        backoff: Backoff | None = None,
        relocate: Callable[[], str | None] | None = None,
    ) -> None:
        self.url = url
        self._opener = opener
        self._backoff = backoff or Backoff()
        self._relocate = relocate
        self._inner: Link | None = None
        self._closed = asyncio.Event()
        self._reopen_lock = asyncio.Lock()
        #: Successful re-opens after the first open.
        self.reconnects = 0
        #: Failed re-open attempts.
        self.failed_attempts = 0

    @classmethod
    async def open(
        cls,
        url: str,
        opener: Opener,
        *,
        backoff: Backoff | None = None,
        relocate: Callable[[], str | None] | None = None,
    ) -> ReconnectingLink:
        """Open ``url`` once with ``opener`` (errors propagate) and wrap it."""
        link = cls(url, opener, backoff=backoff, relocate=relocate)
        link._inner = await opener(url)
        link.max_frame = link._inner.max_frame
        return link

    @property
    def is_open(self) -> bool:
        """True until :meth:`close`: a broken transport is re-opened, not final."""
        return not self._closed.is_set()

    @property
    def connected(self) -> bool:
        """True while the current transport is usable."""
        return self._inner is not None and self._inner.is_open

    async def _current(self) -> Link:
        if self._closed.is_set():
            raise LinkClosed(self.url, "link was closed")
        inner = self._inner
        if inner is not None and inner.is_open:
            return inner
        async with self._reopen_lock:
            if self._inner is not None and self._inner.is_open:
                return self._inner
            return await self._reopen()

    async def _reopen(self) -> Link:
        if self._inner is not None:
            await self._inner.close()
            self._inner = None
        attempt = 0
        while True:
            if self._closed.is_set():
                raise LinkClosed(self.url, "link was closed while re-opening")
            try:
                link = await self._try_open()
            except BadLinkURL:
                raise
            except LinkUnavailable:
                self.failed_attempts += 1
                try:
                    async with asyncio.timeout(self._backoff.delay(attempt)):
                        await self._closed.wait()
                except TimeoutError:
                    pass
                attempt += 1
                continue
            if self._closed.is_set():
                await link.close()
                raise LinkClosed(self.url, "link was closed while re-opening")
            self._inner = link
            self.reconnects += 1
            return link

    async def _try_open(self) -> Link:
        try:
            return await self._opener(self.url)
        except PortNotFound:
            moved = self._relocate() if self._relocate is not None else None
            if moved is None or moved == self.url:
                raise
            return await self._opener(moved)

    async def send(self, frame: bytes) -> None:
        inner = await self._current()
        try:
            await inner.send(frame)
        except LinkClosed as exc:
            # The inner link is closed only by us, i.e. by close() racing this call.
            raise LinkClosed(self.url, "link was closed") from exc

    async def receive(self) -> bytes:
        inner = await self._current()
        try:
            return await inner.receive()
        except LinkClosed as exc:
            raise LinkClosed(self.url, "link was closed") from exc

    async def close(self) -> None:
        self._closed.set()
        if self._inner is not None:
            await self._inner.close()
