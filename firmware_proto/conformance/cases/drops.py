"""Undeliverable unicasts (§9.1.2, §9.1.4): dropped at the hop limit or with no route,
nacked HOP_LIMIT / NO_ROUTE (detail = the frame's dst) when asked, counted in route_drops."""

from __future__ import annotations

import dataclasses

from firmware_proto import messages as m
from firmware_proto.addresses import tile_address, tile_coord
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.conformance.expect import expect_pong_from
from firmware_proto.conformance.topology import manhattan
from firmware_proto.enums import NackCode
from firmware_proto.header import Flags

#: Hop limit of the frame to an absent tile: small, so it cannot wander for 128 hops.
_ABSENT_HOP_LIMIT = 8


async def _route_drops(ep: Endpoint) -> dict[int, int]:
    return {t: (await ep.state(t)).route_drops for t in ep.tiles}


async def _ping(ep: Endpoint, dst: int, hop_limit: int, nonce: int) -> tuple[m.Message, int]:
    """A Ping with ACK_REQUESTED and ``hop_limit``: the reply frame (Pong or a Nack) and
    how many copies were sent (retransmissions on a slow link each get dropped too)."""
    request = ep.session.make(m.Ping(nonce), dst=dst, flags=Flags.ACK_REQUESTED)
    before = ep.session.stats.retransmissions
    reply = await ep.session.exchange(dataclasses.replace(request, hop_limit=hop_limit))
    return reply, 1 + ep.session.stats.retransmissions - before


def _require_counted(
    before: dict[int, int],
    after: dict[int, int],
    nacker: int,
    sends: int,
    rule: str,
    what: str,
) -> None:
    grew = {t: after[t] - before[t] for t in before if after[t] != before[t]}
    ok = set(grew) == {nacker} and 1 <= grew[nacker] <= sends
    require(
        ok,
        rule,
        f"StateReport.route_drops growth after {what} ({sends} cop{'y' if sends == 1 else 'ies'})",
        expected=f"+1..{sends} on the nacking tile {tile_coord(nacker)} only",
        got={tile_coord(t): d for t, d in grew.items()} or "no growth",
    )


@case(
    "forwarding.hop_limit",
    clause=clause("forwarding.drops"),
    title="a unicast that reaches its hop limit short of its dst is nacked HOP_LIMIT and counted",
    multi_tile=True,
)
async def hop_limit(ep: Endpoint) -> None:
    rule = clause("forwarding.drops")
    far = ep.topology.farthest
    distance = manhattan(ep.root, far)
    reach = ep.session.make(m.Ping(0x4090_0001), dst=far, flags=Flags.ACK_REQUESTED)
    await expect_pong_from(
        ep,
        dataclasses.replace(reach, hop_limit=distance),
        rule,
        f"reply to a Ping to {tile_coord(far)} with hop_limit = its distance {distance}",
    )
    before = await _route_drops(ep)
    reply, sends = await _ping(ep, far, distance - 1, 0x4090_0002)
    body = reply.body
    require(
        isinstance(body, m.Nack) and body.code == NackCode.HOP_LIMIT and body.detail == far,
        rule,
        f"reply to a Ping to {tile_coord(far)} with hop_limit {distance - 1}",
        expected=f"Nack HOP_LIMIT, detail 0x{far:04x}",
        got=f"{body!r} from {tile_coord(reply.src)}",
    )
    require(
        manhattan(ep.root, reply.src) == distance - 1,
        rule,
        "distance of the nacking tile from the root",
        expected=distance - 1,
        got=manhattan(ep.root, reply.src),
    )
    after = await _route_drops(ep)
    _require_counted(before, after, reply.src, sends, rule, "the HOP_LIMIT drop")


@case(
    "forwarding.no_route",
    clause=clause("forwarding.drops"),
    title="a unicast to a tile that is not there is nacked NO_ROUTE or HOP_LIMIT and counted",
)
async def no_route(ep: Endpoint) -> None:
    rule = clause("forwarding.drops")
    rows, cols = ep.topology.shape
    absent = tile_address(min(rows + 2, 254), min(cols + 2, 254))
    before = await _route_drops(ep)
    reply, sends = await _ping(ep, absent, _ABSENT_HOP_LIMIT, 0x4090_0003)
    body = reply.body
    require(
        isinstance(body, m.Nack)
        and body.code in (NackCode.NO_ROUTE, NackCode.HOP_LIMIT)
        and body.detail == absent,
        rule,
        f"reply to a Ping to absent tile {tile_coord(absent)} (hop_limit {_ABSENT_HOP_LIMIT})",
        expected=f"Nack NO_ROUTE or HOP_LIMIT, detail 0x{absent:04x}",
        got=f"{body!r} from {tile_coord(reply.src)}",
    )
    require(
        reply.src in ep.tiles,
        rule,
        "the Nack's src",
        expected="a tile of the array",
        got=f"0x{reply.src:04x}",
    )
    after = await _route_drops(ep)
    _require_counted(before, after, reply.src, sends, rule, "the undeliverable Ping")
