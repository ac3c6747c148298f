"""Neighbour pose exchange and the material (strain) check.

Each tile tells the tile at the other end of every cardinal link its current
and target pose (``NeighbourPose``, dst LOCAL, array frame) on every change of
target and every ``neighbour_period`` seconds. The receiver files it under the
**array direction** of the arrival port, so the table is independent of how
either tile is mounted.

Before accepting a move, a tile checks its new target against each cardinal
neighbour's last announced target with
:func:`tilenet.workspace.material.pair_violation` and the array's single
``strain_margin`` (the coordinator uses the same value): α ≤ L·(1 + margin).
A neighbour not heard from for ``stale_after`` seconds is not checked (its link
is down; the coordinator's own check still applies). Diagonal neighbours are not
linked, so β is left to the coordinator.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_proto.addresses import Port
from tilenet.aliases import Pose, TileIndex
from tilenet.geometry import ArrayGeometry
from tilenet.workspace.material import MaterialViolation, pair_violation

__all__ = ["DIRECTION_OFFSET", "NeighbourPoseEntry", "NeighbourTable"]

#: Grid offset (drow, dcol) of the neighbour in each array direction.
DIRECTION_OFFSET: dict[Port, tuple[int, int]] = {
    Port.N: (-1, 0),
    Port.E: (0, 1),
    Port.S: (1, 0),
    Port.W: (0, -1),
}


@dataclass(frozen=True, slots=True)
class NeighbourPoseEntry:
    """What one neighbour last announced (array frame: δ rad, φ rad, r mm)."""

    address: int
    current: Pose
    target: Pose
    heard_at: float


class NeighbourTable:
    """Last announced poses by array direction, and the strain check against them."""

    __slots__ = ("entries", "stale_after")

    def __init__(self, stale_after: float) -> None:
        self.stale_after = stale_after
        self.entries: dict[Port, NeighbourPoseEntry] = {}

    def update(
        self, direction: Port, address: int, current: Pose, target: Pose, now: float
    ) -> None:
        self.entries[direction] = NeighbourPoseEntry(address, current, target, now)

    def forget(self, direction: Port) -> None:
        self.entries.pop(direction, None)

    def fresh(self, now: float) -> dict[Port, NeighbourPoseEntry]:
        """Entries heard within ``stale_after`` seconds of ``now``."""
        limit = self.stale_after
        return {d: e for d, e in self.entries.items() if now - e.heard_at <= limit}

    def violation(
        self,
        target: Pose,
        coord: TileIndex,
        array: ArrayGeometry,
        now: float,
    ) -> tuple[Port, MaterialViolation] | None:
        """The first fresh neighbour whose target the new ``target`` would strain
        past ``array.strain_margin`` (direction, violation), or None."""
        for direction, entry in self.fresh(now).items():
            found = pair_violation(target, entry.target, DIRECTION_OFFSET[direction], array, coord)
            if found is not None:
                return direction, found
        return None
