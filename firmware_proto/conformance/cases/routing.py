"""Forwarding on multi-tile endpoints: unicast to the farthest tile, flooding, fail-over.

Every case here also watches for frames that come back to the host with the
host's own source address (a forwarder sent a frame back out of the port it
arrived on — the root's arrival port for host frames is its USB port) and for
second replies to one request (a frame delivered twice).
"""

from __future__ import annotations

from firmware_proto import messages as m
from firmware_proto.addresses import tile_coord
from firmware_proto.conformance.case import CaseSkipped, case, require
from firmware_proto.conformance.cases.reliability import executed_per_read
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.conformance.expect import expect_pong_from
from firmware_proto.conformance.topology import manhattan
from firmware_proto.enums import Capability


def _no_echo(ep: Endpoint, echoes_before: int, rule: str) -> None:
    echoes = ep.session.stats.echoes - echoes_before
    require(
        echoes == 0,
        rule,
        "frames with the host's own source address received back at the host",
        expected=0,
        got=echoes,
    )


@case(
    "forwarding.farthest",
    clause=clause("forwarding.unicast"),
    title="unicast reaches the farthest tile by a shortest path and is answered once",
    multi_tile=True,
)
async def farthest(ep: Endpoint) -> None:
    rule = clause("forwarding.unicast")
    far = ep.topology.farthest
    distance = manhattan(ep.root, far)
    echoes = ep.session.stats.echoes
    request = ep.session.make(m.Ping(0xFA2_7E57), dst=far)
    got = await expect_pong_from(
        ep, request, rule, f"reply from the farthest tile {tile_coord(far)}"
    )
    require(
        got.request_hops == distance,
        rule,
        "Pong.request_hops (dimension-order route, no faults)",
        expected=distance,
        got=got.request_hops,
    )
    state = await ep.state(far)
    del state
    await ep.quiet()
    replies = ep.session.replies_to(request)
    require(replies == 1, rule, "replies to one Ping", expected=1, got=replies)
    _no_echo(ep, echoes, rule)


@case(
    "forwarding.broadcast",
    clause=clause("forwarding.broadcast"),
    title="a broadcast reaches every tile exactly once, is never answered nor sent back",
    multi_tile=True,
    budget_s=20.0,
)
async def broadcast(ep: Endpoint) -> None:
    rule = clause("forwarding.broadcast")
    before: dict[int, tuple[int, int]] = {}
    for tile in ep.tiles:
        before[tile] = await executed_per_read(ep, tile)
        ep.touched(tile)
    echoes = ep.session.stats.echoes
    with ep.session.capture() as seen:
        sent = await ep.session.broadcast(m.Stop())
        await ep.quiet()
    answers = [f for f in seen if f.seq == sent.seq and f.src != ep.session.address]
    require(
        not answers,
        rule,
        "replies to a broadcast",
        expected="none",
        got=[f"{type(f.body).__name__} from 0x{f.src:04x}" for f in answers],
    )
    _no_echo(ep, echoes, rule)
    wrong: list[str] = []
    for tile in ep.tiles:
        count, per_read = before[tile]
        after = (await ep.state(tile)).executed
        if after - count != per_read + 1:
            wrong.append(f"{tile_coord(tile)}: +{after - count - per_read}")
    require(
        not wrong,
        rule,
        "times each tile executed one broadcast Stop (executed counter)",
        expected="1 on every tile",
        got=", ".join(wrong),
    )


@case(
    "forwarding.link_cut",
    clause=clause("forwarding.failover"),
    title="with a link disabled, unicast routes around it (LinkDisable capability)",
    multi_tile=True,
    budget_s=30.0,
)
async def link_cut(ep: Endpoint) -> None:
    rule = clause("forwarding.failover")
    topo = ep.topology
    rows, cols = topo.shape
    if rows < 2 or cols < 2:
        raise CaseSkipped(f"a {rows}×{cols} array has no second route")
    root = ep.root
    far = topo.farthest
    # The first hop of the X-first route toward the farthest tile.
    (r0, c0), (r1, c1) = tile_coord(root), tile_coord(far)
    step = (r0, c0 + (1 if c1 > c0 else -1)) if c1 != c0 else (r0 + (1 if r1 > r0 else -1), c0)
    hop = (step[0] << 8) | step[1]
    if hop not in topo.reports:
        raise CaseSkipped(f"no tile at {step}")
    for tile in (root, hop):
        if not ep.has_capability(tile, Capability.LINK_DISABLE):
            raise CaseSkipped(f"tile {tile_coord(tile)} lacks Capability.LINK_DISABLE")
    port_root = topo.port_toward(root, hop)
    port_hop = topo.port_toward(hop, root)
    if port_root is None or port_hop is None:
        raise CaseSkipped(f"no link known between {tile_coord(root)} and {step}")
    echoes = ep.session.stats.echoes
    # Far side first, while the link still carries its Ack; then the root's side.
    ep.link_disabled(hop, port_hop)
    await ep.command(hop, m.LinkDisable(port_hop, disabled=True))
    ep.link_disabled(root, port_root)
    await ep.command(root, m.LinkDisable(port_root, disabled=True))
    report = await ep.session.call(m.GetNeighbours(), dst=root, expect=m.NeighbourReport)
    require(
        not report.link_up[port_root],
        rule,
        f"root link_up[{port_root}] after LinkDisable",
        expected=False,
        got=True,
    )
    for target, least in ((hop, 3), (far, manhattan(root, far))):
        request = ep.session.make(m.Ping(0xC07 + target), dst=target)
        got = await expect_pong_from(
            ep, request, rule, f"Ping to {tile_coord(target)} around the cut link"
        )
        require(
            got.request_hops >= least,
            rule,
            f"hops to {tile_coord(target)} around the cut",
            expected=f"≥ {least}",
            got=got.request_hops,
        )
    _no_echo(ep, echoes, rule)
