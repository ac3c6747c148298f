"""Host sessions opened back to back on one virtual array (virtual time).

A tile remembers (source, seq) and the request for DEDUP_WINDOW_S (2 s) and
answers a repeat of the same request from its cache without executing it; older
firmware (the ``replay_other_requests`` fault) answered any request that way.
Two host programs run one after the other (`tilenet tile ping` twice at bring-up)
are two HostSessions with the same source address: they must not be answered
with each other's replies.
"""

from __future__ import annotations

import pytest

from firmware_proto import messages as m
from firmware_proto.addresses import LOCAL
from firmware_proto.dedup import DEDUP_WINDOW_S
from firmware_proto.enums import TileMode
from firmware_proto.session import HostSession
from sim.virtual_array import VirtualArray, VirtualArrayConfig
from tilenet.agent import AgentFaults
from tilenet.host import DEFAULT_RETRY, ArrayClient

pytestmark = [pytest.mark.asyncio, pytest.mark.looptime]


async def _enumerated(va: VirtualArray) -> None:
    async with HostSession(va.host, retry=DEFAULT_RETRY, first_seq=30_000) as s:
        client = ArrayClient(s, grid=(va.rows, va.cols))
        await client.enumerate(settle_s=0.3)


async def test_default_sessions_back_to_back_get_their_own_replies() -> None:
    # What a user does: one program holds a tile, the next one reads its state
    # (both with the default seqs). Before the fix both started at seq 1 and the
    # GetState was answered from the cache with the Hold's Ack: ReplyTimeout.
    async with VirtualArray(2, 2) as va:
        await _enumerated(va)
        async with HostSession(va.host, retry=DEFAULT_RETRY) as first:
            await ArrayClient(first, grid=(2, 2)).hold((0, 1))
            await ArrayClient(first, grid=(2, 2)).ping((1, 1), nonce=11)
        async with HostSession(va.host, retry=DEFAULT_RETRY) as second:
            client = ArrayClient(second, grid=(2, 2))
            state = await client.state((0, 1))
            pong, _ = await client.ping((1, 1), nonce=22)
        assert isinstance(state, m.StateReport)
        assert state.mode is TileMode.SAFE_HOLD
        assert pong.nonce == 22
        assert second.stats.stale_replies == 0


def _array(rows: int, cols: int, *, stale_tile: bool) -> VirtualArray:
    """A virtual array; ``stale_tile``: tiles whose duplicate cache ignores the request
    (answer any request reusing a (src, seq) with the old reply), as older firmware did."""
    faults = AgentFaults(replay_other_requests=stale_tile)
    return VirtualArray(rows, cols, VirtualArrayConfig(all_faults=faults))


async def test_same_first_seq_within_the_window_is_rekeyed_not_answered_stale() -> None:
    # Force the collision the random start makes unlikely, against a tile that answers
    # it from its cache: the session notices the cached reply of another type and
    # resends under a fresh seq.
    async with _array(2, 2, stale_tile=True) as va:
        await _enumerated(va)
        executed_before: int
        async with HostSession(va.host, retry=DEFAULT_RETRY, first_seq=100) as first:
            await ArrayClient(first, grid=(2, 2)).hold((0, 1))
            executed_before = va.agent(0, 1).counters.executed
        async with HostSession(va.host, retry=DEFAULT_RETRY, first_seq=100) as second:
            msg = second.make(m.GetState(), dst=ArrayClient.address((0, 1)))
            assert msg.seq == 101  # the very (HOST, seq) the Hold used
            reply = await second.exchange(msg)
        assert isinstance(reply.body, m.StateReport)
        assert reply.seq != msg.seq
        assert second.stats.stale_replies >= 1
        assert second.stats.rekeyed == 1
        assert second.replies_to(msg) == 1
        # The GetState was executed (once) under its new seq.
        assert va.agent(0, 1).counters.executed == executed_before + 1


async def test_same_first_seq_within_the_window_is_executed_by_a_conforming_tile() -> None:
    # The tile compares the request: a GetState under the Hold's (HOST, seq) is new.
    async with _array(2, 2, stale_tile=False) as va:
        await _enumerated(va)
        async with HostSession(va.host, retry=DEFAULT_RETRY, first_seq=100) as first:
            await ArrayClient(first, grid=(2, 2)).hold((0, 1))
            executed_before = va.agent(0, 1).counters.executed
        async with HostSession(va.host, retry=DEFAULT_RETRY, first_seq=100) as second:
            msg = second.make(m.GetState(), dst=ArrayClient.address((0, 1)))
            assert msg.seq == 101
            reply = await second.exchange(msg)
        assert isinstance(reply.body, m.StateReport)
        assert reply.body.mode is TileMode.SAFE_HOLD
        assert reply.seq == msg.seq
        assert second.stats.stale_replies == 0
        assert second.stats.rekeyed == 0
        assert va.agent(0, 1).counters.executed == executed_before + 1


@pytest.mark.parametrize("stale_tile", [True, False])
async def test_ping_twice_with_the_same_seq_gets_its_own_nonce(stale_tile: bool) -> None:
    # `tilenet tile ping` twice in a row with colliding seqs: a stale tile's cached Pong
    # echoes the first nonce; the session must not take it for the second ping's answer.
    # A conforming tile sees another body and answers the second ping itself.
    async with _array(1, 2, stale_tile=stale_tile) as va:
        await _enumerated(va)
        async with HostSession(va.host, retry=DEFAULT_RETRY, first_seq=7) as first:
            pong1, _ = await ArrayClient(first, grid=(1, 2)).ping((0, 1), nonce=1)
        async with HostSession(va.host, retry=DEFAULT_RETRY, first_seq=7) as second:
            pong2, rtt = await ArrayClient(second, grid=(1, 2)).ping((0, 1), nonce=2)
        assert (pong1.nonce, pong2.nonce) == (1, 2)
        assert second.stats.rekeyed == (1 if stale_tile else 0)
        assert rtt < DEDUP_WINDOW_S


async def test_default_first_seq_is_random_and_explicit_one_is_kept() -> None:
    async with VirtualArray(1, 1) as va:
        firsts = set()
        for _ in range(8):
            async with HostSession(va.host) as s:
                firsts.add(s.make(m.Ping(), dst=0).seq)
        assert len(firsts) > 1
        async with HostSession(va.host, first_seq=0xFFFF) as s:
            assert s.make(m.Ping(), dst=0).seq == 0  # wraps
            assert s.make(m.Ping(), dst=0).seq == 1


async def test_array_client_open_passes_first_seq() -> None:
    async with ArrayClient.open("sim://1x1", first_seq=1234) as client:
        assert client.session.make(m.Ping(), dst=0).seq == 1235
        pong = await client.session.call(m.Ping(5), dst=LOCAL, expect=m.Pong)
        assert pong.nonce == 5
