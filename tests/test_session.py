"""HostSession over a real pseudo-terminal pair, against a scripted responder on the master."""

from __future__ import annotations

import asyncio
import os
from collections.abc import AsyncIterator, Callable

import pytest
import pytest_asyncio
from link_pty import PtyPeer

from firmware_proto import messages as m
from firmware_proto.addresses import HOST, LOCAL, tile_address
from firmware_proto.codec import Decoder, encode
from firmware_proto.enums import NackCode, TileMode
from firmware_proto.header import Flags
from firmware_proto.link import open_serial_link
from firmware_proto.session import (
    HostSession,
    Nacked,
    ReplyTimeout,
    RetryPolicy,
    SessionClosed,
    UnexpectedReply,
)

TILE = tile_address(0, 0)
FAST = RetryPolicy(first_timeout_s=0.05, retries=2, backoff=1.5)

Handler = Callable[[m.Message], list[m.Message]]


class Responder:
    """Reads frames from the pty master, answers with ``handler(request) -> replies``."""

    def __init__(self, peer: PtyPeer, handler: Handler) -> None:
        self.peer = peer
        self.handler = handler
        self.decoder = Decoder()
        self.received: list[m.Message] = []

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        while not self.peer.closed:
            ready = loop.create_future()
            loop.add_reader(self.peer.master, ready.set_result, None)
            try:
                await ready
            finally:
                loop.remove_reader(self.peer.master)
            try:
                data = os.read(self.peer.master, 4096)
            except OSError:
                return
            for item in self.decoder.feed(data):
                if isinstance(item, m.Message):
                    self.received.append(item)
                    for reply in self.handler(item):
                        self.peer.write(encode(reply))


def pong(request: m.Message) -> list[m.Message]:
    assert isinstance(request.body, m.Ping)
    return [request.reply(m.Pong(request.body.nonce, request.hops), src=TILE)]


@pytest_asyncio.fixture
async def pty() -> AsyncIterator[PtyPeer]:
    peer = PtyPeer()
    yield peer
    peer.close()


async def run_with(
    pty: PtyPeer, handler: Handler, body: Callable[[HostSession, Responder], object]
) -> Responder:
    responder = Responder(pty, handler)
    link = await open_serial_link(pty.path)
    try:
        async with asyncio.timeout(10), asyncio.TaskGroup() as tg:
            task = tg.create_task(responder.run())
            async with HostSession(link, retry=FAST) as session:
                result = body(session, responder)
                if asyncio.iscoroutine(result):
                    await result
            task.cancel()
    finally:
        await link.close()
    return responder


@pytest.mark.asyncio
async def test_call_returns_the_typed_reply_matched_by_seq(pty: PtyPeer) -> None:
    async def body(session: HostSession, responder: Responder) -> None:
        got = await session.call(m.Ping(0xDEADBEEF), dst=TILE, expect=m.Pong)
        assert got == m.Pong(0xDEADBEEF, 0)
        sent = responder.received[-1]
        assert (sent.src, sent.dst, sent.flags) == (HOST, TILE, Flags.NONE)
        assert session.stats.replies == 1
        assert session.stats.retransmissions == 0

    await run_with(pty, pong, body)


@pytest.mark.asyncio
async def test_commands_request_an_ack_and_queries_do_not(pty: PtyPeer) -> None:
    # The flag rule: a query is answered anyway; every other request asks for its
    # answer (an Ack, or its typed reply: PoseTaken for SetPose).
    def handler(request: m.Message) -> list[m.Message]:
        if isinstance(request.body, m.Ping):
            return pong(request)
        if isinstance(request.body, m.SetPose):
            return [request.reply(m.PoseTaken(0.0, 0.0, 90.0), src=TILE)]
        return [request.ack(src=TILE)]

    async def body(session: HostSession, responder: Responder) -> None:
        ack = await session.command(m.Hold(), dst=TILE)
        assert ack.request_type == m.Hold.TYPE
        assert responder.received[-1].flags == Flags.ACK_REQUESTED
        await session.call(m.Ping(1), dst=TILE, expect=m.Pong)
        assert responder.received[-1].flags == Flags.NONE
        await session.call(m.SetPose(0.0, 0.0, 90.0), dst=TILE, expect=m.PoseTaken)
        assert responder.received[-1].flags == Flags.ACK_REQUESTED
        await session.request(m.Ping(2), dst=TILE, ack=True)
        assert responder.received[-1].flags == Flags.ACK_REQUESTED
        sent = await session.broadcast(m.Stop())
        assert sent.dst == 0xFFFF
        with pytest.raises(ValueError, match="SetPose is not a broadcast request"):
            await session.broadcast(m.SetPose(0.0, 0.0, 90.0))
        await asyncio.sleep(0.05)
        assert isinstance(responder.received[-1].body, m.Stop)  # nothing else sent

    await run_with(pty, handler, body)


@pytest.mark.asyncio
async def test_retransmits_same_seq_with_retransmit_flag(pty: PtyPeer) -> None:
    seen: list[m.Message] = []

    def handler(request: m.Message) -> list[m.Message]:
        seen.append(request)
        return [] if len(seen) < 2 else pong(request)  # lose the first reply

    async def body(session: HostSession, responder: Responder) -> None:
        await session.call(m.Ping(5), dst=TILE, expect=m.Pong)
        assert session.stats.retransmissions == 1

    await run_with(pty, handler, body)
    assert len(seen) == 2
    assert seen[0].seq == seen[1].seq
    assert not seen[0].flags & Flags.RETRANSMIT
    assert seen[1].flags & Flags.RETRANSMIT


@pytest.mark.asyncio
async def test_reply_timeout_after_every_attempt(pty: PtyPeer) -> None:
    async def body(session: HostSession, responder: Responder) -> None:
        with pytest.raises(ReplyTimeout) as info:
            await session.call(m.Ping(9), dst=TILE, expect=m.Pong)
        assert info.value.attempts == FAST.retries + 1
        # 0.05 + 0.075 + 0.1125 s at least (pty scheduling adds a little).
        assert info.value.waited_s >= sum(FAST.timeouts(0.05)) - 1e-3

    responder = await run_with(pty, lambda r: [], body)
    assert len(responder.received) == FAST.retries + 1
    assert len({r.seq for r in responder.received}) == 1


@pytest.mark.asyncio
async def test_nack_raises_nacked_with_code_and_wrong_type_raises(pty: PtyPeer) -> None:
    def handler(request: m.Message) -> list[m.Message]:
        if isinstance(request.body, m.SetPose):
            return [request.nack(NackCode.UNREACHABLE_POSE, src=TILE, detail=3)]
        return [request.ack(src=TILE)]  # an Ack where a Pong is due

    async def body(session: HostSession, responder: Responder) -> None:
        with pytest.raises(Nacked) as nacked:
            await session.call(m.SetPose(0.0, 0.0, 300.0), dst=TILE, expect=m.PoseTaken)
        assert nacked.value.code is NackCode.UNREACHABLE_POSE
        assert nacked.value.detail == 3
        with pytest.raises(UnexpectedReply) as wrong:
            await session.call(m.Ping(2), dst=TILE, expect=m.Pong)
        assert wrong.value.expected == (m.Pong,)

    await run_with(pty, handler, body)


@pytest.mark.asyncio
async def test_reply_from_wrong_source_or_of_wrong_type_is_not_the_reply(pty: PtyPeer) -> None:
    def handler(request: m.Message) -> list[m.Message]:
        impostor = request.reply(m.Pong(0, 0), src=tile_address(3, 3))
        state = request.reply(_state(), src=TILE)  # same seq, but not a Pong
        return [impostor, state, *pong(request)]

    async def body(session: HostSession, responder: Responder) -> None:
        got = await session.call(m.Ping(77), dst=TILE, expect=m.Pong)
        assert got.nonce == 77
        await asyncio.sleep(0.05)
        queued = session.drain_unsolicited()
        assert [type(q.body) for q in queued] == [m.Pong, m.StateReport]
        assert session.stats.duplicate_replies == 0

    await run_with(pty, handler, body)


@pytest.mark.asyncio
async def test_second_reply_is_counted_not_queued(pty: PtyPeer) -> None:
    async def body(session: HostSession, responder: Responder) -> None:
        request = session.make(m.Ping(3), dst=TILE)
        await session.exchange(request)
        await asyncio.sleep(0.1)
        assert session.replies_to(request) == 2
        assert session.stats.duplicate_replies == 1
        assert session.unsolicited.empty()

    await run_with(pty, lambda r: pong(r) * 2, body)


@pytest.mark.asyncio
async def test_unsolicited_frames_and_echoes(pty: PtyPeer) -> None:
    async def body(session: HostSession, responder: Responder) -> None:
        stream = m.Message(_state(), seq=900, src=TILE, dst=HOST)
        pty.write(encode(stream))
        echo = m.Message(m.Ping(1), seq=5, src=HOST, dst=TILE)  # our own frame, looped back
        pty.write(encode(echo))
        async with asyncio.timeout(2):
            got = await session.unsolicited.get()
        assert got == stream
        await asyncio.sleep(0.05)
        assert session.stats.echoes == 1
        assert session.unsolicited.empty()

    await run_with(pty, lambda r: [], body)


@pytest.mark.asyncio
async def test_local_requests_accept_the_tiles_own_address(pty: PtyPeer) -> None:
    def handler(request: m.Message) -> list[m.Message]:
        return [request.ack(src=tile_address(2, 5))]

    async def body(session: HostSession, responder: Responder) -> None:
        ack = await session.command(m.Enumerate(2, 5), dst=LOCAL)
        assert ack.request_type == m.Enumerate.TYPE

    await run_with(pty, handler, body)


@pytest.mark.asyncio
async def test_concurrent_requests_answered_out_of_order(pty: PtyPeer) -> None:
    held: list[m.Message] = []

    def handler(request: m.Message) -> list[m.Message]:
        held.append(request)
        if len(held) < 3:
            return []
        return [r for q in reversed(held) for r in pong(q)]

    async def body(session: HostSession, responder: Responder) -> None:
        async with asyncio.TaskGroup() as tg:
            tasks = [
                tg.create_task(session.call(m.Ping(n), dst=TILE, expect=m.Pong)) for n in (1, 2, 3)
            ]
        assert [t.result().nonce for t in tasks] == [1, 2, 3]

    await run_with(pty, handler, body)


@pytest.mark.asyncio
async def test_peer_gone_fails_pending_request_with_session_closed(pty: PtyPeer) -> None:
    def handler(request: m.Message) -> list[m.Message]:
        pty.close()  # the device disappears before answering
        return []

    async def body(session: HostSession, responder: Responder) -> None:
        with pytest.raises(SessionClosed):
            await session.call(m.Ping(4), dst=TILE, expect=m.Pong)
        with pytest.raises(SessionClosed):
            await session.call(m.Ping(5), dst=TILE, expect=m.Pong)
        assert not session.is_open

    await run_with(pty, handler, body)


@pytest.mark.asyncio
async def test_keep_alive_broadcasts_heartbeats_until_cancelled(pty: PtyPeer) -> None:
    async def body(session: HostSession, responder: Responder) -> None:
        async with asyncio.TaskGroup() as tg:
            task = tg.create_task(session.keep_alive(0.02))
            await asyncio.sleep(0.25)
            task.cancel()
        await asyncio.sleep(0.05)

    responder = await run_with(pty, lambda r: [], body)
    beats = [r for r in responder.received if isinstance(r.body, m.Heartbeat)]
    assert 5 <= len(beats) <= 20  # ~13 at 50 Hz over 0.25 s, loose for a loaded host
    assert all(b.dst == 0xFFFF and b.flags == Flags.NONE for b in beats)
    assert len({b.seq for b in beats}) == len(beats)


@pytest.mark.asyncio
async def test_not_entered_session_refuses() -> None:
    peer = PtyPeer()
    link = await open_serial_link(peer.path)
    try:
        session = HostSession(link)
        with pytest.raises(SessionClosed):
            await session.call(m.Ping(1), dst=TILE, expect=m.Pong)
    finally:
        await link.close()
        peer.close()


def test_retry_policy_schedule_and_validation() -> None:
    assert RetryPolicy(retries=3).timeouts(0.05) == pytest.approx((0.05, 0.075, 0.1125, 0.16875))
    assert RetryPolicy(min_timeout_s=0.2, retries=1).timeouts(0.05) == pytest.approx((0.2, 0.3))
    with pytest.raises(ValueError, match="backoff"):
        RetryPolicy(backoff=0.5)
    with pytest.raises(ValueError, match="retries"):
        RetryPolicy(retries=-1)


def _state() -> m.StateReport:
    return m.StateReport(
        0.0,
        0.0,
        90.0,
        (0.7, 0.7, 0.7),
        (0.7, 0.7, 0.7),
        False,
        TileMode.IDLE,
        0,
        (0,) * 8,
        0,
        0,
    )
