"""ReconnectingLink: a pty 'device' that disappears and returns; servers that restart."""

from __future__ import annotations

import asyncio
import os
import urllib.parse
from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest
from link_pty import PtyPeer

from firmware_proto.link import (
    Backoff,
    BadLinkURL,
    Link,
    LinkBroken,
    LinkClosed,
    PortNotFound,
    ReconnectingLink,
    open_link,
    open_serial_link,
    serial_link,
    usb_serial_number_locator,
)

FAST = Backoff(initial=0.005, factor=2.0, maximum=0.04)


def plug(path: Path, peer: PtyPeer) -> None:
    """Make ``path`` name the pty, as udev's /dev/serial/by-id links name a USB device."""
    if path.is_symlink():
        path.unlink()
    path.symlink_to(peer.path)


@pytest.mark.asyncio
async def test_device_disappears_and_returns(tmp_path: Path) -> None:
    path = tmp_path / "ttyTILE"
    first = PtyPeer()
    plug(path, first)
    link = await open_link(str(path), reconnect=True, backoff=FAST)
    assert isinstance(link, ReconnectingLink)
    try:
        await link.send(b"before\x00")
        async with asyncio.timeout(5):
            assert await first.read_exactly(7) == b"before\x00"
            # Unplug: the device node vanishes and the open port reports EIO.
            first.close()
            path.unlink()
            with pytest.raises(LinkBroken) as caught:
                await link.receive()
        assert caught.value.__cause__ is not None
        assert link.is_open
        assert not link.connected

        second = PtyPeer()
        try:
            async with asyncio.timeout(5), asyncio.TaskGroup() as tg:
                sending = tg.create_task(link.send(b"after\x00"))
                await asyncio.sleep(0.1)  # several attempts fail: nothing at the path
                assert not sending.done()
                plug(path, second)
            assert await second.read_exactly(6) == b"after\x00"
            second.write(b"reply\x00")
            async with asyncio.timeout(5):
                assert await link.receive() == b"reply\x00"
            assert link.reconnects == 1
            assert link.failed_attempts >= 2
        finally:
            second.close()
    finally:
        await link.close()
    with pytest.raises(LinkClosed):
        await link.send(b"x\x00")


@pytest.mark.asyncio
async def test_relocate_finds_device_under_new_name(tmp_path: Path) -> None:
    path = tmp_path / "ttyACM0"
    first = PtyPeer()
    plug(path, first)
    new_home: list[str] = []
    link = await ReconnectingLink.open(
        str(path),
        open_serial_link,
        backoff=FAST,
        relocate=lambda: new_home[0] if new_home else None,
    )
    second = PtyPeer()
    try:
        first.close()
        path.unlink()
        with pytest.raises(LinkBroken):
            async with asyncio.timeout(5):
                await link.receive()
        new_home.append(second.path)  # returned as another /dev name, not at ``path``
        async with asyncio.timeout(5):
            await link.send(b"moved\x00")
            assert await second.read_exactly(6) == b"moved\x00"
    finally:
        second.close()
        await link.close()


@pytest.mark.asyncio
async def test_close_ends_reconnect_wait(tmp_path: Path) -> None:
    path = tmp_path / "ttyGONE"
    peer = PtyPeer()
    plug(path, peer)
    link = await open_link(str(path), reconnect=True, backoff=FAST)
    peer.close()
    path.unlink()

    async def send_outcome() -> BaseException | None:
        try:
            await link.send(b"x\x00")
        except (LinkBroken, LinkClosed) as exc:
            return exc
        return None

    async with asyncio.timeout(5), asyncio.TaskGroup() as tg:
        first = tg.create_task(send_outcome())
        await asyncio.sleep(0.05)
        second = tg.create_task(send_outcome())
        await asyncio.sleep(0.05)
        await link.close()
    # The second send waited to re-open; close ends the wait.
    assert isinstance(second.result(), LinkClosed)
    if serial_link.BACKEND == "serial_asyncio_fast":
        # The fork writes eagerly, so the send that meets EIO knows its frame is lost.
        # (The original writes later from the loop: that send returns, the next one fails.)
        assert isinstance(first.result(), LinkBroken)


@pytest.mark.asyncio
async def test_first_open_fails_fast_and_bad_url_not_retried(tmp_path: Path) -> None:
    with pytest.raises(PortNotFound):
        await open_link(str(tmp_path / "nothing"), reconnect=True)
    with pytest.raises(BadLinkURL):
        await open_link("socket://nohost", reconnect=True)


Serve = Callable[[asyncio.StreamReader, asyncio.StreamWriter], Awaitable[None]]


async def listen(kind: str, serve: Serve, path: Path, port: int = 0) -> tuple[asyncio.Server, str]:
    """A server at a TCP ``port`` (0: any) or at the Unix socket ``path``, and its URL."""
    if kind == "unix":
        return await asyncio.start_unix_server(serve, path), f"unix://{path}"
    server = await asyncio.start_server(serve, "127.0.0.1", port)
    return server, f"socket://127.0.0.1:{server.sockets[0].getsockname()[1]}"


@pytest.mark.parametrize("kind", ["socket", "unix"])
@pytest.mark.asyncio
async def test_server_restart(kind: str, tmp_path: Path) -> None:
    received: asyncio.Queue[bytes] = asyncio.Queue()
    clients: list[asyncio.StreamWriter] = []

    async def serve(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        clients.append(writer)
        try:
            while True:
                await received.put(await reader.readuntil(b"\x00"))
        except (asyncio.IncompleteReadError, ConnectionError):
            writer.close()

    path = tmp_path / "tile.sock"
    server, url = await listen(kind, serve, path)
    link: Link = await open_link(url, reconnect=True, backoff=FAST)
    try:
        await link.send(b"one\x00")
        async with asyncio.timeout(5):
            assert await received.get() == b"one\x00"
            # The server goes away (the firmware process exits): stop listening, drop the client.
            server.close()
            for client in clients:
                client.close()
            await server.wait_closed()
            path.unlink(missing_ok=True)
            with pytest.raises(LinkBroken):
                await link.receive()
        async with asyncio.timeout(5), asyncio.TaskGroup() as tg:
            sending = tg.create_task(link.send(b"two\x00"))
            await asyncio.sleep(0.05)  # refused (or no socket file) while nobody listens
            assert not sending.done()
            server, _ = await listen(kind, serve, path, urllib.parse.urlsplit(url).port or 0)
        async with asyncio.timeout(5):
            assert await received.get() == b"two\x00"
        assert isinstance(link, ReconnectingLink)
        assert link.reconnects == 1
        assert link.failed_attempts >= 2
    finally:
        await link.close()
        server.close()
        for client in clients:
            client.close()
        await server.wait_closed()


def test_locator_none_for_pty() -> None:
    peer = PtyPeer()
    try:
        assert usb_serial_number_locator(peer.path) is None
    finally:
        peer.close()


def test_backoff_delays() -> None:
    b = Backoff(initial=0.05, factor=2.0, maximum=0.3)
    assert [b.delay(i) for i in range(5)] == [0.05, 0.1, 0.2, 0.3, 0.3]
    with pytest.raises(ValueError, match="initial"):
        Backoff(initial=0.0)
    assert os.path.exists("/dev/ptmx")


def test_locator_follows_serial_number(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    # No USB device here: list_ports is replaced by records like those udev reports.
    from serial.tools import list_ports, list_ports_common

    def port(device: str, serial_number: str) -> list_ports_common.ListPortInfo:
        info = list_ports_common.ListPortInfo(device, skip_link_detection=True)
        info.serial_number = serial_number
        return info

    old, new = tmp_path / "ttyACM0", tmp_path / "ttyACM1"
    old.touch()
    ports = [port(str(old), "TEENSY-1234"), port(str(tmp_path / "ttyACM9"), "OTHER")]
    monkeypatch.setattr(list_ports, "comports", lambda: ports)
    locate = usb_serial_number_locator(str(old))
    assert locate is not None
    assert locate() == str(old)
    ports[0] = port(str(new), "TEENSY-1234")  # re-enumerated under a new name
    assert locate() == str(new)
    ports.pop(0)  # unplugged
    assert locate() is None
