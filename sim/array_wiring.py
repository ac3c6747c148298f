"""How a virtual array is cabled: one UART per pair of edge-adjacent tiles, and mistakes.

A cable runs between array E of (r, c) and array W of (r, c + 1), and between
array S of (r, c) and array N of (r + 1, c); at each end it is plugged into the
*physical* port that faces that way given the tile's mounting yaw
(:func:`firmware_proto.addresses.port_of_direction`) — unless a :class:`Rewire`
plugs it somewhere else (a miswired array). :func:`wire_array` builds them on a
:class:`sim.bus.SimBus`; :func:`cable_directions` reads back where each cable of
a tile actually runs.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_proto.addresses import Port, neighbour_coord, port_of_direction
from firmware_proto.link import Link
from sim.bus import FaultModel, SimBus
from tilenet.aliases import TileIndex
from tilenet.geometry import ArrayGeometry

__all__ = [
    "HOST_NODE",
    "Rewire",
    "cable_directions",
    "swapped_ports",
    "tile_node",
    "wire_array",
]

#: Bus node name of the host.
HOST_NODE = "host"

_CARDINAL = (Port.N, Port.E, Port.S, Port.W)


def tile_node(row: int, col: int) -> str:
    """Bus node name of tile (row, col)."""
    return f"t{row}_{col}"


@dataclass(frozen=True)
class Rewire:
    """A wiring mistake: at ``tile``, the cable meant for physical port ``intended``
    is plugged into physical port ``actual`` (ports in the tile's own frame).

    Used in pairs to swap two cables at one tile (:func:`swapped_ports`), or alone
    to plug a cable into a port that should have stayed empty.
    """

    tile: TileIndex
    intended: Port
    actual: Port

    def __post_init__(self) -> None:
        if self.intended is Port.USB or self.actual is Port.USB:
            raise ValueError(f"Rewire at {self.tile}: only cardinal ports can be rewired")


def swapped_ports(tile: TileIndex, a: Port, b: Port) -> tuple[Rewire, Rewire]:
    """The cables of physical ports ``a`` and ``b`` of ``tile`` plugged into each other's port."""
    return (Rewire(tile, a, b), Rewire(tile, b, a))


@dataclass(frozen=True)
class CableSpec:
    """Every UART cable's ``baud`` (bit/s), ``latency`` (s) and fault model."""

    baud: float
    latency: float
    faults: FaultModel


def _plugs(rewire: tuple[Rewire, ...], rows: int, cols: int) -> dict[TileIndex, dict[Port, Port]]:
    plug: dict[TileIndex, dict[Port, Port]] = {}
    for rw in rewire:
        if not (0 <= rw.tile[0] < rows and 0 <= rw.tile[1] < cols):
            raise ValueError(f"rewired tile {rw.tile} is not a tile of {rows}×{cols}")
        plug.setdefault(rw.tile, {})[rw.intended] = rw.actual
    return plug


def wire_array(
    bus: SimBus, geom: ArrayGeometry, cable: CableSpec, rewire: tuple[Rewire, ...] = ()
) -> dict[TileIndex, dict[Port, Link | None]]:
    """Build every UART cable of a ``geom.rows × geom.cols`` array on ``bus``;
    return each tile's physical port → Link (ports without a cable absent)."""
    rows, cols = geom.rows, geom.cols
    plug = _plugs(rewire, rows, cols)
    links: dict[TileIndex, dict[Port, Link | None]] = {
        (r, c): {} for r in range(rows) for c in range(cols)
    }
    for r in range(rows):
        for c in range(cols):
            for direction, back in ((Port.E, Port.W), (Port.S, Port.N)):
                nb = neighbour_coord(r, c, direction)
                if not (nb[0] < rows and nb[1] < cols):
                    continue
                pa = port_of_direction(direction, geom.yaw_turns(r, c))
                pb = port_of_direction(back, geom.yaw_turns(*nb))
                pa = plug.get((r, c), {}).get(pa, pa)
                pb = plug.get(nb, {}).get(pb, pb)
                for rc, p in (((r, c), pa), (nb, pb)):
                    if p in links[rc]:
                        raise ValueError(f"rewire puts two cables into port {p.name} of {rc}")
                end_a, end_b = bus.cable(
                    tile_node(r, c),
                    tile_node(*nb),
                    a_port=pa.name,
                    b_port=pb.name,
                    baud=cable.baud,
                    latency=cable.latency,
                    faults=cable.faults,
                )
                links[(r, c)][pa] = end_a
                links[nb][pb] = end_b
    return links


def cable_directions(bus: SimBus, rc: TileIndex) -> dict[Port, Port | None]:
    """Physical port of tile ``rc`` → array direction its cable actually runs in
    (None: no cable)."""
    out: dict[Port, Port | None] = dict.fromkeys(_CARDINAL)
    node = tile_node(*rc)
    for name, cable in bus.cables.items():
        if cable.kind != "uart" or node not in (cable.a, cable.b):
            continue
        mine, other = (cable.a, cable.b) if cable.a == node else (cable.b, cable.a)
        port = Port[name.split(f"{mine}:")[1].split("-")[0]]
        r2, c2 = (int(x) for x in other[1:].split("_"))
        out[port] = _direction_between(rc, (r2, c2))
    return out


def _direction_between(a: TileIndex, b: TileIndex) -> Port:
    step = (b[0] - a[0], b[1] - a[1])
    return {(-1, 0): Port.N, (0, 1): Port.E, (1, 0): Port.S, (0, -1): Port.W}[step]
