"""Enumeration: coordinates and mounting yaws learned over the links, reported to the host."""

from __future__ import annotations

import asyncio

from firmware_proto.addresses import direction_of_port, neighbour_coord, tile_address, tile_coord
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint, unsolicited_reporters
from firmware_proto.conformance.topology import Topology


@case(
    "enumeration.topology",
    clause=clause("enumeration"),
    title="enumeration gives every tile a consistent coordinate, yaw and neighbour table",
    budget_s=30.0,
)
async def topology(ep: Endpoint) -> None:
    rule = clause("enumeration")
    ep.session.drain_unsolicited()
    with ep.session.capture() as seen:
        await ep.enumerate()
        topo = await ep.discover()
        await asyncio.sleep(ep.options.quiet_s)
    row, col, _ = ep.options.root
    require(
        topo.root == tile_address(row, col),
        rule,
        "root address",
        expected=hex(tile_address(row, col)),
        got=hex(topo.root),
    )
    grid = ep.options.expected_grid
    if grid is not None:
        rows, cols = grid
        require(
            len(topo) == rows * cols,
            rule,
            "tiles found by GetNeighbours from the root",
            expected=rows * cols,
            got=f"{len(topo)}: {[tile_coord(a) for a in topo.tiles]}",
        )
    for tile in topo.tiles:
        _check_tile(topo, tile, rule)
    # Every enumeration has a fresh epoch, so every tile — assigned before or not
    # (a second run against the same array) — takes it and reports again (§7.4.4).
    reporters = unsolicited_reporters(seen)
    missing = sorted(tile_coord(a) for a in set(topo.tiles) - reporters)
    require(
        not missing,
        rule,
        "unsolicited NeighbourReport to the host from every tile once assigned",
        expected="every tile",
        got=f"none from {missing}",
    )


def _check_tile(topo: Topology, tile: int, rule: str) -> None:
    """One tile's NeighbourReport agrees with its neighbours' (yaw, links, ports)."""
    report = topo.reports[tile]
    here = tile_coord(tile)
    require(
        not any(report.miswired),
        rule,
        f"tile {here} miswired flags",
        expected="none",
        got=report.miswired,
    )
    for port, other in topo.neighbours(tile).items():
        there = tile_coord(other)
        facing = direction_of_port(port, report.yaw)
        require(
            neighbour_coord(*here, facing) == there,
            rule,
            f"tile {here} yaw {report.yaw}: neighbour on physical port {port}",
            expected=f"{neighbour_coord(*here, facing)} (array direction {facing.name})",
            got=there,
        )
        require(
            report.link_up[port],
            rule,
            f"tile {here} link_up[{port}] toward {there}",
            expected=True,
            got=False,
        )
        back = topo.reports.get(other)
        if back is None:
            continue
        require(
            tile in back.neighbour,
            rule,
            f"tile {there} lists {here} as a neighbour",
            expected=hex(tile),
            got=[hex(a) for a in back.neighbour],
        )
        peer_port = back.neighbour.index(tile)
        if report.neighbour_port[port] != 255:
            require(
                report.neighbour_port[port] == peer_port,
                rule,
                f"tile {here} neighbour_port[{port}]",
                expected=peer_port,
                got=report.neighbour_port[port],
            )
