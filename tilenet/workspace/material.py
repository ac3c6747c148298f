"""The material constraint between neighbouring tiles: α, β and violation checks.

Edge-adjacent tiles are joined along their facing edges; α is the larger of the
two distances between corresponding corners of those edges (for a west tile A
and an east tile B: A's NE to B's NW and A's SE to B's SW). Diagonal tiles are
joined at their nearest corners; that distance is β. The material of length L
allows α ≤ L·(1 + m) and β ≤ √2·L·(1 + m), m the array's strain margin.

Poses here are (δ, φ, r) with δ in the ARRAY frame (rad, mm). Corner labels
NE, NW, SW, SE are array-frame directions (see :func:`tilenet.frames.plate_corners_array`).
Neighbour offsets are (drow, dcol) on the grid: row grows southward, col eastward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from tilenet.frames import delta_array_to_tile, plate_corners_array
from tilenet.geometry import ArrayGeometry, TileGeometry
from tilenet.kinematics import plate_corners

__all__ = [
    "DIAGONAL_CORNERS",
    "EDGE_CORNERS",
    "MaterialViolation",
    "alpha",
    "beta",
    "check_material",
    "corner_offset",
    "pair_violation",
]

FloatArray = npt.NDArray[np.float64]
Offset = tuple[int, int]
Kind = Literal["alpha", "beta"]

_NE, _NW, _SW, _SE = 0, 1, 2, 3
#: For B at offset (drow, dcol) from A: the two (A corner, B corner) index pairs
#: of the facing edges.
EDGE_CORNERS: dict[Offset, tuple[tuple[int, int], tuple[int, int]]] = {
    (0, 1): ((_NE, _NW), (_SE, _SW)),
    (0, -1): ((_NW, _NE), (_SW, _SE)),
    (1, 0): ((_SW, _NW), (_SE, _NE)),
    (-1, 0): ((_NW, _SW), (_NE, _SE)),
}
#: For B diagonal to A: the (A corner, B corner) pair of nearest corners.
DIAGONAL_CORNERS: dict[Offset, tuple[int, int]] = {
    (1, 1): (_SE, _NW),
    (1, -1): (_SW, _NE),
    (-1, 1): (_NE, _SW),
    (-1, -1): (_NW, _SE),
}
_DEFAULT_TILE = TileGeometry()


@dataclass(frozen=True, slots=True)
class MaterialViolation:
    """A pair of tiles whose poses stretch the material past the allowed limit.

    ``value`` (mm) is the measured α or β; ``limit`` (mm) the allowed value,
    L·(1 + margin) for α or √2·L·(1 + margin) for β; ``nominal`` (mm) is L or √2·L.
    """

    tile_a: tuple[int, int]
    tile_b: tuple[int, int]
    kind: Kind
    value: float
    limit: float
    nominal: float

    @property
    def strain(self) -> float:
        """Stretch beyond the unstrained material, as a fraction (value/nominal − 1)."""
        return self.value / self.nominal - 1.0

    def __str__(self) -> str:
        return (
            f"tiles {self.tile_a}–{self.tile_b}: {self.kind} = {self.value:.1f} mm exceeds "
            f"{self.limit:.1f} mm (strain {self.strain:+.1%})"
        )


def corner_offset(offset: Offset, spacing: float) -> FloatArray:
    """Array-frame vector (mm) from tile A's base centre to B's, B at grid ``offset``."""
    drow, dcol = offset
    return np.array([dcol * spacing, -drow * spacing, 0.0])


def _aligned_corners(pose: npt.ArrayLike, turns: int, tile: TileGeometry) -> FloatArray:
    """Corners (..., 4, 3) about the tile's own O_B, array-frame axes and labels."""
    p = np.asarray(pose, dtype=np.float64)
    yaw = turns * math.pi / 2
    local = plate_corners(delta_array_to_tile(p[..., 0], yaw), p[..., 1], p[..., 2], tile)
    if turns % 4 == 0:
        return local
    c, s = round(math.cos(yaw)), round(math.sin(yaw))
    x = c * local[..., 0] - s * local[..., 1]
    y = s * local[..., 0] + c * local[..., 1]
    rotated = np.stack([x, y, local[..., 2]], axis=-1)
    rolled: FloatArray = np.roll(rotated, turns % 4, axis=-2)
    return rolled


def _gaps(
    pose_a: npt.ArrayLike,
    pose_b: npt.ArrayLike,
    offset: Offset,
    spacing: float,
    tile: TileGeometry,
    turns: tuple[int, int],
    pairs: tuple[tuple[int, int], ...],
) -> FloatArray:
    ca = _aligned_corners(pose_a, turns[0], tile)
    cb = _aligned_corners(pose_b, turns[1], tile) + corner_offset(offset, spacing)
    ia = [a for a, _ in pairs]
    ib = [b for _, b in pairs]
    gaps: FloatArray = np.linalg.norm(cb[..., ib, :] - ca[..., ia, :], axis=-1)
    return gaps


def alpha(
    pose_a: npt.ArrayLike,
    pose_b: npt.ArrayLike,
    offset: Offset = (0, 1),
    spacing: float = 261.0,
    tile: TileGeometry = _DEFAULT_TILE,
    turns: tuple[int, int] = (0, 0),
) -> FloatArray:
    """α (mm) between edge-adjacent tiles A and B, B at grid ``offset`` from A.

    Poses (..., 3) in the array frame broadcast against each other; ``turns`` are
    the two tiles' mounting yaws in quarter turns. Plate model from ``tile``.
    """
    if offset not in EDGE_CORNERS:
        raise ValueError(f"edge offset must be one of {sorted(EDGE_CORNERS)}, got {offset}")
    out: FloatArray = _gaps(pose_a, pose_b, offset, spacing, tile, turns, EDGE_CORNERS[offset]).max(
        axis=-1
    )
    return out


def beta(
    pose_a: npt.ArrayLike,
    pose_b: npt.ArrayLike,
    offset: Offset = (1, 1),
    spacing: float = 261.0,
    tile: TileGeometry = _DEFAULT_TILE,
    turns: tuple[int, int] = (0, 0),
) -> FloatArray:
    """β (mm) between diagonal tiles A and B, B at grid ``offset`` (±1, ±1) from A."""
    if offset not in DIAGONAL_CORNERS:
        raise ValueError(f"diagonal offset must be one of {sorted(DIAGONAL_CORNERS)}, got {offset}")
    out: FloatArray = _gaps(
        pose_a, pose_b, offset, spacing, tile, turns, (DIAGONAL_CORNERS[offset],)
    )[..., 0]
    return out


def _limits(array: ArrayGeometry) -> tuple[float, float, float, float]:
    length = array.material_length
    scale = 1.0 + array.strain_margin
    return length * scale, math.sqrt(2) * length * scale, length, math.sqrt(2) * length


def pair_violation(
    pose_a: npt.ArrayLike,
    pose_b: npt.ArrayLike,
    offset: Offset,
    array: ArrayGeometry,
    tile_a: tuple[int, int] = (0, 0),
) -> MaterialViolation | None:
    """Check one tile's pose against one neighbour's; None if the material allows it.

    ``pose_a``, ``pose_b``: (δ, φ, r) in the array frame; B lies at grid ``offset``
    (one of the eight neighbour offsets) from A, which is tile ``tile_a``. The
    tiles' mounting yaws are taken from ``array`` when both lie on its grid
    (they matter only for the paper plate model), otherwise 0. Only the two
    tiles' local geometry is evaluated, so this is cheap enough per command.
    """
    drow, dcol = offset
    tile_b = (tile_a[0] + drow, tile_a[1] + dcol)
    on_grid = all(0 <= t[0] < array.rows and 0 <= t[1] < array.cols for t in (tile_a, tile_b))
    turns = (array.yaw_turns(*tile_a), array.yaw_turns(*tile_b)) if on_grid else (0, 0)
    a_lim, b_lim, a_nom, b_nom = _limits(array)
    pa = np.asarray(pose_a, dtype=np.float64)
    pb = np.asarray(pose_b, dtype=np.float64)
    if pa.shape != (3,) or pb.shape != (3,):
        raise ValueError(f"poses must be (δ, φ, r) triples, got shapes {pa.shape} and {pb.shape}")
    if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))):
        raise ValueError(f"poses must be finite, got {pa.tolist()} and {pb.tolist()}")
    kind: Kind
    if offset in EDGE_CORNERS:
        kind, lim, nom = "alpha", a_lim, a_nom
        value = float(alpha(pa, pb, offset, array.spacing, array.tile, turns))
    elif offset in DIAGONAL_CORNERS:
        kind, lim, nom = "beta", b_lim, b_nom
        value = float(beta(pa, pb, offset, array.spacing, array.tile, turns))
    else:
        raise ValueError(f"offset must be a neighbour (drow, dcol) in {{-1, 0, 1}}², got {offset}")
    if value > lim:
        return MaterialViolation(tile_a, tile_b, kind, value, lim, nom)
    return None


def check_material(poses: npt.ArrayLike, array: ArrayGeometry) -> list[MaterialViolation]:
    """Every neighbouring pair whose poses violate the material constraint.

    ``poses``: (rows, cols, 3), (δ, φ, r) per tile with δ in the array frame.
    Each violating pair appears once, A before B in row-major order, with
    ``kind`` "alpha" (edge neighbours) or "beta" (diagonal). Raises ValueError
    for a non-finite pose (an unreachable pose must be caught before this check).
    """
    p = np.asarray(poses, dtype=np.float64)
    bad = ~np.all(np.isfinite(p), axis=-1) if p.ndim == 3 else None
    if bad is not None and np.any(bad):
        where = [tuple(int(i) for i in ix) for ix in np.argwhere(bad)]
        raise ValueError(f"poses must be finite, got non-finite poses at tiles {where}")
    corners = plate_corners_array(p, array)
    a_lim, b_lim, a_nom, b_nom = _limits(array)
    found: list[tuple[tuple[int, int], int, MaterialViolation]] = []
    checks: list[tuple[Offset, Kind, tuple[tuple[int, int], ...], float, float]] = [
        ((0, 1), "alpha", EDGE_CORNERS[(0, 1)], a_lim, a_nom),
        ((1, 0), "alpha", EDGE_CORNERS[(1, 0)], a_lim, a_nom),
        ((1, 1), "beta", (DIAGONAL_CORNERS[(1, 1)],), b_lim, b_nom),
        ((1, -1), "beta", (DIAGONAL_CORNERS[(1, -1)],), b_lim, b_nom),
    ]
    rows, cols = array.rows, array.cols
    for order, (offset, kind, pairs, lim, nom) in enumerate(checks):
        drow, dcol = offset
        r0, r1 = 0, rows - drow
        c0, c1 = max(0, -dcol), cols - max(0, dcol)
        if r1 <= r0 or c1 <= c0:
            continue
        ca = corners[r0:r1, c0:c1]
        cb = corners[r0 + drow : r1 + drow, c0 + dcol : c1 + dcol]
        value = np.zeros(ca.shape[:2])
        for ia, ib in pairs:
            value = np.maximum(value, np.linalg.norm(cb[:, :, ib] - ca[:, :, ia], axis=-1))
        for i, j in np.argwhere(value > lim):
            ta = (r0 + int(i), c0 + int(j))
            tb = (ta[0] + drow, ta[1] + dcol)
            found.append((ta, order, MaterialViolation(ta, tb, kind, float(value[i, j]), lim, nom)))
    found.sort(key=lambda item: (item[0], item[1]))
    return [v for _, _, v in found]
