"""Forwarding, flooding, fail-over and the routing-related faulty variants."""

from __future__ import annotations

import asyncio

import pytest
from agent_harness import Host, enumerate_array

import firmware_proto as fp
from firmware_proto import messages as m
from firmware_proto.enums import NackCode
from firmware_proto.header import Flags
from sim.bus import FaultModel
from sim.virtual_array import VirtualArray, VirtualArrayConfig
from tilenet.agent import AgentConfig, AgentFaults

pytestmark = [pytest.mark.asyncio, pytest.mark.looptime]

_CFG = AgentConfig()
#: Long enough for both ends of a cut link to declare it down.
LINK_DOWN_WAIT = _CFG.link_timeout + _CFG.neighbour_period + 0.05


async def test_forwarding_reaches_the_far_corner() -> None:
    async with VirtualArray(4, 4) as va, Host(va.host) as host:
        await enumerate_array(host, 4, 4)
        far = fp.tile_address(3, 3)
        reply = await host.request(m.Ping(99), far)
        assert isinstance(reply.body, m.Pong)
        assert reply.body.nonce == 99
        assert reply.body.request_hops == 6
        assert reply.src == far
        # Every tile on the way forwarded, none executed it.
        assert va.agent(3, 3).state.counters.executed >= 1
        assert all(a.counters.route_drops == 0 for _, a in va.tiles())


async def test_broadcast_reaches_every_tile_exactly_once() -> None:
    async with VirtualArray(4, 4) as va, Host(va.host) as host:
        await enumerate_array(host, 4, 4)
        before = {rc: a.state.counters.executed for rc, a in va.tiles()}
        await host.send(m.Ping(1), fp.BROADCAST)
        await asyncio.sleep(0.1)
        after = {rc: a.state.counters.executed for rc, a in va.tiles()}
        assert all(after[rc] - before[rc] == 1 for rc in before), (before, after)
        # The grid has loops: interior tiles saw copies and dropped them.
        assert sum(a.counters.flood_duplicates for _, a in va.tiles()) > 0
        # Broadcasts are never answered.
        assert not any(seq for seq in host.replies if seq == host.seq)


async def test_every_tile_is_reached_with_a_link_cut() -> None:
    async with VirtualArray(4, 4) as va, Host(va.host) as host:
        await enumerate_array(host, 4, 4)
        va.cut((0, 0), (0, 1))
        va.cut((1, 2), (2, 2))
        await asyncio.sleep(LINK_DOWN_WAIT)
        assert fp.Port.E not in va.agent(0, 0).state.links_up
        for r in range(4):
            for c in range(4):
                reply = await host.request(m.Ping(r * 4 + c), fp.tile_address(r, c))
                assert isinstance(reply.body, m.Pong)
                assert reply.body.nonce == r * 4 + c
        before = {rc: a.state.counters.executed for rc, a in va.tiles()}
        await host.send(m.Heartbeat(), fp.BROADCAST)
        await asyncio.sleep(0.1)
        assert all(a.state.counters.executed - before[rc] == 1 for rc, a in va.tiles())


async def test_link_disable_reroutes_like_a_cut() -> None:
    async with VirtualArray(2, 2) as va, Host(va.host) as host:
        await enumerate_array(host, 2, 2)
        root = fp.tile_address(0, 0)
        reply = await host.request(m.LinkDisable(int(fp.Port.E), True), root)
        assert isinstance(reply.body, m.Ack)
        await asyncio.sleep(LINK_DOWN_WAIT)
        reply = await host.request(m.Ping(3), fp.tile_address(0, 1))
        assert isinstance(reply.body, m.Pong)
        assert reply.body.request_hops == 3  # S, E, N around the disabled link
        await host.request(m.LinkDisable(int(fp.Port.E), False), root)
        await asyncio.sleep(2 * _CFG.neighbour_period + 0.05)
        reply = await host.request(m.Ping(4), fp.tile_address(0, 1))
        assert isinstance(reply.body, m.Pong)
        assert reply.body.request_hops == 1


async def test_link_disable_is_refused_without_the_capability() -> None:
    cfg = VirtualArrayConfig(agent=AgentConfig(capabilities=0))
    async with VirtualArray(1, 1, cfg) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        reply = await host.request(m.LinkDisable(0, True), fp.tile_address(0, 0))
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.NOT_CAPABLE


async def test_unreachable_destination_is_nacked_no_route() -> None:
    async with VirtualArray(2, 2) as va, Host(va.host) as host:
        await enumerate_array(host, 2, 2)
        reply = await host.request(m.Ping(), fp.tile_address(5, 5))
        assert isinstance(reply.body, m.Nack)
        assert reply.body.code is NackCode.NO_ROUTE
        assert va.agent(0, 0).counters.route_drops == 1


async def test_hop_limit_is_enforced() -> None:
    async with VirtualArray(1, 4) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 4)
        seq = await host.send(
            m.Ping(), fp.tile_address(0, 3), flags=Flags.ACK_REQUESTED, hop_limit=2
        )
        await asyncio.sleep(0.1)
        nack = host.replies[seq][0]
        assert isinstance(nack.body, m.Nack)
        assert nack.body.code is NackCode.HOP_LIMIT
        assert nack.src == fp.tile_address(0, 2)


async def test_version_mismatch_and_unknown_type_are_nacked() -> None:
    async with VirtualArray(1, 1) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        me = fp.tile_address(0, 0)
        bad = fp.Header(
            2, m.Ping.TYPE, fp.messages.SCHEMA_TAGS[m.Ping.TYPE], 1, 77, fp.HOST, me, 0, 8
        )
        from firmware_proto.codec import pack_body

        await va.host.send(fp.encode_frame(bad, pack_body(m.Ping(1))))
        unknown = fp.Header(1, 0x7E, 0, 1, 78, fp.HOST, me, 0, 8)
        await va.host.send(fp.encode_frame(unknown, b"\x90"))
        await asyncio.sleep(0.05)
        assert host.replies[77][0].body.code is NackCode.VERSION_MISMATCH  # type: ignore[attr-defined]
        assert host.replies[78][0].body.code is NackCode.UNKNOWN_TYPE  # type: ignore[attr-defined]
        counts = dict(zip(fp.ERROR_KINDS, va.agent(0, 0).state.decode_error_counts(), strict=True))
        assert counts["bad_version"] == 1
        assert counts["unknown_type"] == 1


@pytest.mark.parametrize("faulty", [False, True])
async def test_bad_crc_frames_are_ignored_and_counted(faulty: bool) -> None:
    cfg = VirtualArrayConfig(all_faults=AgentFaults(accept_bad_crc=faulty))
    async with VirtualArray(1, 1, cfg) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 1)
        frame = bytearray(
            fp.encode(fp.Message(m.Ping(5), seq=50, src=fp.HOST, dst=fp.tile_address(0, 0)))
        )
        frame[-2] ^= 0x01  # a bit of the CRC trailer (COBS keeps it non-zero)
        if frame[-2] == 0:
            frame[-2] = 0x55
        await va.host.send(bytes(frame))
        await asyncio.sleep(0.05)
        crc = va.agent(0, 0).state.decode_error_counts()[fp.ERROR_KINDS.index("crc")]
        assert crc == 1
        assert (50 in host.replies) is faulty


@pytest.mark.parametrize("faulty", [False, True])
async def test_forwarded_frames_never_go_back_out_of_the_arrival_port(faulty: bool) -> None:
    cfg = VirtualArrayConfig(all_faults=AgentFaults(forward_to_arrival_port=faulty))
    async with VirtualArray(1, 2, cfg) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 2)
        host.inbox.clear()
        await host.request(m.Ping(8), fp.tile_address(0, 1))
        await asyncio.sleep(0.05)
        echoed = [x for x in host.inbox if isinstance(x.body, m.Ping)]
        assert bool(echoed) is faulty


async def test_acked_commands_arrive_once_at_1e4_byte_error_rate() -> None:
    cfg = VirtualArrayConfig(faults=FaultModel(byte_corrupt_rate=1e-4), seed=7)
    async with VirtualArray(4, 4, cfg) as va, Host(va.host) as host:
        await enumerate_array(host, 4, 4, settle=0.5)
        before = sum(a.state.counters.executed for _, a in va.tiles())
        for i in range(150):
            rc = (i * 7 % 4, i * 3 % 4)
            reply = await host.request(
                m.SetPose(0.0, 0.0, 80.0 + i % 20), fp.tile_address(*rc), wait=0.1, retries=5
            )
            assert isinstance(reply.body, m.PoseTaken)
        # Every acked command ran exactly once, retransmissions included.
        assert sum(a.state.counters.executed for _, a in va.tiles()) - before == 150
        assert va.bus.counters().bytes_corrupted > 0
        crc_errors = sum(
            a.state.decode_error_counts()[fp.ERROR_KINDS.index("crc")] for _, a in va.tiles()
        )
        assert crc_errors > 0


async def test_intact_frame_of_unknown_type_is_forwarded_and_nacked_by_its_destination() -> None:
    async with VirtualArray(1, 3) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 3)
        far = fp.tile_address(0, 2)
        unknown = fp.Header(1, 0x7E, 0, 1, 91, fp.HOST, far, 0, 8)
        await va.host.send(fp.encode_frame(unknown, b"\x90"))
        await asyncio.sleep(0.05)
        nack = host.replies[91][0]
        assert isinstance(nack.body, m.Nack)
        assert nack.body.code is NackCode.UNKNOWN_TYPE
        assert nack.src == far
        assert nack.body.request_hops == 2


async def test_link_state_look_ahead_avoids_a_dead_end_at_the_edge() -> None:
    """2×3, cut (0,2)–(1,2): X-first from the root would dead-end at (0,2)."""
    async with VirtualArray(2, 3) as va, Host(va.host) as host:
        await enumerate_array(host, 2, 3)
        assert va.agent(0, 1).state.route.neighbour_links  # LinkState heard from neighbours
        va.cut((0, 2), (1, 2))
        await asyncio.sleep(LINK_DOWN_WAIT)
        assert va.agent(0, 1).state.route.neighbour_links[fp.Port.E] == frozenset({fp.Port.W})
        reply = await host.request(m.Ping(12), fp.tile_address(1, 2))
        assert isinstance(reply.body, m.Pong)
        assert reply.body.request_hops == 3  # E, S, E: (0,2) skipped by the look-ahead
