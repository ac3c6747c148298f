"""A real pseudo-terminal pair for Link tests: we drive the raw master, the Link opens the slave."""

from __future__ import annotations

import asyncio
import os
import tty


class PtyPeer:
    """The far end of a pty: raw master fd with async reads; ``path`` is the slave device."""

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
        loop = asyncio.get_running_loop()
        while len(self._buf) < n:
            ready = loop.create_future()
            loop.add_reader(self.master, ready.set_result, None)
            try:
                await ready
            finally:
                loop.remove_reader(self.master)
            try:
                self._buf += os.read(self.master, 65536)
            except OSError:  # EIO: the slave side is closed
                break
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            os.close(self.master)
