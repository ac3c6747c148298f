"""The tile's own sheet (strain) check against its edge neighbours (§7.2, §7.2.1)."""

from __future__ import annotations

import math

from firmware_proto import messages as m
from firmware_proto.addresses import Port, neighbour_coord, tile_address, tile_coord
from firmware_proto.conformance.case import case, require
from firmware_proto.conformance.clauses import clause
from firmware_proto.conformance.endpoint import Endpoint
from firmware_proto.conformance.expect import expect_nack
from firmware_proto.enums import ConfigKey, NackCode

#: Tilt away from the neighbour: φ (rad) and r (mm). With the neighbour at neutral,
#: α ≈ 160.6 mm (``tilenet.workspace.material.alpha`` for this design: D = 261 mm,
#: E_W = 150 mm): over L = 150 mm at margin 0, under 1.45·L = 217.5 mm at 0.45.
_AWAY_PHI = 0.3
_AWAY_R = 90.0
#: δ (array frame) that tilts a tile away from its neighbour in each array direction.
_AWAY_DELTA = {Port.E: math.pi, Port.W: 0.0, Port.N: -math.pi / 2, Port.S: math.pi / 2}


def _edge_neighbour(ep: Endpoint) -> Port | None:
    """An array direction from the root with a tile of the array in it (E, W, S, N order)."""
    here = tile_coord(ep.root)
    for direction in (Port.E, Port.W, Port.S, Port.N):
        row, col = neighbour_coord(*here, direction)
        if 0 <= row <= 254 and 0 <= col <= 254 and tile_address(row, col) in ep.tiles:
            return direction
    return None


@case(
    "motion.strain_limit",
    clause=clause("motion.strain"),
    title="a target straining the sheet to an edge neighbour past the margin → Nack STRAIN_LIMIT",
    budget_s=25.0,
    multi_tile=True,
)
async def strain_limit(ep: Endpoint) -> None:
    rule = clause("motion.strain")
    tile = ep.root
    direction = _edge_neighbour(ep)
    require(direction is not None, rule, "an edge neighbour of the root", expected="one", got=None)
    assert direction is not None
    pose = (_AWAY_DELTA[direction], _AWAY_PHI, _AWAY_R)
    margin = await ep.config(tile, ConfigKey.STRAIN_MARGIN)
    await ep.settle(tile)
    before = await ep.state(tile)
    ep.touched(tile)
    await ep.set_config(tile, ConfigKey.STRAIN_MARGIN, 0.0)
    try:
        nack = await expect_nack(
            ep,
            tile,
            m.SetPose(*pose),
            NackCode.STRAIN_LIMIT,
            rule,
            what=f"SetPose{pose} tilted away from the {direction.name} neighbour, margin 0",
        )
        require(
            nack.detail == int(direction),
            rule,
            "Nack.detail (array direction of the strained neighbour)",
            expected=f"{int(direction)} ({direction.name})",
            got=nack.detail,
        )
        after = await ep.state(tile)
        require(
            after.joint_target == before.joint_target,
            rule,
            "joint targets after the STRAIN_LIMIT Nack (errors never move a motor)",
            expected=before.joint_target,
            got=after.joint_target,
        )
    finally:
        await ep.set_config(tile, ConfigKey.STRAIN_MARGIN, margin)
    taken = await ep.set_pose(tile, pose)  # within 1.45·L: accepted
    require(
        abs(taken.phi - _AWAY_PHI) < 1e-3,
        rule,
        f"PoseTaken φ with STRAIN_MARGIN {margin:g} restored",
        expected=_AWAY_PHI,
        got=taken.phi,
    )
