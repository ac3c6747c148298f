"""Routing's one-hop look-ahead from LinkState (§9.1.2, §9.4): no dead end at a cut edge link."""

from __future__ import annotations

import asyncio

from firmware_proto import messages as m
from firmware_proto.addresses import tile_address, tile_coord
from firmware_proto.conformance.case import CaseSkipped, case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.conformance.expect import expect_pong_from
from firmware_proto.conformance.topology import manhattan
from firmware_proto.enums import Capability

#: Time for the LinkState of the cut to reach the neighbours, s (sent on change, §9.4).
_LINK_STATE_S = 0.3


@case(
    "forwarding.look_ahead",
    clause=clause("forwarding.failover"),
    title="with the link under an X-first dead end cut, the look-ahead routes round it",
    multi_tile=True,
    budget_s=30.0,
)
async def look_ahead(ep: Endpoint) -> None:
    """Root (r, c); E = the east edge column of row r; cut (r, E)–(r+1, E); Ping
    (r+1, E). X first would reach (r, E), whose only other link is back west: a dead
    end. With its neighbours' LinkState, (r, E−1) skips it and goes south, then east:
    the grid distance in hops."""
    rule = clause("forwarding.failover")
    r, c = tile_coord(ep.root)
    tiles = {tile_coord(t) for t in ep.tiles}
    east = max(col for row, col in tiles if row == r)
    corner, below = (r, east), (r + 1, east)
    if east < c + 2 or not {corner, below, (r, east - 1), (r + 1, east - 1)} <= tiles:
        raise CaseSkipped("needs ≥ 2 columns east of the root, with a row below it")
    a, b = tile_address(*corner), tile_address(*below)
    for tile in (a, b):
        if not ep.has_capability(tile, Capability.LINK_DISABLE):
            raise CaseSkipped(f"tile {tile_coord(tile)} lacks Capability.LINK_DISABLE")
    port_a, port_b = ep.topology.port_toward(a, b), ep.topology.port_toward(b, a)
    if port_a is None or port_b is None:
        raise CaseSkipped(f"no link known between {corner} and {below}")
    ep.link_disabled(b, port_b)
    await ep.command(b, m.LinkDisable(port_b, disabled=True))
    ep.link_disabled(a, port_a)
    await ep.command(a, m.LinkDisable(port_a, disabled=True))
    await asyncio.sleep(_LINK_STATE_S)
    request = ep.session.make(m.Ping(0x10CA_0001), dst=b)
    what = f"Ping to {below} past the cut {corner}–{below}"
    pong = await expect_pong_from(ep, request, rule, what)
    distance = manhattan(ep.root, b)
    require(
        pong.request_hops == distance,
        rule,
        f"hops to {below} with {corner}–{below} cut (the grid distance)",
        expected=distance,
        got=pong.request_hops,
    )
