"""Enumeration: coordinates and mounting yaw learned from Assign and its arrival port."""

from __future__ import annotations

import asyncio

import pytest
from agent_harness import Host, enumerate_array

import firmware_proto as fp
from firmware_proto import messages as m
from sim.virtual_array import VirtualArray, VirtualArrayConfig
from tilenet.geometry import ArrayGeometry

pytestmark = [pytest.mark.asyncio, pytest.mark.looptime]


def _config(rows: int, cols: int, yaws: dict[tuple[int, int], int]) -> VirtualArrayConfig:
    geom = ArrayGeometry(rows=rows, cols=cols).with_yaws(yaws)
    return VirtualArrayConfig(array=geom)


@pytest.mark.parametrize(
    ("rows", "cols", "yaws"),
    [
        (2, 2, {(0, 1): 1}),
        (3, 3, {(1, 1): 1, (2, 0): 2, (0, 2): 3}),
        (4, 4, {(2, 1): 1}),
    ],
)
async def test_coordinates_and_yaw_are_learned(
    rows: int, cols: int, yaws: dict[tuple[int, int], int]
) -> None:
    async with VirtualArray(rows, cols, _config(rows, cols, yaws)) as va, Host(va.host) as host:
        await asyncio.sleep(0.05)
        assert all(a.state.address == fp.UNASSIGNED for _, a in va.tiles())
        reply = await enumerate_array(host, rows, cols)
        assert isinstance(reply.body, m.Ack)
        for (r, c), agent in va.tiles():
            assert agent.state.coord == (r, c)
            assert agent.state.yaw_turns == yaws.get((r, c), 0), (r, c)
            assert agent.state.root == fp.tile_address(0, 0)
        # Every tile reported its neighbours to the host once assigned.
        reports = {x.src: x.body for x in host.inbox if isinstance(x.body, m.NeighbourReport)}
        assert set(reports) == {fp.tile_address(r, c) for r in range(rows) for c in range(cols)}


async def test_rotated_tile_hears_west_neighbour_on_its_north_port() -> None:
    """A tile mounted a quarter turn CCW faces array W with its physical N port."""
    async with VirtualArray(1, 2, _config(1, 2, {(0, 1): 1})) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 2)
        east = va.agent(0, 1)
        assert east.state.yaw_turns == 1
        report = await host.request(m.GetNeighbours(), fp.tile_address(0, 1))
        body = report.body
        assert isinstance(body, m.NeighbourReport)
        assert body.yaw == 1
        n, e, s, w = fp.Port.N, fp.Port.E, fp.Port.S, fp.Port.W
        # Physical port N carries the link to (0, 0); the sender used its physical E port.
        assert body.neighbour[n] == fp.tile_address(0, 0)
        assert body.neighbour_port[n] == int(e)
        assert body.link_up[n]
        assert not body.link_up[e]
        assert not body.link_up[s]
        assert not body.link_up[w]
        assert not any(body.miswired)


async def test_miswired_assign_is_reported_not_obeyed() -> None:
    async with VirtualArray(1, 2) as va, Host(va.host) as host:
        await enumerate_array(host, 1, 2)
        east = va.agent(0, 1)
        # A contradicting Assign (claims we are south of (0, 0)) on our W port.
        bogus = fp.Message(
            m.Assign(direction=fp.Port.S, sender_port=1, root=0),
            seq=999,
            src=fp.tile_address(0, 0),
            dst=fp.LOCAL,
            hops=1,
            hop_limit=1,
        )
        east._on_message(east.state.ports[fp.Port.W], bogus, asyncio.get_running_loop().time())
        assert east.state.coord == (0, 1)
        assert east.state.ports[fp.Port.W].miswired


async def test_restarted_tile_is_enumerated_again_by_its_neighbours() -> None:
    async with VirtualArray(2, 2) as va, Host(va.host) as host:
        await enumerate_array(host, 2, 2)
        va.kill((1, 1))
        await asyncio.sleep(0.5)
        va.restart((1, 1))
        await asyncio.sleep(0.5)
        assert va.agent(1, 1).state.coord == (1, 1)
        pong = await host.request(m.Ping(5), fp.tile_address(1, 1))
        assert isinstance(pong.body, m.Pong)
        assert pong.body.nonce == 5
