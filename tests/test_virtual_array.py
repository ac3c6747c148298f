"""Integration tests of the virtual array through the real host side (virtual time).

Everything here talks to the array as a host program does: a HostSession on the
host's USB Link and the ArrayClient's enumeration and discovery (what ``tilenet
discover`` runs). The agent engineer's tests cover single-agent rules and small
forwarding cases; these cover whole arrays.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import pytest

from firmware_proto.addresses import Port
from firmware_proto.enums import Fault, NackCode, TileMode
from firmware_proto.link import open_link
from firmware_proto.session import HostSession, Nacked
from sim.bus import FaultModel
from sim.virtual_array import (
    Rewire,
    SimArrayLink,
    VirtualArray,
    VirtualArrayConfig,
    run_virtual,
    swapped_ports,
)
from tilenet.agent import AgentConfig
from tilenet.aliases import NEUTRAL_POSE
from tilenet.geometry import ArrayGeometry
from tilenet.host import DEFAULT_RETRY, ArrayClient, LinkStatus

Coord = tuple[int, int]

_AGENT = AgentConfig()
#: Long enough after a cut for both ends to declare the link down (no frame heard
#: for link_timeout, noticed at the next housekeeping).
LINK_DOWN_WAIT = _AGENT.link_timeout + _AGENT.neighbour_period + 0.05
F = TypeVar("F", bound=Callable[..., Any])


def virtual_time(test: F) -> F:
    """An asyncio test on the looptime loop (virtual time, starts at 0)."""
    return pytest.mark.looptime(pytest.mark.asyncio(test))  # type: ignore[no-any-return]


def _yawed(rows: int, cols: int, yaws: dict[Coord, int]) -> VirtualArrayConfig:
    return VirtualArrayConfig(array=ArrayGeometry(rows=rows, cols=cols).with_yaws(yaws))


@virtual_time
async def test_enumeration_finds_a_4x4_with_one_tile_rotated_a_quarter_turn() -> None:
    async with (
        VirtualArray(4, 4, _yawed(4, 4, {(1, 2): 1})) as va,
        HostSession(va.host, retry=DEFAULT_RETRY) as session,
    ):
        client = ArrayClient(session, grid=(4, 4))
        await client.enumerate()
        topo = await client.discover()
        assert topo.complete, (topo.missing, topo.miswired, topo.down)
        assert topo.coords == tuple((r, c) for r in range(4) for c in range(4))
        expected = [[0] * 4 for _ in range(4)]
        expected[1][2] = 1
        assert topo.yaw_grid() == expected
        rotated = topo.tiles[(1, 2)]
        assert rotated.yaw == pytest.approx(math.pi / 2)
        # Its physical N port faces array W, toward (1, 1), whose E port is at the other end.
        north = rotated.links[Port.N]
        assert north.direction is Port.W
        assert north.neighbour == (1, 1)
        assert north.neighbour_port is Port.E
        assert all(t.version_ok for t in topo.tiles.values())
        # A pose in the array frame is solved in the rotated tile's frame: same array δ.
        taken = await client.set_pose((1, 2), (0.4, 0.25, 100.0))
        await asyncio.sleep(2.0)
        pose = va.poses()[1, 2]
        assert taken.delta == pytest.approx(0.4, abs=1e-6)
        assert pose[:2] == pytest.approx([0.4, 0.25], abs=2e-3)  # rad: a few encoder counts
        assert pose[2] == pytest.approx(100.0, abs=0.1)  # mm
        assert va.agent(1, 2).state.yaw_turns == 1


@virtual_time
@pytest.mark.parametrize(
    "cut",
    [((0, 0), (0, 1)), ((0, 0), (1, 0)), ((1, 1), (1, 2)), ((2, 3), (3, 3))],
    ids=["root-east", "root-south", "interior", "far-corner"],
)
async def test_every_tile_is_reached_with_one_link_cut(cut: tuple[Coord, Coord]) -> None:
    async with VirtualArray(4, 4) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(4, 4))
        await client.enumerate()
        va.cut(*cut)
        await asyncio.sleep(LINK_DOWN_WAIT)
        for r in range(4):
            for c in range(4):
                pong, _ = await client.ping((r, c), nonce=17 * r + c)
                assert pong.nonce == 17 * r + c
        topo = await client.discover()
        assert len(topo) == 16
        assert not topo.missing
        down = {(rc, rec.direction) for rc, rec in topo.down}
        a, b = cut
        toward_b = Port.E if b[1] > a[1] else Port.S
        toward_a = Port.W if toward_b is Port.E else Port.N
        assert down == {(a, toward_b), (b, toward_a)}
        assert not topo.miswired


@virtual_time
async def test_acked_commands_all_arrive_once_at_1e4_byte_error_rate_on_every_link() -> None:
    faults = FaultModel(byte_corrupt_rate=1e-4)
    cfg = VirtualArrayConfig(faults=faults, usb_faults=faults, seed=11)
    rng = np.random.default_rng(5)
    async with VirtualArray(4, 4, cfg) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(4, 4))
        await client.enumerate()
        await asyncio.sleep(0.3)
        before = {rc: a.state.counters.executed for rc, a in va.tiles()}
        sent: dict[Coord, int] = dict.fromkeys(before, 0)
        for i in range(240):
            rc = (int(rng.integers(4)), int(rng.integers(4)))
            r_mm = 80.0 + 20.0 * float(rng.random())
            if i % 3 == 0:
                await client.set_pose(rc, (float(rng.uniform(-3, 3)), 0.1, r_mm))
            elif i % 3 == 1:
                await client.hold(rc)
            else:
                await client.vibrate(rc, amplitude=0.0)
            sent[rc] += 1
        after = {rc: a.state.counters.executed for rc, a in va.tiles()}
        # Every command acked (no exception above) and executed exactly once per tile,
        # retransmissions included; the faults were real and did cost retries.
        assert {rc: after[rc] - before[rc] for rc in after} == sent
        print(
            va.bus.counters(),
            session.stats,
            sum(a.counters.duplicates for _, a in va.tiles()),
            session.decoder.counters,
        )
        assert va.bus.counters().bytes_corrupted > 0
        assert session.stats.retransmissions > 0


@virtual_time
async def test_heartbeat_loss_puts_every_tile_in_latched_safe_hold() -> None:
    async with VirtualArray(3, 3) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(3, 3))
        await client.enumerate()
        await client.discover()
        async with client.keepalive(period_s=0.1):
            for rc in client.tiles():
                await client.set_pose(rc, (0.0, 0.0, 60.0))
            await asyncio.sleep(1.0)  # kept alive: nobody trips
            assert not any(a.watchdog.latched for _, a in va.tiles())
            assert all(a.watchdog.armed for _, a in va.tiles())
        await asyncio.sleep(0.7)  # heartbeats stopped > 0.5 s ago: every tile trips
        assert all(va.in_safe_hold().values())
        held = va.joint_angles()
        await asyncio.sleep(1.0)
        assert np.abs(va.joint_angles() - held).max() < 3 * 2 * math.pi / 16384
        for rc in client.tiles():
            state = await client.state(rc)
            assert state.mode is TileMode.SAFE_HOLD
            assert state.faults & Fault.WATCHDOG_LATCHED
        with pytest.raises(Nacked) as refused:
            await client.set_pose((2, 2), NEUTRAL_POSE)
        assert refused.value.code is NackCode.LATCHED
        await client.resume((2, 2))
        await client.set_pose((2, 2), NEUTRAL_POSE)


@virtual_time
async def test_missing_tile_is_reported_and_routed_around() -> None:
    cfg = VirtualArrayConfig(missing=frozenset({(1, 1)}))
    async with VirtualArray(3, 3, cfg) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        assert (1, 1) not in va.agents
        client = ArrayClient(session, grid=(3, 3))
        await client.enumerate()
        topo = await client.discover()
        assert topo.missing == ((1, 1),)
        assert len(topo) == 8
        assert not topo.complete
        assert not topo.miswired
        assert {rc for rc, _ in topo.down} == {(0, 1), (1, 0), (1, 2), (2, 1)}
        pong, _ = await client.ping((2, 2))
        assert pong.request_hops == 4
        assert np.isnan(va.joint_angles()[1, 1]).all()
        assert not np.isnan(va.joint_angles()[2, 2]).any()


@virtual_time
@pytest.mark.parametrize(
    "rewire",
    [swapped_ports((1, 1), Port.S, Port.W), (Rewire((0, 1), Port.W, Port.N),)],
    ids=["two-cables-swapped", "cable-in-wrong-port"],
)
async def test_miswired_cables_show_in_the_topology(rewire: tuple[Rewire, ...]) -> None:
    cfg = VirtualArrayConfig(rewire=rewire)
    async with VirtualArray(3, 3, cfg) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(3, 3))
        await client.enumerate()
        topo = await client.discover()
        assert topo.miswired, topo.to_dict()
        assert not topo.complete
        flagged = {rc for rc, _ in topo.miswired}
        assert rewire[0].tile in flagged or any(
            abs(rc[0] - rewire[0].tile[0]) + abs(rc[1] - rewire[0].tile[1]) == 1 for rc in flagged
        )
        assert va.wiring(rewire[0].tile)[rewire[0].actual] is not None


@virtual_time
async def test_a_correct_array_has_no_miswired_link() -> None:
    async with VirtualArray(3, 3) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, grid=(3, 3))
        await client.enumerate()
        topo = await client.discover()
        statuses = {rec.status for t in topo.tiles.values() for rec in t.links}
        assert statuses == {LinkStatus.OK, LinkStatus.EDGE}
        assert va.wiring((1, 1)) == {p: p for p in (Port.N, Port.E, Port.S, Port.W)}


def test_rewire_into_an_occupied_port_is_refused() -> None:
    with pytest.raises(ValueError, match="two cables"):
        VirtualArray(2, 2, VirtualArrayConfig(rewire=(Rewire((0, 0), Port.E, Port.S),)))


@virtual_time
async def test_usb_on_another_tile_and_stage_commit_through_the_client() -> None:
    cfg = VirtualArrayConfig(root=(1, 1))
    async with VirtualArray(3, 3, cfg) as va, HostSession(va.host, retry=DEFAULT_RETRY) as session:
        client = ArrayClient(session, root=(1, 1), grid=(3, 3))
        await client.enumerate()
        topo = await client.discover()
        assert topo.complete
        assert topo.root == (1, 1)
        poses = {rc: (0.0, 0.0, 70.0) for rc in topo.coords}
        batch, taken = await client.stage(poses)
        assert set(taken) == set(poses)
        await client.commit(batch, start_delay_us=20_000)
        await asyncio.sleep(2.5)
        assert va.poses()[..., 2] == pytest.approx(np.full((3, 3), 70.0), abs=0.2)
        starts = [a.state.last_commit_start for _, a in va.tiles()]
        assert None not in starts
        assert max(starts) - min(starts) < 1e-4


@virtual_time
async def test_sim_url_hook_runs_an_array_until_the_link_is_closed() -> None:
    link = await open_link("sim://2x3?seed=4&byte_error_rate=0")
    assert isinstance(link, SimArrayLink)
    array = link.array
    try:
        async with HostSession(link, retry=DEFAULT_RETRY) as session:
            client = ArrayClient(session, grid=(2, 3))
            await client.enumerate()
            topo = await client.discover()
            assert topo.complete
            assert len(topo) == 6
    finally:
        await link.close()
    assert not array.running
    assert all(d.energised for d in array.drivers.values())  # closed in safe hold
    assert not link.is_open


def test_a_seeded_faulty_run_is_deterministic() -> None:
    async def once() -> tuple[object, ...]:
        faults = FaultModel(byte_corrupt_rate=1e-3, frame_drop_rate=1e-3)
        cfg = VirtualArrayConfig(faults=faults, seed=3)
        async with VirtualArray(2, 2, cfg) as va, HostSession(va.host) as session:
            client = ArrayClient(session, grid=(2, 2))
            await client.enumerate()
            for i in range(20):
                await client.set_pose((1, 1), (0.1 * i, 0.1, 90.0))
                await asyncio.sleep(0.05)
            counters = va.bus.counters()
            return (
                va.now,
                counters,
                session.stats.retransmissions,
                va.joint_angles().round(12).tobytes(),
            )

    assert run_virtual(once) == run_virtual(once)


@virtual_time
async def test_sim_url_hook_options_yaw_and_usb_tile() -> None:
    link = await open_link("sim://3x3", yaws={(2, 0): 3}, root=(1, 1))
    try:
        async with HostSession(link, retry=DEFAULT_RETRY) as session:
            client = ArrayClient(session, root=(1, 1), grid=(3, 3))
            await client.enumerate()
            topo = await client.discover()
            assert topo.complete
            assert topo.tiles[(2, 0)].yaw_turns == 3
            assert sum(t.yaw_turns for t in topo.tiles.values()) == 3
            assert topo.root == (1, 1)
            va = link.array  # type: ignore[attr-defined]
            measured, true = va.joint_angles(measured=True), va.joint_angles()
            assert np.abs(measured - true).max() <= 2 * math.pi / 16384  # one encoder count
    finally:
        await link.close()
    with pytest.raises(TypeError, match="unknown sim:// option"):
        await open_link("sim://1x1", colour="red")


@virtual_time
@pytest.mark.parametrize(("rows", "cols"), [(8, 5), (1, 7)])
async def test_non_square_arrays_are_discovered_whole(rows: int, cols: int) -> None:
    far = (rows - 1, cols - 1)
    async with (
        VirtualArray(rows, cols, _yawed(rows, cols, {far: 2})) as va,
        HostSession(va.host, retry=DEFAULT_RETRY) as session,
    ):
        client = ArrayClient(session, grid=(rows, cols))
        await client.enumerate()
        topo = await client.discover()
        assert topo.complete
        assert len(topo) == rows * cols
        assert topo.tiles[far].yaw_turns == 2
        pong, _ = await client.ping(far)
        assert pong.request_hops == rows - 1 + cols - 1
