"""Expose a Link (a virtual array's USB port) on a pseudo-terminal.

:class:`PtyBridge` opens a pty pair, puts it in raw mode and copies bytes both
ways between its master side and a :class:`firmware_proto.link.Link` — the
host end of a :class:`sim.virtual_array.VirtualArray`'s USB cable. A client
opens :attr:`PtyBridge.path` (``/dev/pts/N``) with the same serial Link used
for a USB-attached array (``open_link("/dev/pts/N")``) and cannot tell the
difference, except that a pty has no baud rate (the sim bus models link speed).

Behaviour, and why:

* The bridge keeps the slave side open itself, so a client may open, close and
  reopen the path without the master seeing EIO (hang-up) in between.
* Bytes from the client are cut into delimited frames (a
  :class:`~firmware_proto.link.ChunkBuffer`) before ``link.send``, as a USB
  device receives them; an unterminated tail waits for the rest.
* Bytes to the client are written non-blocking. When nobody reads (no client,
  or a stalled one) and the pty buffer is full for more than
  ``write_stall_s`` s, the frame is dropped and counted — as a USB CDC device
  drops what the host does not collect — rather than stalling the array; until
  the pty takes bytes again, later frames that find it full are dropped at once.
  Frames written while no client had the port open stay buffered in the pty and
  are read by the next client (its decoder copes with stale frames).

Real time only: the pty is wall-clock I/O, so run the bridge on a normal event
loop (not ``looptime``). Every task is owned by the bridge's TaskGroup while it
is entered (``async with PtyBridge(link) as bridge: ... bridge.path``).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import tty
from dataclasses import dataclass
from types import TracebackType

from firmware_proto.link import ChunkBuffer, Link, LinkBroken, LinkClosed

__all__ = ["BridgeStats", "PtyBridge", "fd_ready"]

_READ_SIZE = 65536


async def fd_ready(fd: int, *, for_writing: bool = False) -> None:
    """Wait until ``fd`` can be read (or, ``for_writing``, written) without blocking."""
    loop = asyncio.get_running_loop()
    if for_writing:
        watch, unwatch = loop.add_writer, loop.remove_writer
    else:
        watch, unwatch = loop.add_reader, loop.remove_reader
    ready: asyncio.Future[None] = loop.create_future()
    watch(fd, ready.set_result, None)
    try:
        await ready
    finally:
        unwatch(fd)


@dataclass
class BridgeStats:
    """What crossed the bridge: bytes and frames each way, and what was dropped."""

    bytes_from_client: int = 0
    frames_from_client: int = 0
    bytes_to_client: int = 0
    frames_to_client: int = 0
    frames_dropped_to_client: int = 0


class PtyBridge:
    """Copies bytes between a new pseudo-terminal and ``link`` (see the module docstring)."""

    def __init__(self, link: Link, *, write_stall_s: float = 0.05) -> None:
        self.link = link
        self.write_stall_s = write_stall_s
        self.stats = BridgeStats()
        self.path = ""
        self._master = -1
        self._slave = -1
        self._tg: asyncio.TaskGroup | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._failed: BaseException | None = None
        self._congested = False

    async def __aenter__(self) -> PtyBridge:
        master, slave = os.openpty()
        try:
            tty.setraw(master)
            tty.setraw(slave)
            os.set_blocking(master, False)
            path = os.ttyname(slave)
        except BaseException:
            os.close(master)
            os.close(slave)
            raise
        self._master, self._slave, self.path = master, slave, path
        tg = asyncio.TaskGroup()
        await tg.__aenter__()
        self._tg = tg
        self._tasks = [
            tg.create_task(self._client_to_link(), name=f"pty {path} → link"),
            tg.create_task(self._link_to_client(), name=f"link → pty {path}"),
        ]
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for task in self._tasks:
            task.cancel()
        tg, self._tg = self._tg, None
        try:
            if tg is not None:
                await tg.__aexit__(exc_type, exc, tb)
        finally:
            for fd in (self._master, self._slave):
                if fd >= 0:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._master = self._slave = -1

    async def wait_closed(self) -> None:
        """Return when the link ends (array stopped or broken); raise what broke it."""
        if self._tasks:
            # Either pump ending means the link is gone; wait() does not cancel them.
            await asyncio.wait(self._tasks, return_when=asyncio.FIRST_COMPLETED)
        if self._failed is not None:
            raise self._failed

    # ------------------------------------------------------------------ pumps

    async def _client_to_link(self) -> None:
        chunks = ChunkBuffer(self.link.max_frame)
        stats = self.stats
        while True:
            await fd_ready(self._master)
            try:
                data = os.read(self._master, _READ_SIZE)
            except BlockingIOError:
                continue
            except OSError:
                # EIO: no slave open — cannot happen while we hold it; retry later.
                await asyncio.sleep(0.05)
                continue
            stats.bytes_from_client += len(data)
            chunks.feed(data)
            while (frame := chunks.take()) is not None:
                stats.frames_from_client += 1
                try:
                    await self.link.send(frame)
                except (LinkClosed, LinkBroken) as exc:
                    self._failed = exc if isinstance(exc, LinkBroken) else None
                    return

    async def _link_to_client(self) -> None:
        stats = self.stats
        while True:
            try:
                frame = await self.link.receive()
            except LinkClosed:
                return
            except LinkBroken as exc:
                self._failed = exc
                return
            if await self._write_all(frame):
                stats.frames_to_client += 1
                stats.bytes_to_client += len(frame)
            else:
                stats.frames_dropped_to_client += 1

    async def _write_all(self, data: bytes) -> bool:
        """Write ``data`` to the master; False (dropped) if the pty stays full.

        The first frame that meets a full pty waits up to ``write_stall_s``; after
        that the bridge is *congested* and drops every frame that finds no room at
        once, so a reader that went away costs one stall, not one per frame. A
        frame once started is finished (waiting again) so the client never gets
        half a frame glued to the next one — unless the pty stays full.
        """
        view = memoryview(data)
        started = False
        while view:
            try:
                written = os.write(self._master, view)
            except BlockingIOError:
                written = 0
            if written:
                started = True
                self._congested = False
            view = view[written:]
            if not view:
                break
            if self._congested and not started:
                return False
            try:
                async with asyncio.timeout(self.write_stall_s):
                    await fd_ready(self._master, for_writing=True)
            except TimeoutError:
                self._congested = True
                return False
        return True
