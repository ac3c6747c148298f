"""The Link contract suite: one list of behaviours every Link backend must show.

python-can's ``back2back_test`` idea: the same checks run against every transport, so
a new backend is proven by adding one line to a parametrised test, and a behaviour is
written (and fixed) once. Each check gets a fresh :class:`LinkPair` — the link under
test and a :class:`Peer`, the far end the suite drives — from ``make_pair()``, an async
context manager that also cleans up::

    @pytest.mark.parametrize("check", CHECKS)
    async def test_link_contract(check: str) -> None:
        assert await check_link(my_pair, checks=[check]) == []

:func:`check_link` raises :class:`LinkContractError` naming the check, what was
expected and what arrived. Checks marked ``needs_hang_up`` are skipped (and their
names returned) for a pair whose peer cannot make the link fail underneath
(``LinkPair.can_hang_up=False``: a UART cannot tell that its peer went away).

Every wait is bounded by the event loop's clock, so the suite runs in real time
(ptys, sockets) and in virtual time (``looptime``, the simulated bus) alike.

Ready-made peers: :class:`StreamPeer` (the server side of a socket; see
:func:`served_pair`) and :class:`LinkPeer` (another Link, e.g. the far end of a
simulated cable). A pseudo-terminal's master side is one in ``tests/link_pty.py``.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Awaitable, Callable, Iterable
from contextlib import AbstractAsyncContextManager
from dataclasses import dataclass
from typing import Protocol, TypeVar

from firmware_proto.link.base import Link, LinkBroken, LinkClosed, LinkError

__all__ = [
    "CHECKS",
    "Check",
    "LinkContractError",
    "LinkPair",
    "LinkPeer",
    "MakePair",
    "Peer",
    "StreamPeer",
    "check_link",
    "served_pair",
]

ALL_NONZERO = bytes(range(1, 256))

_E = TypeVar("_E", bound=BaseException)


class LinkContractError(AssertionError):
    """A Link backend broke the contract: which check, what was expected, what arrived."""


class Peer(Protocol):
    """The far end of the link under test, driven by the suite."""

    async def feed(self, data: bytes) -> None:
        """Send raw ``data`` towards the link (any bytes, any split)."""

    async def collect(self, n: int) -> bytes:
        """Return exactly the next ``n`` bytes the link sent (fewer only if the peer is gone)."""

    async def hang_up(self) -> None:
        """Go away so that the link fails underneath (EOF, EIO, device vanished)."""


@dataclass
class LinkPair:
    """The link under test, its peer, and whether the peer can break the link."""

    link: Link
    peer: Peer
    can_hang_up: bool = True


#: ``make_pair()`` → an async context manager yielding a fresh :class:`LinkPair`.
MakePair = Callable[[], AbstractAsyncContextManager[LinkPair]]


@dataclass(frozen=True)
class Check:
    """One behaviour of the contract."""

    name: str
    run: Callable[[LinkPair], Awaitable[None]]
    needs_hang_up: bool = False
    doc: str = ""


#: Every check of the contract, by name, in the order they run.
CHECKS: dict[str, Check] = {}


def _check(
    *, needs_hang_up: bool = False
) -> Callable[[Callable[[LinkPair], Awaitable[None]]], Check]:
    def register(run: Callable[[LinkPair], Awaitable[None]]) -> Check:
        name = run.__name__.lstrip("_")
        check = Check(name, run, needs_hang_up, (run.__doc__ or "").strip())
        CHECKS[name] = check
        return check

    return register


# -- assertions that say what was expected and what arrived ---------------------------------


def _show(value: object) -> str:
    text = repr(value)
    if isinstance(value, bytes | bytearray) and len(text) > 72:
        return f"{text[:60]}…({len(value)} bytes)"
    return text if len(text) <= 200 else text[:200] + "…"


def _expect(ok: bool, what: str) -> None:
    if not ok:
        raise LinkContractError(what)


def _expect_equal(got: object, want: object, what: str) -> None:
    if got != want:
        raise LinkContractError(f"{what}: expected {_show(want)}, got {_show(got)}")


async def _raises(kind: type[_E], awaitable: Awaitable[object], what: str) -> _E:
    try:
        result = await awaitable
    except kind as exc:
        return exc
    except LinkError as exc:
        raise LinkContractError(
            f"{what}: expected {kind.__name__}, got {type(exc).__name__}: {exc}"
        ) from exc
    raise LinkContractError(f"{what}: expected {kind.__name__}, got {_show(result)}")


async def _chunks(link: Link, n: int) -> list[bytes]:
    return [await link.receive() for _ in range(n)]


def _frame(fill: int, size: int) -> bytes:
    """A ``size``-byte frame: ``size - 1`` bytes of ``fill`` (non-zero) and the delimiter."""
    return bytes([fill]) * (size - 1) + b"\x00"


# -- the checks ----------------------------------------------------------------------------


@_check()
async def _every_byte_value_link_to_peer(pair: LinkPair) -> None:
    """Every byte value leaves the link unchanged, framed or raw."""
    await pair.link.send(ALL_NONZERO + b"\x00")
    raw = bytes(range(256)) + bytes(range(255, -1, -1))
    await pair.link.send(raw)
    await pair.link.send(b"\x00")
    _expect_equal(await pair.peer.collect(256), ALL_NONZERO + b"\x00", "a frame of 1..255")
    _expect_equal(await pair.peer.collect(len(raw)), raw, "raw 0..255..0")
    _expect_equal(await pair.peer.collect(1), b"\x00", "a lone delimiter")


@_check()
async def _every_byte_value_peer_to_link(pair: LinkPair) -> None:
    """Every byte value arrives unchanged; each 0x00 ends one chunk, lone ones included."""
    link, peer = pair.link, pair.peer
    await peer.feed(ALL_NONZERO + b"\x00")
    _expect_equal(await link.receive(), ALL_NONZERO + b"\x00", "a frame of 1..255")
    raw = bytes(range(128, 256)) + b"\x00" + bytes(range(128)) + b"\x00\x00"
    await peer.feed(raw)
    chunks = await _chunks(link, raw.count(0))
    _expect(
        all(c.endswith(b"\x00") and c.count(0) == 1 for c in chunks),
        f"each chunk ends at its only 0x00, got {_show(chunks)}",
    )
    _expect_equal(b"".join(chunks), raw, "the chunks rejoined")


@_check()
async def _frame_split_across_writes(pair: LinkPair) -> None:
    """A frame arriving three bytes at a time is returned whole, once."""
    frame = bytes((i % 255) + 1 for i in range(200)) + b"\x00"
    for i in range(0, len(frame), 3):
        await pair.peer.feed(frame[i : i + 3])
        await asyncio.sleep(0.001)
    _expect_equal(await pair.link.receive(), frame, "the split frame")


@_check()
async def _several_frames_in_one_write(pair: LinkPair) -> None:
    """Frames arriving together come out one per receive, in order."""
    frames = [bytes([k]) * (k + 1) + b"\x00" for k in range(1, 11)]
    await pair.peer.feed(b"".join(frames))
    _expect_equal(await _chunks(pair.link, len(frames)), frames, "one frame per receive")


@_check()
async def _largest_frame_and_oversized_run(pair: LinkPair) -> None:
    """A max_frame frame is whole; a longer run comes out as max_frame bytes, then the rest."""
    link = pair.link
    largest = _frame(0x33, link.max_frame)
    run = b"\x55" * (link.max_frame + 50)
    await pair.peer.feed(largest + run + b"\x00" + b"ok\x00")
    _expect_equal(await link.receive(), largest, "a frame of exactly max_frame bytes")
    _expect_equal(await link.receive(), run[: link.max_frame], "max_frame bytes, no delimiter")
    _expect_equal(await link.receive(), run[link.max_frame :] + b"\x00", "the run's rest")
    _expect_equal(await link.receive(), b"ok\x00", "the frame after the run")


@_check()
async def _burst_larger_than_any_buffer(pair: LinkPair) -> None:
    """100 KiB arriving in one go (past OS buffers and read flow control) loses nothing."""
    frames = [_frame(1 + k % 255, 256) for k in range(400)]
    async with asyncio.TaskGroup() as tg:
        tg.create_task(pair.peer.feed(b"".join(frames)))
        got = await _chunks(pair.link, len(frames))
    bad = next((k for k, (g, f) in enumerate(zip(got, frames, strict=True)) if g != f), None)
    _expect(
        bad is None,
        f"frame {bad} of the burst: expected {_show(frames[bad or 0])}, got {_show(got[bad or 0])}",
    )


@_check()
async def _concurrent_sends_never_interleave(pair: LinkPair) -> None:
    """Frames of concurrent senders leave whole, in the order the sends started."""
    frames = [_frame(k, 201) for k in range(1, 61)]  # 12 kB: more than a pty buffers
    total = sum(len(f) for f in frames)
    async with asyncio.TaskGroup() as tg:
        reader = tg.create_task(pair.peer.collect(total))
        for f in frames:
            tg.create_task(pair.link.send(f))
    chunks = reader.result().split(b"\x00")[:-1]
    mixed = [c for c in chunks if len(set(c)) != 1 or len(c) != 200]
    _expect(not mixed, f"{len(mixed)} frame(s) interleaved or cut, first {_show(mixed[:1])}")
    _expect_equal([c[0] for c in chunks], list(range(1, 61)), "the frames' order")


@_check()
async def _cancelled_receive_loses_nothing(pair: LinkPair) -> None:
    """A receive cancelled while half a frame has arrived leaves it for the next call."""
    link, peer = pair.link, pair.peer
    frame = bytes(range(1, 101)) + b"\x00"
    await peer.feed(frame[:40])
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(0.05):
            got = await link.receive()
            raise LinkContractError(f"received {_show(got)} before the frame was complete")
    await peer.feed(frame[40:] + b"next\x00")
    _expect_equal(await link.receive(), frame, "the frame after the cancelled receive")
    _expect_equal(await link.receive(), b"next\x00", "the frame after it")


@_check()
async def _repeated_cancellation_loses_nothing(pair: LinkPair) -> None:
    """Receives cancelled again and again while a frame trickles in lose no byte."""
    link, peer = pair.link, pair.peer
    frame = bytes(range(1, 61)) + b"\x00"
    got: list[bytes] = []
    for i in range(0, len(frame), 5):
        await peer.feed(frame[i : i + 5])
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(0.002):
                got.append(await link.receive())
    if not got:
        got.append(await link.receive())
    await peer.feed(b"next\x00")
    got.append(await link.receive())
    _expect_equal(got, [frame, b"next\x00"], "the trickled frame, then the next")


@_check()
async def _local_close(pair: LinkPair) -> None:
    """close() ends a pending receive with LinkClosed; later calls raise it; idempotent."""
    link = pair.link
    _expect(link.is_open, "a new link is open")
    async with asyncio.TaskGroup() as tg:
        pending = tg.create_task(_raises(LinkClosed, link.receive(), "a pending receive"))
        await asyncio.sleep(0.01)
        async with link as entered:  # leaving the context closes it
            _expect(entered is link, "async with yields the link itself")
    _expect_equal(pending.result().url, link.url, "the error's url")
    await link.close()
    _expect(not link.is_open, "is_open after close")
    await _raises(LinkClosed, link.send(b"x\x00"), "send after close")
    await _raises(LinkClosed, link.receive(), "receive after close")


@_check(needs_hang_up=True)
async def _peer_hang_up_breaks_the_link(pair: LinkPair) -> None:
    """Chunks that arrived come first; then LinkBroken (cause chained), the tail once."""
    link, peer = pair.link, pair.peer
    await peer.feed(b"one\x00two\x00partial")
    _expect_equal(await link.receive(), b"one\x00", "the first frame")
    await peer.hang_up()
    _expect_equal(await link.receive(), b"two\x00", "a frame that arrived before the failure")
    broken = await _raises(LinkBroken, link.receive(), "receive after the peer went away")
    _expect(broken.__cause__ is not None, "LinkBroken has its cause chained")
    _expect_equal(broken.pending, b"partial", "the unterminated tail in LinkBroken.pending")
    _expect_equal(broken.url, link.url, "the error's url")
    _expect(not link.is_open, "is_open after the failure")
    again = await _raises(LinkBroken, link.receive(), "a second receive")
    _expect_equal(again.pending, b"", "the tail is handed over only once")
    sent = await _raises(LinkBroken, link.send(b"x\x00"), "send after the failure")
    _expect(sent.__cause__ is not None, "send's LinkBroken has its cause chained")


@_check(needs_hang_up=True)
async def _hang_up_wakes_a_pending_receive(pair: LinkPair) -> None:
    """A receive waiting when the peer goes away raises LinkBroken, it does not hang."""
    async with asyncio.TaskGroup() as tg:
        pending = tg.create_task(_raises(LinkBroken, pair.link.receive(), "a pending receive"))
        await asyncio.sleep(0.01)
        await pair.peer.hang_up()
    _expect(pending.result().__cause__ is not None, "LinkBroken has its cause chained")


@_check(needs_hang_up=True)
async def _close_after_failure_is_closed(pair: LinkPair) -> None:
    """'You closed it' wins: after close, a broken link raises LinkClosed, not LinkBroken."""
    link = pair.link
    await pair.peer.hang_up()
    await _raises(LinkBroken, link.receive(), "receive after the peer went away")
    await link.close()
    await _raises(LinkClosed, link.send(b"x\x00"), "send after close")
    await _raises(LinkClosed, link.receive(), "receive after close")
    _expect(not link.is_open, "is_open after close")


# -- running them ----------------------------------------------------------------------------


async def check_link(
    make_pair: MakePair, *, checks: Iterable[str] | None = None, budget_s: float = 30.0
) -> list[str]:
    """Run ``checks`` (names from :data:`CHECKS`; default all), each on a fresh pair.

    ``budget_s`` bounds each check, in seconds of the event loop's clock (a hang
    is reported as the check that hung, not as the caller's timeout). Returns the
    names skipped because the pair cannot hang up; raises :class:`LinkContractError`.
    """
    names = list(CHECKS) if checks is None else list(checks)
    unknown = [n for n in names if n not in CHECKS]
    if unknown:
        raise ValueError(f"unknown check(s) {unknown}; known: {', '.join(CHECKS)}")
    skipped: list[str] = []
    for name in names:
        check = CHECKS[name]
        async with make_pair() as pair:
            if check.needs_hang_up and not pair.can_hang_up:
                skipped.append(name)
                continue
            try:
                async with asyncio.timeout(budget_s):
                    await check.run(pair)
            except TimeoutError as exc:
                raise LinkContractError(
                    f"{name} on {pair.link.url}: did not finish within {budget_s} s"
                ) from exc
            except LinkContractError as exc:
                raise LinkContractError(f"{name} on {pair.link.url}: {exc}") from exc
            except ExceptionGroup as group:  # a check's TaskGroup: report its first failure
                failed = group.subgroup(LinkContractError)
                if failed is None:
                    raise
                raise LinkContractError(f"{name} on {pair.link.url}: {_first(failed)}") from group
    return skipped


def _first(group: BaseExceptionGroup[LinkContractError]) -> LinkContractError:
    leaf: BaseException = group
    while isinstance(leaf, BaseExceptionGroup):
        leaf = leaf.exceptions[0]
    assert isinstance(leaf, LinkContractError)
    return leaf


# -- ready-made peers ------------------------------------------------------------------------


class StreamPeer:
    """A :class:`Peer` over an asyncio stream (the server side of a socket connection)."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader = reader
        self.writer = writer

    async def feed(self, data: bytes) -> None:
        self.writer.write(data)
        await self.writer.drain()

    async def collect(self, n: int) -> bytes:
        try:
            return await self.reader.readexactly(n)
        except asyncio.IncompleteReadError as exc:
            return exc.partial

    async def hang_up(self) -> None:
        if not self.writer.is_closing():
            self.writer.close()
        with contextlib.suppress(ConnectionError):
            await self.writer.wait_closed()


class LinkPeer:
    """A :class:`Peer` that is another Link (the far end of a simulated cable).

    ``hang_up`` makes the link under test fail (e.g. kill the far node); None if
    nothing can (then build the pair with ``can_hang_up=False``).
    """

    def __init__(self, link: Link, hang_up: Callable[[], object] | None = None) -> None:
        self.link = link
        self._hang_up = hang_up
        self._buf = bytearray()

    async def feed(self, data: bytes) -> None:
        await self.link.send(data)

    async def collect(self, n: int) -> bytes:
        while len(self._buf) < n:
            try:
                self._buf += await self.link.receive()
            except (LinkBroken, LinkClosed):
                break
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    async def hang_up(self) -> None:
        if self._hang_up is None:
            raise LinkContractError("this peer cannot hang up (pair it with can_hang_up=False)")
        self._hang_up()


#: ``listen(on_client)`` → (a listening server, the URL a link opens to reach it).
Listen = Callable[
    [Callable[[asyncio.StreamReader, asyncio.StreamWriter], None]],
    Awaitable[tuple[asyncio.Server, str]],
]


@contextlib.asynccontextmanager
async def served_pair(
    listen: Listen, open_link: Callable[[str], Awaitable[Link]]
) -> AsyncIterator[LinkPair]:
    """A pair for a socket-like backend: ``open_link(url)`` against a server we run."""
    accepted: asyncio.Queue[StreamPeer] = asyncio.Queue()
    server, url = await listen(lambda r, w: accepted.put_nowait(StreamPeer(r, w)))
    async with server:
        link = await open_link(url)
        peer = await accepted.get()
        try:
            yield LinkPair(link, peer)
        finally:
            await link.close()
            await peer.hang_up()
