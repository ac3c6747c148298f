"""The one Link contract suite (firmware_proto.link.testing) against every backend.

One test per backend × check. Backends: serial over a real pty (plain, and wrapped
in the re-opening link), ``socket://`` and ``unix://`` against servers run here, and
both kinds of simulated cable (USB: the host's end, whose device can vanish; UART: a
tile's end, whose peer cannot be seen to go away) in virtual time. Adding a transport
is one entry in ``PAIRS``.
"""

from __future__ import annotations

import asyncio
import contextlib
import secrets
from collections.abc import AsyncIterator, Callable
from typing import Any

import pytest
from link_pty import PtyPeer

from firmware_proto.link import Link, LinkBroken, LinkClosed, open_link
from firmware_proto.link.testing import (
    CHECKS,
    LinkContractError,
    LinkPair,
    LinkPeer,
    MakePair,
    check_link,
    served_pair,
)
from sim.bus import SimBus

OnClient = Callable[[asyncio.StreamReader, asyncio.StreamWriter], None]


@contextlib.asynccontextmanager
async def pty_pair(**options: Any) -> AsyncIterator[LinkPair]:
    peer = PtyPeer()
    try:
        link = await open_link(peer.path, **options)
        try:
            # A re-opening link waits for the device after a hang-up instead of failing
            # for good, so the hang-up checks are not its contract.
            yield LinkPair(link, peer, can_hang_up="reconnect" not in options)
        finally:
            await link.close()
    finally:
        peer.close()


async def tcp_server(on_client: OnClient) -> tuple[asyncio.Server, str]:
    server = await asyncio.start_server(on_client, "127.0.0.1", 0)
    return server, f"socket://127.0.0.1:{server.sockets[0].getsockname()[1]}"


async def unix_server(on_client: OnClient) -> tuple[asyncio.Server, str]:
    name = f"tilenet-link-test-{secrets.token_hex(8)}"  # abstract: no file to clean up
    return await asyncio.start_unix_server(on_client, "\x00" + name), f"unix://@{name}"


@contextlib.asynccontextmanager
async def sim_pair(kind: str) -> AsyncIterator[LinkPair]:
    bus = SimBus(seed=1)
    if kind == "usb":  # the host's end; hanging up = the tile (the USB device) dies
        link, far = bus.usb("host", "t0")
        peer = LinkPeer(far, hang_up=lambda: bus.kill("t0"))
    else:  # a tile's UART end at 1 Mbaud: a UART cannot tell its peer went away
        link, far = bus.cable("t0", "t1", a_port="E", b_port="W")
        peer = LinkPeer(far)
    try:
        yield LinkPair(link, peer, can_hang_up=kind == "usb")
    finally:
        await link.close()
        await far.close()


PAIRS: dict[str, MakePair] = {
    "pty": pty_pair,
    "pty-reconnecting": lambda: pty_pair(reconnect=True),
    "socket": lambda: served_pair(tcp_server, open_link),
    "unix": lambda: served_pair(unix_server, open_link),
    "sim-usb": lambda: sim_pair("usb"),
    "sim-uart": lambda: sim_pair("uart"),
}
VIRTUAL_TIME = {"sim-usb", "sim-uart"}


@pytest.mark.parametrize("check", list(CHECKS))
@pytest.mark.parametrize(
    "backend",
    [pytest.param(b, marks=[pytest.mark.looptime] * (b in VIRTUAL_TIME)) for b in PAIRS],
)
@pytest.mark.asyncio
async def test_link_contract(backend: str, check: str) -> None:
    skipped = await check_link(PAIRS[backend], checks=[check])
    if skipped:
        assert backend in ("sim-uart", "pty-reconnecting")
        assert CHECKS[check].needs_hang_up
        pytest.skip(f"{backend}: a hang-up does not end this link")


# -- the suite can fail: links that break the contract are caught --------------------------


class _LosesOnCancel(Link):
    """Wraps a Link but reads ahead into a local buffer: a cancelled receive loses it."""

    def __init__(self, inner: Link) -> None:
        self.url = inner.url
        self.max_frame = inner.max_frame
        self._inner = inner

    async def send(self, frame: bytes) -> None:
        await self._inner.send(frame)

    async def receive(self) -> bytes:
        got = await self._inner.receive()
        await asyncio.sleep(0.01)  # a cancellation here drops ``got``
        return got

    async def close(self) -> None:
        await self._inner.close()

    @property
    def is_open(self) -> bool:
        return self._inner.is_open


class _BrokenLooksClosed(_LosesOnCancel):
    """Reports a failure underneath as LinkClosed: 'you closed it' when you did not."""

    async def receive(self) -> bytes:
        try:
            return await self._inner.receive()
        except LinkBroken as exc:
            raise LinkClosed(self.url, "closed") from exc


def _wrapped(wrap: Callable[[Link], Link]) -> MakePair:
    @contextlib.asynccontextmanager
    async def make() -> AsyncIterator[LinkPair]:
        async with sim_pair("usb") as pair:
            yield LinkPair(wrap(pair.link), pair.peer)

    return make


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_suite_catches_a_receive_that_loses_bytes_on_cancellation() -> None:
    with pytest.raises(LinkContractError, match="repeated_cancellation_loses_nothing"):
        await check_link(_wrapped(_LosesOnCancel), checks=["repeated_cancellation_loses_nothing"])


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_suite_catches_a_failure_reported_as_closed() -> None:
    with pytest.raises(LinkContractError, match="expected LinkBroken, got LinkClosed"):
        await check_link(_wrapped(_BrokenLooksClosed), checks=["peer_hang_up_breaks_the_link"])


@pytest.mark.asyncio
@pytest.mark.looptime
async def test_whole_suite_in_one_call_and_unknown_names() -> None:
    assert await check_link(PAIRS["sim-uart"]) == [n for n, c in CHECKS.items() if c.needs_hang_up]
    with pytest.raises(ValueError, match="unknown check"):
        await check_link(PAIRS["sim-usb"], checks=["no_such_check"])
