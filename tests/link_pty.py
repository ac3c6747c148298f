"""A real pseudo-terminal pair for Link tests: we drive the raw master, the Link opens the slave."""

from __future__ import annotations

import os
import tty

from sim.pty_bridge import fd_ready


class PtyPeer:
    """The far end of a pty: raw master fd with async reads; ``path`` is the slave device.

    ``write`` / ``read_exactly`` / ``close`` drive it directly; ``feed`` / ``collect`` /
    ``hang_up`` make it a :class:`firmware_proto.link.testing.Peer` for the contract suite.
    """

    def __init__(self) -> None:
        self.master, slave = os.openpty()
        tty.setraw(self.master)
        self.path = os.ttyname(slave)
        # The slave stays available while the master is open; the Link opens it by path.
        os.close(slave)
        self._buf = bytearray()
        self.closed = False

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            written = os.write(self.master, view)
            view = view[written:]

    async def read_exactly(self, n: int) -> bytes:
        while len(self._buf) < n:
            await fd_ready(self.master)
            try:
                self._buf += os.read(self.master, 65536)
            except BlockingIOError:  # another reader took them, or feed() made it non-blocking
                continue
            except OSError:  # EIO: the slave side is closed
                break
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            os.close(self.master)

    # -- the contract suite's Peer ---------------------------------------------------------
    async def feed(self, data: bytes) -> None:
        """Write ``data`` without blocking the loop (the Link reads in the same loop)."""
        view = memoryview(data)
        os.set_blocking(self.master, False)
        try:
            while view:
                try:
                    view = view[os.write(self.master, view) :]
                except BlockingIOError:
                    await fd_ready(self.master, for_writing=True)
        finally:
            os.set_blocking(self.master, True)

    async def collect(self, n: int) -> bytes:
        return await self.read_exactly(n)

    async def hang_up(self) -> None:
        self.close()
