"""Test helper: a minimal host on a Link — send requests, match replies by seq.

Not a coordinator: just enough wire-level host for the agent tests. Replies
(Flags.RESPONSE) are matched to requests by sequence number; everything else
(unsolicited NeighbourReports, streamed StateReports) lands in ``inbox``.
"""

from __future__ import annotations

import asyncio
from types import TracebackType

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.header import Flags
from firmware_proto.link import Link, LinkClosed


class NoReply(AssertionError):
    pass


class Host:
    """Host side of a Link (use ``async with Host(link) as host``)."""

    def __init__(self, link: Link) -> None:
        self.link = link
        self.decoder = fp.Decoder()
        self.seq = 0
        self.inbox: list[fp.Message] = []
        self.replies: dict[int, list[fp.Message]] = {}
        self._waiters: dict[int, asyncio.Future[fp.Message]] = {}
        self._tg: asyncio.TaskGroup | None = None
        self._reader: asyncio.Task[None] | None = None

    async def __aenter__(self) -> Host:
        self._tg = asyncio.TaskGroup()
        await self._tg.__aenter__()
        self._reader = self._tg.create_task(self._read())
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        assert self._reader is not None
        assert self._tg is not None
        self._reader.cancel()
        await self._tg.__aexit__(exc_type, exc, tb)

    async def _read(self) -> None:
        while True:
            try:
                chunk = await self.link.receive()
            except LinkClosed:
                return
            for item in self.decoder.feed(chunk):
                if not isinstance(item, fp.Message):
                    continue
                if item.flags & Flags.RESPONSE:
                    self.replies.setdefault(item.seq, []).append(item)
                    fut = self._waiters.pop(item.seq, None)
                    if fut is not None and not fut.done():
                        fut.set_result(item)
                else:
                    self.inbox.append(item)

    def next_seq(self) -> int:
        self.seq = (self.seq + 1) & 0xFFFF
        return self.seq

    async def send(
        self,
        body: m.Body,
        dst: int,
        *,
        seq: int | None = None,
        flags: Flags = Flags.NONE,
        hop_limit: int = 128,
    ) -> int:
        seq = self.next_seq() if seq is None else seq
        msg = fp.Message(body, seq=seq, src=fp.HOST, dst=dst, flags=flags, hop_limit=hop_limit)
        await self.link.send(fp.encode(msg))
        return seq

    async def request(
        self,
        body: m.Body,
        dst: int,
        *,
        wait: float = 0.5,
        retries: int = 0,
        flags: Flags = Flags.ACK_REQUESTED,
        seq: int | None = None,
    ) -> fp.Message:
        """Send and wait for the reply with the same seq (retransmitting on timeout)."""
        seq = self.next_seq() if seq is None else seq
        for attempt in range(retries + 1):
            fut: asyncio.Future[fp.Message] = asyncio.get_running_loop().create_future()
            self._waiters[seq] = fut
            f = flags | (Flags.RETRANSMIT if attempt else Flags.NONE)
            await self.send(body, dst, seq=seq, flags=f)
            try:
                async with asyncio.timeout(wait):
                    return await fut
            except TimeoutError:
                continue
            finally:
                self._waiters.pop(seq, None)
        raise NoReply(f"no reply to {type(body).__name__} seq {seq} for dst 0x{dst:04x}")


async def enumerate_array(host: Host, rows: int, cols: int, *, settle: float = 0.3) -> fp.Message:
    """Enumerate from the root at (0, 0), yaw 0; wait ``settle`` s for Assign to spread."""
    reply = await host.request(m.Enumerate(0, 0, 0, rows, cols), fp.LOCAL)
    await asyncio.sleep(settle)
    return reply
