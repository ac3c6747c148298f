"""Every region transition's tile poses, from the canonical table by symmetry.

Theory of operation. The paper's canonical table (``tilenet.pose_table``) is
written for one 2×2 block and one orientation, k = 0:

* TILE → INTER_TILE:   NW tile → N strip (between NW and NE);
* INTER_TILE → TILE:   N strip → NW tile;
* INTER_TILE → CENTRE: N strip → the block's centre;
* CENTRE → INTER_TILE: the block's centre → N strip.

Any other transition on an N×M array is one of these moved by a symmetry g of
the square (the dihedral group D4: four rotations R(kπ/2) and four reflections),
applied to the 2×2 block containing the current and next region. Rotations alone
reach only half of the tile → strip transitions (a tile has two strips in a
block; a rotation cannot swap them), hence the reflections. Under g, the tile in
role ρ gets the table's pose for ρ moved to the tile at g(ρ): (δ, φ, r) ↦
(g(δ), φ, r), where a rotation by kπ/2 adds kπ/2 to δ and a reflection across
the axis at angle a sends δ to 2a − δ. Tiles outside the block hold
:data:`NEUTRAL_POSE`.

Choices made here:

* Strip ↔ centre transitions are fixed by two symmetries (the identity and the
  mirror through the strip's axis); a rotation is always preferred. The paper's
  table is invariant under that mirror, so both give the same poses.
* A strip lies in two blocks (one on each side). In the paper's tile ↔ strip rows
  only the strip's two tiles act, so either serves; we pick the block on the
  south (east) side when it lies on the array, else the other, and on a 1×N or
  N×1 array the block is virtual: its off-array tiles are dropped.
* Poses are in the array frame (δ counter-clockwise from +x); a tile mounted
  with yaw ψ wants δ − ψ in its own frame (:func:`tile_frame_pose`).
* φ is the wire meaning (polar angle of O_E): the table's ``phi_meaning`` is
  resolved by :meth:`CanonicalPoseTable.polar_pose` with the array's plate model.

Block frame: coordinates in units of D/2 about the block centre, x east, y north;
tiles at (±1, ±1), strips at (0, ±1) and (±1, 0), the centre at (0, 0).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tilenet.aliases import NEUTRAL_POSE, Pose, TileIndex
from tilenet.planning import transition_of
from tilenet.pose_table import CanonicalPoseTable, Role, Transition, default_pose_table
from tilenet.regions import RegionError, RegionId, RegionKind, RegionPartition

__all__ = [
    "NEUTRAL_POSE",
    "SYMMETRIES",
    "NotAdjacentError",
    "Symmetry",
    "TransitionPoseMap",
    "TransitionPoses",
    "table_symmetry_warnings",
    "tile_frame_pose",
]

_TWO_PI = 2 * math.pi

_ROLE_AT: dict[Role, tuple[int, int]] = {
    Role.NW: (-1, 1),
    Role.NE: (1, 1),
    Role.SW: (-1, -1),
    Role.SE: (1, -1),
}

# The k = 0 transition of each table row, (current, next) in block coordinates.
_CANONICAL: dict[Transition, tuple[tuple[int, int], tuple[int, int]]] = {
    Transition.TILE_TO_INTER_TILE: ((-1, 1), (0, 1)),
    Transition.INTER_TILE_TO_TILE: ((0, 1), (-1, 1)),
    Transition.INTER_TILE_TO_CENTRE: ((0, 1), (0, 0)),
    Transition.CENTRE_TO_INTER_TILE: ((0, 0), (0, 1)),
}


class NotAdjacentError(RegionError):
    """A transition between regions that do not share an edge.

    ``current`` and ``next`` are the ids that arrived; the move must go to one of
    ``expected`` (the current region's edge neighbours).
    """

    def __init__(self, current: RegionId, nxt: RegionId, expected: tuple[RegionId, ...]) -> None:
        self.current = current
        self.next = nxt
        self.expected = expected
        names = ", ".join(str(r) for r in expected)
        super().__init__(
            f"no transition {current} → {nxt}: regions are not edge-adjacent; "
            f"expected one of {names}"
        )


@dataclass(frozen=True, slots=True)
class Symmetry:
    """An element of D4: ``p ↦ R(k·π/2) · M^m · p`` with M the mirror y ↦ −y.

    With ``reflected`` it is the reflection across the axis at angle k·π/4.
    """

    quarter_turns: int
    reflected: bool

    def apply(self, p: tuple[int, int]) -> tuple[int, int]:
        x, y = p
        if self.reflected:
            y = -y
        for _ in range(self.quarter_turns % 4):
            x, y = -y, x
        return (x, y)

    def apply_delta(self, delta: float) -> float:
        """The image of a direction δ (rad), wrapped to [0, 2π)."""
        d = -delta if self.reflected else delta
        return (d + self.quarter_turns * math.pi / 2) % _TWO_PI

    @property
    def axis(self) -> float | None:
        """The reflection axis angle a (rad) or ``None`` for a rotation."""
        return self.quarter_turns * math.pi / 4 if self.reflected else None

    def __str__(self) -> str:
        if self.reflected:
            return f"S({self.quarter_turns}π/4)"
        return f"R({self.quarter_turns}π/2)"


SYMMETRIES: tuple[Symmetry, ...] = tuple(Symmetry(k, m) for m in (False, True) for k in range(4))
"""The eight symmetries of the square, rotations first (so they are preferred)."""


def _same_pose(p: Pose, q: Pose) -> bool:
    """Equal up to rounding, δ on the circle and ignored for a flat tile."""
    if not (math.isclose(p[1], q[1], abs_tol=1e-9) and math.isclose(p[2], q[2], abs_tol=1e-9)):
        return False
    if abs(p[1]) <= 1e-12:
        return True
    d = (p[0] - q[0]) % _TWO_PI
    return min(d, _TWO_PI - d) < 1e-9


def table_symmetry_warnings(table: CanonicalPoseTable) -> list[str]:
    """Where an edited table makes the choices of this module matter.

    The paper's table gives none. A strip ↔ centre row must be unchanged by the
    mirror through the strip's axis (else the rotation preferred here is one of
    two readings); in a tile ↔ strip row the strip's tiles must be unchanged by
    the mirror along the strip (else the block chosen matters) and the other two
    tiles should be flat (else they are lost on edge strips of 1×N arrays).
    """
    out: list[str] = []
    mirror_ew = Symmetry(2, True)  # x ↦ −x: fixes the N strip and the centre
    mirror_ns = Symmetry(0, True)  # δ ↦ −δ: the mirror along the N strip
    by_point = {p: role for role, p in _ROLE_AT.items()}
    for t in Transition:
        row = {role: pose.as_radians() for role, pose in table.row(t).items()}
        if t in (Transition.INTER_TILE_TO_CENTRE, Transition.CENTRE_TO_INTER_TILE):
            for role, (d, phi, r) in row.items():
                image = by_point[mirror_ew.apply(_ROLE_AT[role])]
                if not _same_pose(row[image], (mirror_ew.apply_delta(d), phi, r)):
                    out.append(
                        f"{t.value}: {role} and {image} are not mirror images across the "
                        "strip's axis; the rotation reading is used"
                    )
            continue
        for role in (Role.NW, Role.NE):
            d, phi, r = row[role]
            if not _same_pose(row[role], (mirror_ns.apply_delta(d), phi, r)):
                out.append(
                    f"{t.value}: {role} tilts off the strip's line (δ ∉ {{0, π}}); "
                    "the pose depends on which block is used"
                )
        for role in (Role.SW, Role.SE):
            if abs(row[role][1]) > 1e-12:
                out.append(
                    f"{t.value}: {role} is not flat; it is dropped where the block "
                    "would leave the array (1×N arrays)"
                )
    return out


def tile_frame_pose(pose: Pose, yaw: float) -> Pose:
    """An array-frame pose as seen by a tile mounted with ``yaw`` (rad)."""
    delta, phi, r = pose
    return ((delta - yaw) % _TWO_PI, phi, r)


@dataclass(frozen=True, slots=True)
class TransitionPoses:
    """The poses of every tile for one transition ``current → next``.

    ``block`` is the (row, col) of the block's NW position (off the array for a
    virtual block on a 1×N array); ``roles`` maps each canonical role to the tile
    it lands on (only tiles on the array); ``block_poses`` holds those tiles'
    poses. Every other tile is at :data:`NEUTRAL_POSE`. A flat tile (φ = 0) keeps
    the δ its table entry maps to; it has no effect on the plate.
    """

    current: RegionId
    next: RegionId
    transition: Transition
    symmetry: Symmetry
    block: TileIndex
    roles: Mapping[Role, TileIndex]
    block_poses: Mapping[TileIndex, Pose]
    shape: tuple[int, int]

    def pose(self, row: int, col: int) -> Pose:
        """The pose of tile (row, col): (δ rad array frame, φ rad, r mm)."""
        if not (0 <= row < self.shape[0] and 0 <= col < self.shape[1]):
            raise IndexError(
                f"tile (row, col) must lie in 0..{self.shape[0] - 1} × 0..{self.shape[1] - 1}, "
                f"got ({row}, {col})"
            )
        return self.block_poses.get((row, col), NEUTRAL_POSE)

    def items(self) -> Iterator[tuple[TileIndex, Pose]]:
        """Every tile of the array with its pose, row-major."""
        for r in range(self.shape[0]):
            for c in range(self.shape[1]):
                yield (r, c), self.block_poses.get((r, c), NEUTRAL_POSE)

    def as_array(self) -> npt.NDArray[np.float64]:
        """Shape ``(rows, cols, 3)``: δ rad, φ rad, r mm per tile."""
        out = np.empty((*self.shape, 3), dtype=np.float64)
        out[...] = NEUTRAL_POSE
        for (r, c), p in self.block_poses.items():
            out[r, c] = p
        return out


class TransitionPoseMap:
    """Maps (current region, next region) to every tile's pose, for one array.

    ``table`` defaults to the paper's; ``plate_model`` to the array's tile
    geometry. Results are cached per pair (they are pure functions of the pair).
    """

    def __init__(
        self,
        partition: RegionPartition,
        table: CanonicalPoseTable | None = None,
        *,
        plate_model: str | None = None,
    ) -> None:
        self.partition = partition
        self.table = table if table is not None else default_pose_table()
        self.plate_model = plate_model or partition.geometry.tile.plate_model
        self._cache: dict[tuple[RegionId, RegionId], TransitionPoses] = {}

    def transition(self, current: RegionId, nxt: RegionId) -> Transition:
        """The table row for ``current → nxt``; raises :class:`NotAdjacentError`."""
        self.partition.region(current)
        self.partition.region(nxt)
        kind = transition_of(current.kind, nxt.kind)
        if kind is None or not current.is_adjacent(nxt):
            raise NotAdjacentError(current, nxt, self.partition.neighbours(current))
        return kind

    def block_for(self, current: RegionId, nxt: RegionId) -> TileIndex:
        """The (row, col) of the NW position of the 2×2 block used for the pair."""
        self.transition(current, nxt)
        strip = current if current.kind == RegionKind.INTER_TILE else nxt
        other = nxt if strip is current else current
        if other.kind == RegionKind.CENTRE:
            return ((other.i - 1) // 2, (other.j - 1) // 2)
        (r, c), _ = strip.tiles
        if strip.i % 2 == 0:  # strip between (r, c) and (r, c+1): blocks at rows r or r−1
            if r + 1 < self.partition.rows or r == 0:
                return (r, c)
            return (r - 1, c)
        # strip between (r, c) and (r+1, c): blocks at cols c or c−1
        if c + 1 < self.partition.cols or c == 0:
            return (r, c)
        return (r, c - 1)

    def blocks_for(self, current: RegionId, nxt: RegionId) -> tuple[TileIndex, ...]:
        """Every 2×2 block (NW position, possibly virtual) containing both regions."""
        self.transition(current, nxt)
        # Block (r0, c0) spans lattice rows 2r0..2r0+2 and columns 2c0..2c0+2.
        i_lo, i_hi = sorted((current.i, nxt.i))
        j_lo, j_hi = sorted((current.j, nxt.j))
        return tuple(
            (bi // 2, bj // 2)
            for bi in range(i_hi - 2, i_lo + 1)
            for bj in range(j_hi - 2, j_lo + 1)
            if bi % 2 == 0 and bj % 2 == 0
        )

    def poses(self, current: RegionId, nxt: RegionId) -> TransitionPoses:
        """Every tile's pose for ``current → next`` (cached)."""
        key = (current, nxt)
        hit = self._cache.get(key)
        if hit is None:
            hit = self.poses_in_block(current, nxt, self.block_for(current, nxt))
            self._cache[key] = hit
        return hit

    def poses_in_block(self, current: RegionId, nxt: RegionId, block: TileIndex) -> TransitionPoses:
        """Poses for ``current → next`` computed in a chosen 2×2 ``block``."""
        transition = self.transition(current, nxt)
        if block not in self.blocks_for(current, nxt):
            raise ValueError(
                f"block {block} does not contain {current} and {nxt}; "
                f"expected one of {self.blocks_for(current, nxt)}"
            )
        r0, c0 = block
        ci, cj = 2 * r0 + 1, 2 * c0 + 1  # block centre on the lattice

        def to_block(rid: RegionId) -> tuple[int, int]:
            return (rid.j - cj, ci - rid.i)

        want = (to_block(current), to_block(nxt))
        c_from, c_to = _CANONICAL[transition]
        g = next(
            (s for s in SYMMETRIES if (s.apply(c_from), s.apply(c_to)) == want),
            None,
        )
        if g is None:  # unreachable for adjacent regions in the block; keep it typed
            raise NotAdjacentError(current, nxt, self.partition.neighbours(current))
        roles: dict[Role, TileIndex] = {}
        block_poses: dict[TileIndex, Pose] = {}
        for role, p in _ROLE_AT.items():
            bx, by = g.apply(p)
            row, col = (ci - by) // 2, (bx + cj) // 2
            if not (0 <= row < self.partition.rows and 0 <= col < self.partition.cols):
                continue
            delta, phi, r = self.table.polar_pose(transition, role, self.plate_model)
            roles[role] = (row, col)
            block_poses[(row, col)] = (g.apply_delta(delta), phi, r)
        return TransitionPoses(
            current=current,
            next=nxt,
            transition=transition,
            symmetry=g,
            block=block,
            roles=roles,
            block_poses=block_poses,
            shape=(self.partition.rows, self.partition.cols),
        )
