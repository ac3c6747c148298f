"""SerialLink's own behaviour: opening (missing, busy, not a tty), errors, URL forms, socket://."""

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
from firmware_proto.link.asyncio_link import link_unavailable as _unavailable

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


# Byte transparency, framing, cancellation, concurrent sends, peer hang-up and local
# close are the Link contract: tests/test_link_contract.py runs them on this link over a
# pty and over socket://. What follows is SerialLink's own: opening, errors, URLs.


@pytest.mark.asyncio
async def test_close_releases_the_port_for_an_exclusive_reopen(
    link: SerialLink, pty: PtyPeer
) -> None:
    await link.close()
    # The port is released on close: it can be re-opened at once, exclusively.
    again = await open_serial_link(pty.path)
    try:
        assert again.is_open
        with pytest.raises(PortBusy):
            await open_serial_link(pty.path)
    finally:
        await again.close()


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
async def test_socket_peer_close_is_broken_with_the_transports_cause() -> None:
    writers: list[asyncio.StreamWriter] = []

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        writers.append(writer)
        writer.write(b"one\x00")
        await writer.drain()

    server = await asyncio.start_server(serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    async with server:
        link = await open_serial_link(f"socket://127.0.0.1:{port}")
        assert isinstance(link, SerialLink)
        assert await receive(link) == b"one\x00"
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
