"""The pseudo-terminal bridge: a virtual array behind a real pty, opened with the serial Link.

Real time (a pty is wall-clock I/O): these tests run on the normal event loop.
"""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.link import Link, LinkClosed, SerialLink, open_link
from firmware_proto.session import HostSession, RetryPolicy
from sim.pty_bridge import PtyBridge
from sim.virtual_array import VirtualArray
from tilenet.host import ArrayClient

# A loaded CI machine running a real-time array is slower than the wire figures.
RETRY = RetryPolicy(first_timeout_s=0.25, retries=4)
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.asyncio
async def test_serial_link_on_the_pty_pings_and_enumerates_the_array() -> None:
    va = VirtualArray(2, 2)
    async with va, PtyBridge(va.host) as bridge:
        assert bridge.path.startswith("/dev/")
        link = await open_link(bridge.path)
        assert isinstance(link, SerialLink)  # the same Link a USB-attached array gets
        try:
            async with HostSession(link, retry=RETRY) as session:
                client = ArrayClient(session, grid=(2, 2))
                await client.enumerate(settle_s=0.3)
                topo = await client.discover()
                assert topo.complete
                assert topo.coords == ((0, 0), (0, 1), (1, 0), (1, 1))
                pong, rtt = await client.ping((1, 1), nonce=99)
                assert pong.nonce == 99
                assert pong.request_hops == 2
                assert rtt > 0
        finally:
            await link.close()
        # A second client on the same path works: the bridge outlives its clients.
        link = await open_link(bridge.path)
        try:
            async with HostSession(link, retry=RETRY) as session:
                pong = await session.call(m.Ping(5), dst=fp.tile_address(0, 1), expect=m.Pong)
                assert pong.nonce == 5
        finally:
            await link.close()
        assert bridge.stats.frames_from_client >= 10
        assert bridge.stats.frames_to_client >= 10
    assert all(d.energised for d in va.drivers.values())


class _FloodLink(Link):
    """A Link that produces ``n`` frames as fast as they are read, then blocks."""

    def __init__(self, n: int) -> None:
        self.url = "flood://"
        self.frame = fp.encode(
            fp.Message(m.Info("x" * 24, 1, 0, b"u" * 16, 0), seq=1, src=1, dst=fp.HOST)
        )
        self.left = n
        self.sent: list[bytes] = []
        self._closed = False

    async def send(self, frame: bytes) -> None:
        self.sent.append(frame)

    async def receive(self) -> bytes:
        if self._closed:
            raise LinkClosed(self.url, "closed")
        if self.left == 0:
            await asyncio.Event().wait()
        self.left -= 1
        await asyncio.sleep(0)
        return self.frame

    async def close(self) -> None:
        self._closed = True

    @property
    def is_open(self) -> bool:
        return not self._closed


@pytest.mark.asyncio
async def test_nobody_reading_drops_frames_instead_of_stalling_the_array() -> None:
    flood = _FloodLink(3000)  # ~200 kB: far more than a pty buffers
    async with PtyBridge(flood, write_stall_s=0.01) as bridge:
        for _ in range(500):
            if flood.left == 0:
                break
            await asyncio.sleep(0.01)
        assert flood.left == 0  # the link side was drained although nobody read the pty
        stats = bridge.stats
        assert stats.frames_dropped_to_client > 0
        assert stats.frames_to_client + stats.frames_dropped_to_client == 3000
        # Bytes from a client still reach the link, cut into frames.
        fd = os.open(bridge.path, os.O_RDWR | os.O_NOCTTY)
        try:
            os.write(fd, b"\x01\x02\x00\x03\x00tail")
            for _ in range(100):
                if len(flood.sent) >= 2:
                    break
                await asyncio.sleep(0.01)
        finally:
            os.close(fd)
        assert flood.sent[:2] == [b"\x01\x02\x00", b"\x03\x00"]


@pytest.mark.slow
def test_sim_serve_prints_the_pty_path_and_stops_cleanly_on_ctrl_c() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "apps.cli", "sim", "serve", "--array", "2x2"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/pts/"), path
        result = subprocess.run(
            [sys.executable, "-m", "apps.cli", "discover", "--port", path, "--json"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert result.returncode == 0, result.stderr
        assert '"complete": true' in result.stdout
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 0
        assert "4 of 4 tile(s) closed energised" in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
