"""SerialLink over a real pseudo-terminal pair, and over socket:// to a loopback server."""

from __future__ import annotations

import asyncio
import errno
from collections.abc import AsyncIterator, Iterator
from pathlib import Path

import pytest
import pytest_asyncio
import serial
from link_pty import PtyPeer

from firmware_proto.link import (
    BadLinkURL,
    LinkBroken,
    LinkClosed,
    LinkUnavailable,
    PortBusy,
    PortNotFound,
    PortPermissionDenied,
    SerialLink,
    open_serial_link,
    parse_serial_url,
)
from firmware_proto.link.serial_link import _unavailable

ALL_NONZERO = bytes(range(1, 256))


@pytest.fixture
def pty() -> Iterator[PtyPeer]:
    peer = PtyPeer()
    yield peer
    peer.close()


@pytest_asyncio.fixture
async def link(pty: PtyPeer) -> AsyncIterator[SerialLink]:
    opened = await open_serial_link(pty.path)
    yield opened
    await opened.close()


async def receive(link: SerialLink) -> bytes:
    async with asyncio.timeout(5):
        return await link.receive()


@pytest.mark.asyncio
async def test_every_byte_value_link_to_peer(link: SerialLink, pty: PtyPeer) -> None:
    await link.send(ALL_NONZERO + b"\x00")
    raw = bytes(range(256)) + bytes(range(255, -1, -1))
    await link.send(raw)
    async with asyncio.timeout(5):
        assert await pty.read_exactly(256) == ALL_NONZERO + b"\x00"
        assert await pty.read_exactly(len(raw)) == raw


@pytest.mark.asyncio
async def test_every_byte_value_peer_to_link(link: SerialLink, pty: PtyPeer) -> None:
    pty.write(ALL_NONZERO + b"\x00")
    assert await receive(link) == ALL_NONZERO + b"\x00"
    # Raw: every value, the zeros splitting the stream into chunks that rejoin exactly.
    raw = bytes(range(128, 256)) + b"\x00" + bytes(range(128)) + b"\x00"
    assert set(raw) == set(range(256))
    pty.write(raw)
    chunks = [await receive(link) for _ in range(raw.count(0))]
    assert all(c.endswith(b"\x00") and c.count(0) == 1 for c in chunks)
    assert b"".join(chunks) == raw


@pytest.mark.asyncio
async def test_frame_split_across_many_writes_returned_whole(
    link: SerialLink, pty: PtyPeer
) -> None:
    frame = bytes((i % 255) + 1 for i in range(200)) + b"\x00"
    for i in range(0, len(frame), 3):
        pty.write(frame[i : i + 3])
        await asyncio.sleep(0.001)
    assert await receive(link) == frame


@pytest.mark.asyncio
async def test_several_frames_in_one_write_one_per_receive(link: SerialLink, pty: PtyPeer) -> None:
    frames = [bytes([k]) * (k + 1) + b"\x00" for k in range(1, 11)]
    pty.write(b"".join(frames))
    assert [await receive(link) for _ in frames] == frames


@pytest.mark.asyncio
async def test_oversized_run_returned_as_is(link: SerialLink, pty: PtyPeer) -> None:
    run = b"\x55" * (link.max_frame + 50)
    pty.write(run + b"\x00" + b"ok\x00")
    first = await receive(link)
    assert first == run[: link.max_frame]  # exactly max_frame bytes, no delimiter
    assert await receive(link) == run[link.max_frame :] + b"\x00"
    assert await receive(link) == b"ok\x00"


@pytest.mark.asyncio
async def test_closed_peer_raises_broken_with_cause_and_pending(
    link: SerialLink, pty: PtyPeer
) -> None:
    pty.write(b"abc\x00partial")
    assert await receive(link) == b"abc\x00"
    pty.close()
    with pytest.raises(LinkBroken) as caught:
        await receive(link)
    assert caught.value.__cause__ is not None
    assert caught.value.pending == b"partial"
    assert not link.is_open
    with pytest.raises(LinkBroken) as again:
        await link.send(b"x\x00")
    assert again.value.__cause__ is not None
    await link.close()
    with pytest.raises(LinkClosed):
        await link.send(b"x\x00")


@pytest.mark.asyncio
async def test_use_after_close_raises_closed(link: SerialLink, pty: PtyPeer) -> None:
    async def receive_outcome() -> BaseException | bytes:
        try:
            return await link.receive()
        except LinkClosed as exc:
            return exc

    async with asyncio.TaskGroup() as tg:
        pending = tg.create_task(receive_outcome())
        await asyncio.sleep(0.01)
        await link.close()
    assert isinstance(pending.result(), LinkClosed)
    await link.close()  # idempotent
    with pytest.raises(LinkClosed):
        await link.send(b"x\x00")
    with pytest.raises(LinkClosed):
        await link.receive()
    # The port is released on close: it can be re-opened at once, exclusively.
    again = await open_serial_link(pty.path)
    await again.close()


@pytest.mark.asyncio
async def test_cancelled_receive_loses_no_bytes(link: SerialLink, pty: PtyPeer) -> None:
    frame = bytes(range(1, 101)) + b"\x00"
    pty.write(frame[:40])
    with pytest.raises(TimeoutError):
        async with asyncio.timeout(0.05):
            await link.receive()
    pty.write(frame[40:] + b"next\x00")
    assert await receive(link) == frame
    assert await receive(link) == b"next\x00"


@pytest.mark.asyncio
async def test_concurrent_sends_never_interleave(link: SerialLink, pty: PtyPeer) -> None:
    # 60 × 201 bytes overflows the pty's kernel buffer, so the transport must queue.
    frames = [bytes([k]) * 200 + b"\x00" for k in range(1, 61)]
    total = sum(len(f) for f in frames)
    async with asyncio.timeout(10), asyncio.TaskGroup() as tg:
        reader = tg.create_task(pty.read_exactly(total))
        for f in frames:
            tg.create_task(link.send(f))
    received = reader.result()
    chunks = received.split(b"\x00")[:-1]
    assert sorted(chunks) == sorted(f[:-1] for f in frames)
    assert all(len(set(c)) == 1 for c in chunks)


@pytest.mark.asyncio
async def test_missing_port_unavailable(tmp_path: object) -> None:
    with pytest.raises(PortNotFound) as caught:
        await open_serial_link(f"{tmp_path}/ttyNOPE")
    assert isinstance(caught.value, LinkUnavailable)
    assert "ttyNOPE" in str(caught.value)


@pytest.mark.asyncio
async def test_busy_port_unavailable(link: SerialLink, pty: PtyPeer) -> None:
    with pytest.raises(PortBusy) as caught:
        await open_serial_link(pty.path)
    assert isinstance(caught.value, LinkUnavailable)
    assert caught.value.url == pty.path


@pytest.mark.asyncio
async def test_not_a_tty_unavailable(tmp_path: Path) -> None:
    path = tmp_path / "plain-file"
    path.write_bytes(b"")
    with pytest.raises(LinkUnavailable, match="not a serial port"):
        await open_serial_link(str(path))


def test_errno_mapping_covers_permission_and_busy() -> None:
    # Tests run as root here, so EACCES cannot be provoked on a real device.
    assert isinstance(
        _unavailable("/dev/x", PermissionError(errno.EACCES, "no")), PortPermissionDenied
    )
    assert isinstance(_unavailable("/dev/x", OSError(errno.EBUSY, "busy")), PortBusy)
    assert isinstance(_unavailable("/dev/x", OSError(errno.ENOENT, "gone")), PortNotFound)
    assert type(_unavailable("/dev/x", OSError(errno.EIO, "io"))) is LinkUnavailable


@pytest.mark.parametrize(
    "url",
    [
        "",
        "socket://localhost",
        "socket://:1234",
        "socket://localhost:99999",
        "socket://localhost:http",
        "socket://localhost:1234/path",
        "serial://",
        "serial:///dev/ttyACM0?baud=fast",
        "serial:///dev/ttyACM0?parity=E",
        "http://example.com",
    ],
)
@pytest.mark.asyncio
async def test_bad_url(url: str) -> None:
    with pytest.raises(BadLinkURL) as caught:
        await open_serial_link(url)
    assert caught.value.expected
    assert isinstance(caught.value, LinkUnavailable)


def test_parse_serial_url_forms() -> None:
    assert parse_serial_url("/dev/ttyACM0").pyserial_url == "/dev/ttyACM0"
    target = parse_serial_url("serial:///dev/ttyS1?baud=115200")
    assert (target.pyserial_url, target.baudrate, target.is_socket) == ("/dev/ttyS1", 115200, False)
    sock = parse_serial_url("socket://127.0.0.1:5000")
    assert (sock.pyserial_url, sock.is_socket) == ("socket://127.0.0.1:5000", True)


@pytest.mark.asyncio
async def test_socket_link_against_loopback_server() -> None:
    got: asyncio.Queue[bytes] = asyncio.Queue()
    writers: list[asyncio.StreamWriter] = []

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        writers.append(writer)
        writer.write(b"one\x00two\x00" + ALL_NONZERO + b"\x00")
        await writer.drain()
        while data := await reader.readuntil(b"\x00"):
            await got.put(data)

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    async with server:
        link = await open_serial_link(f"socket://127.0.0.1:{port}")
        assert [await receive(link) for _ in range(3)] == [
            b"one\x00",
            b"two\x00",
            ALL_NONZERO + b"\x00",
        ]
        await link.send(ALL_NONZERO + b"\x00")
        async with asyncio.timeout(5):
            assert await got.get() == ALL_NONZERO + b"\x00"
        writers[0].close()
        with pytest.raises(LinkBroken) as caught:
            await receive(link)
        # EOF through the fork's socket transport; pyserial's socket handler's error otherwise.
        assert isinstance(caught.value.__cause__, (EOFError, serial.SerialException))
        await link.close()
        with pytest.raises(LinkClosed):
            await link.receive()


@pytest.mark.asyncio
async def test_socket_refused_is_port_not_found() -> None:
    server = await asyncio.start_server(lambda r, w: None, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    server.close()
    await server.wait_closed()
    with pytest.raises(PortNotFound):
        await open_serial_link(f"socket://127.0.0.1:{port}")
