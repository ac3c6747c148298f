"""The array as the host learns it from the wire: who answers, where, linked to whom.

Discovery is a breadth-first walk of GetNeighbours from the enumeration root:
every address a tile reports on one of its ports is asked in turn. It only uses
unicast forwarding, so a topology found this way is one the host can address.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from firmware_proto import messages as m
from firmware_proto.addresses import UNASSIGNED, is_tile_address, tile_coord

__all__ = ["Topology", "manhattan"]


def manhattan(a: int, b: int) -> int:
    """Grid distance (links on a shortest path) between tile addresses ``a`` and ``b``."""
    (r0, c0), (r1, c1) = tile_coord(a), tile_coord(b)
    return abs(r1 - r0) + abs(c1 - c0)


@dataclass(frozen=True)
class Topology:
    """Tiles found by discovery. ``reports`` maps tile address → its NeighbourReport.

    Ports in reports are **physical** (the tile's own N, E, S, W).
    """

    root: int
    reports: Mapping[int, m.NeighbourReport]

    @property
    def tiles(self) -> tuple[int, ...]:
        """Every tile address, in address order (row-major)."""
        return tuple(sorted(self.reports))

    def __len__(self) -> int:
        return len(self.reports)

    def __iter__(self) -> Iterator[int]:
        return iter(self.tiles)

    @property
    def coords(self) -> tuple[tuple[int, int], ...]:
        return tuple(tile_coord(a) for a in self.tiles)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the bounding box of the tiles found."""
        rows = [r for r, _ in self.coords]
        cols = [c for _, c in self.coords]
        return (max(rows) - min(rows) + 1, max(cols) - min(cols) + 1)

    @property
    def is_multi_tile(self) -> bool:
        return len(self.reports) > 1

    @property
    def farthest(self) -> int:
        """The tile most links from the root (highest address on ties)."""
        return max(self.tiles, key=lambda a: (manhattan(self.root, a), a))

    def neighbours(self, tile: int) -> dict[int, int]:
        """Physical port → neighbour address, for the ports with a tile behind them."""
        report = self.reports[tile]
        return {
            port: addr
            for port, addr in enumerate(report.neighbour)
            if addr != UNASSIGNED and is_tile_address(addr)
        }

    def port_toward(self, tile: int, neighbour: int) -> int | None:
        """``tile``'s physical port whose far end is ``neighbour``, or None."""
        for port, addr in self.neighbours(tile).items():
            if addr == neighbour:
                return port
        return None
