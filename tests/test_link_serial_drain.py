"""A SerialLink whose reader falls behind: the buffered rest drains and the writer is
released (serial_asyncio_fast 0.16 left it registered: an AssertionError from the loop on
every iteration and a busy loop — seen under a loaded ``tilenet sim serve``)."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from firmware_proto.link import open_link
from tests.link_pty import PtyPeer


@pytest.mark.asyncio
async def test_a_slow_reader_gets_everything_and_the_loop_reports_no_error() -> None:
    peer = PtyPeer()
    loop = asyncio.get_running_loop()
    errors: list[dict[str, Any]] = []
    loop.set_exception_handler(lambda _loop, context: errors.append(context))
    link = await open_link(peer.path)
    frame = bytes(range(1, 200)) + b"\x00"
    count = 2000  # 400 kB: far more than the pty's buffer, so most writes are deferred
    try:
        async with asyncio.timeout(30):
            async with asyncio.TaskGroup() as tg:
                sender = tg.create_task(_send_all(link, frame, count))
                got = await peer.read_exactly(len(frame) * count)
                await sender
            await asyncio.sleep(0.1)  # loop iterations with nothing left to write
        assert got == frame * count
        assert errors == []
        transport: Any = link._transport  # type: ignore[attr-defined]
        assert transport.get_write_buffer_size() == 0
        assert not transport._has_writer  # released once drained
    finally:
        await link.close()
        peer.close()


async def _send_all(link: Any, frame: bytes, count: int) -> None:
    for _ in range(count):
        await link.send(frame)
