"""The array as the host learns it: tiles, their mounting, their links — and what is wrong.

Pure data and pure judgement (no I/O): :func:`build_topology` takes the
``NeighbourReport`` and ``Info`` of every tile that answered and, optionally,
the grid the host expects, and classifies every link of every tile:

* ``OK`` — the link is up and both ends agree: tile A's physical port p faces
  array direction d (from A's yaw), the tile heard there is A's grid neighbour
  in direction d, and that tile reports A on a port that faces back (−d);
* ``DOWN`` — a neighbour is expected there (inside the grid, or it was heard
  before) but the link is not usable: cut, unplugged, or the tile is missing;
* ``EDGE`` — nothing is expected: the array edge (or an unknown grid size and
  no neighbour heard);
* ``MISWIRED`` — the two ends disagree (cables swapped or in the wrong port),
  or the tile itself flagged a contradicting Assign on that port;
* ``UNASSIGNED`` — something is heard but it has no coordinate (it was never
  enumerated: e.g. it sits behind a miswired cable).

Ports are **physical** (the tile's own N, E, S, W); directions are **array**
directions (N = row − 1, E = col + 1). Yaw in quarter turns CCW.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from firmware_proto import messages as m
from firmware_proto.addresses import (
    UNASSIGNED,
    Port,
    direction_of_port,
    is_tile_address,
    neighbour_coord,
    opposite,
    tile_address,
    tile_coord,
)
from firmware_proto.header import PROTOCOL_VERSION
from firmware_proto.messages import SCHEMA_FINGERPRINT
from tilenet.aliases import TileIndex

__all__ = ["ArrayTopology", "LinkRecord", "LinkStatus", "TileRecord", "build_topology"]

_CARDINAL = (Port.N, Port.E, Port.S, Port.W)


class LinkStatus(enum.Enum):
    """How one port of one tile looks from the host (see the module docstring)."""

    OK = "ok"
    DOWN = "down"
    EDGE = "edge"
    MISWIRED = "miswired"
    UNASSIGNED = "unassigned"


@dataclass(frozen=True, slots=True)
class LinkRecord:
    """One physical port of a tile: where it faces, what is behind it, and the verdict."""

    port: Port
    direction: Port
    up: bool
    neighbour: TileIndex | None
    neighbour_port: Port | None
    status: LinkStatus
    reason: str = ""


@dataclass(frozen=True, slots=True)
class TileRecord:
    """One tile that answered: identity, mounting, firmware, links by physical port."""

    coord: TileIndex
    yaw_turns: int
    links: tuple[LinkRecord, LinkRecord, LinkRecord, LinkRecord]
    info: m.Info | None = None

    @property
    def address(self) -> int:
        return tile_address(*self.coord)

    @property
    def yaw(self) -> float:
        """Mounting yaw, rad (CCW)."""
        return self.yaw_turns * math.pi / 2

    @property
    def version_ok(self) -> bool:
        """Same protocol version and message catalogue as this host (False if unknown)."""
        info = self.info
        return (
            info is not None
            and info.protocol_version == PROTOCOL_VERSION
            and info.schema_fingerprint == SCHEMA_FINGERPRINT
        )

    def link(self, direction: Port) -> LinkRecord | None:
        """The port facing array ``direction`` (None if no port does)."""
        for rec in self.links:
            if rec.direction is direction:
                return rec
        return None


@dataclass(frozen=True)
class ArrayTopology:
    """What discovery found. ``tiles`` by coordinate; ``grid`` (rows, cols) expected or inferred.

    ``missing``: coordinates inside the grid that did not answer. ``unreachable``:
    addresses reported by a neighbour that could not be asked.
    """

    root: TileIndex
    grid: tuple[int, int]
    tiles: Mapping[TileIndex, TileRecord]
    missing: tuple[TileIndex, ...] = ()
    unreachable: tuple[int, ...] = ()
    reports: Mapping[TileIndex, m.NeighbourReport] = field(default_factory=dict)

    @property
    def coords(self) -> tuple[TileIndex, ...]:
        return tuple(sorted(self.tiles))

    def __len__(self) -> int:
        return len(self.tiles)

    def links_with(self, status: LinkStatus) -> tuple[tuple[TileIndex, LinkRecord], ...]:
        """Every (tile, port) judged ``status``, row-major."""
        return tuple(
            (rc, rec) for rc in self.coords for rec in self.tiles[rc].links if rec.status is status
        )

    @property
    def miswired(self) -> tuple[tuple[TileIndex, LinkRecord], ...]:
        """Every (tile, port) judged MISWIRED, row-major."""
        return self.links_with(LinkStatus.MISWIRED)

    @property
    def down(self) -> tuple[tuple[TileIndex, LinkRecord], ...]:
        """Every (tile, port) judged DOWN, row-major."""
        return self.links_with(LinkStatus.DOWN)

    @property
    def complete(self) -> bool:
        """Every grid tile answered and no link is down or miswired."""
        return (
            not self.missing
            and not self.miswired
            and not self.down
            and len(self.tiles) == self.grid[0] * self.grid[1]
        )

    def yaw_grid(self) -> list[list[int | None]]:
        """Quarter turns per grid cell (None where no tile answered)."""
        rows, cols = self.grid
        return [
            [self.tiles[(r, c)].yaw_turns if (r, c) in self.tiles else None for c in range(cols)]
            for r in range(rows)
        ]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (what ``tilenet discover --json`` prints)."""
        tiles = []
        for rc in self.coords:
            t = self.tiles[rc]
            info = t.info
            tiles.append(
                {
                    "row": rc[0],
                    "col": rc[1],
                    "address": t.address,
                    "yaw_turns": t.yaw_turns,
                    "firmware": info.firmware if info else None,
                    "protocol_version": info.protocol_version if info else None,
                    "schema_fingerprint": info.schema_fingerprint if info else None,
                    "unique_id": info.unique_id.hex() if info else None,
                    "capabilities": info.capabilities if info else None,
                    "version_ok": t.version_ok,
                    "links": [
                        {
                            "port": rec.port.name,
                            "direction": rec.direction.name,
                            "up": rec.up,
                            "neighbour": list(rec.neighbour) if rec.neighbour else None,
                            "neighbour_port": rec.neighbour_port.name
                            if rec.neighbour_port is not None
                            else None,
                            "status": rec.status.value,
                            "reason": rec.reason,
                        }
                        for rec in t.links
                    ],
                }
            )
        return {
            "root": list(self.root),
            "grid": list(self.grid),
            "tiles": tiles,
            "missing": [list(rc) for rc in self.missing],
            "unreachable": list(self.unreachable),
            "miswired": [[rc[0], rc[1], rec.port.name] for rc, rec in self.miswired],
            "down": [[rc[0], rc[1], rec.port.name] for rc, rec in self.down],
            "complete": self.complete,
        }


def _coord_of(address: int) -> TileIndex | None:
    return tile_coord(address) if is_tile_address(address) else None


def build_topology(
    root: TileIndex,
    reports: Mapping[TileIndex, m.NeighbourReport],
    infos: Mapping[TileIndex, m.Info] | None = None,
    *,
    grid: tuple[int, int] | None = None,
    unreachable: tuple[int, ...] = (),
) -> ArrayTopology:
    """Judge every link of every tile that answered (see the module docstring).

    ``grid`` (rows, cols) is what the host expects; None infers the bounding box
    of the tiles found (from row 0, col 0), so a missing tile on the far edge
    cannot be told from a smaller array.
    """
    infos = infos or {}
    if grid is None:
        rows = max((r for r, _ in reports), default=0) + 1
        cols = max((c for _, c in reports), default=0) + 1
        grid = (rows, cols)
    rows, cols = grid

    def inside(rc: TileIndex) -> bool:
        return 0 <= rc[0] < rows and 0 <= rc[1] < cols

    tiles: dict[TileIndex, TileRecord] = {}
    for rc, rep in reports.items():
        records: list[LinkRecord] = []
        for port in _CARDINAL:
            direction = direction_of_port(port, rep.yaw)
            expected = neighbour_coord(rc[0], rc[1], direction)
            up = bool(rep.link_up[port])
            heard = rep.neighbour[port]
            heard_rc = _coord_of(heard)
            nport = rep.neighbour_port[port]
            nb_port = Port(nport) if nport < 4 else None
            status, reason = _judge(
                rc,
                port,
                direction,
                expected,
                up,
                heard,
                heard_rc,
                nb_port,
                bool(rep.miswired[port]),
                reports,
                inside(expected),
            )
            records.append(LinkRecord(port, direction, up, heard_rc, nb_port, status, reason))
        tiles[rc] = TileRecord(rc, rep.yaw, tuple(records), infos.get(rc))  # type: ignore[arg-type]
    missing = tuple((r, c) for r in range(rows) for c in range(cols) if (r, c) not in tiles)
    return ArrayTopology(root, grid, tiles, missing, unreachable, dict(reports))


def _judge(
    rc: TileIndex,
    port: Port,
    direction: Port,
    expected: TileIndex,
    up: bool,
    heard: int,
    heard_rc: TileIndex | None,
    nb_port: Port | None,
    flagged: bool,
    reports: Mapping[TileIndex, m.NeighbourReport],
    expected_inside: bool,
) -> tuple[LinkStatus, str]:
    if flagged:
        return LinkStatus.MISWIRED, "the tile saw a contradicting Assign on this port"
    if heard_rc is not None and heard_rc != expected:
        return (
            LinkStatus.MISWIRED,
            f"port {port.name} faces {direction.name} toward {expected} but hears {heard_rc}",
        )
    if heard_rc is not None:
        peer = reports.get(heard_rc)
        if peer is not None and nb_port is not None:
            back = direction_of_port(nb_port, peer.yaw)
            if back is not opposite(direction):
                return (
                    LinkStatus.MISWIRED,
                    f"{heard_rc} port {nb_port.name} faces {back.name}, not "
                    f"{opposite(direction).name}",
                )
            if peer.neighbour[nb_port] not in (tile_address(*rc), UNASSIGNED):
                return (
                    LinkStatus.MISWIRED,
                    f"{heard_rc} port {nb_port.name} hears 0x{peer.neighbour[nb_port]:04x}",
                )
        if up:
            return LinkStatus.OK, ""
        return LinkStatus.DOWN, f"link to {heard_rc} is not usable"
    if heard != UNASSIGNED:
        return LinkStatus.MISWIRED, f"hears a non-tile address 0x{heard:04x}"
    if up:
        return LinkStatus.UNASSIGNED, "a tile without a coordinate is heard here"
    if expected_inside:
        return LinkStatus.DOWN, f"no link to {expected}"
    return LinkStatus.EDGE, ""
