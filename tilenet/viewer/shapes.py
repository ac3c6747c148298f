"""The viewer's geometry: plates from measured joint angles, regions, objects, colours.

Plates: forward kinematics of each tile's *measured* joint angles
(:func:`tilenet.kinematics.pose_from_joint_angles`, tile frame) gives (δ, φ, r);
the plate is drawn as the box between O_E and the plate top (E_W × E_W ×
E_H), rotated by :func:`tilenet.kinematics.plate_rotation` and the tile's
mounting yaw, at the tile's base centre (:func:`tilenet.frames.tile_to_array`).
Regions are flat boxes on the base plane (z = 0), the plan-view map the
controller plans on. Objects are drawn as their shape (cube, puck, sphere,
tetrahedron) centred on their centroid.

Frames and units: array frame, mm, rad; quaternions (x, y, z, w).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tilenet.aliases import NEUTRAL_POSE
from tilenet.geometry import ArrayGeometry
from tilenet.kinematics import effector_centre, plate_rotation, pose_from_joint_angles
from tilenet.regions import RegionKind, RegionPartition
from tilenet.viewer.entities import Boxes, Cylinders, Ellipsoids, EntityValue, Mesh

__all__ = [
    "PHASE_COLOURS",
    "ObjectShape",
    "colour",
    "object_colour",
    "object_value",
    "plate_boxes",
    "quaternions_from_matrices",
    "region_boxes",
    "route_height",
]

FloatArray = npt.NDArray[np.float64]
Colour = tuple[int, int, int, int]


def colour(hex_rgb: str, alpha: int = 255) -> Colour:
    """``"#rrggbb"`` → (r, g, b, alpha)."""
    h = hex_rgb.lstrip("#")
    return (int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16), alpha)


#: Region fill by kind when no object's plan touches it.
REGION_COLOURS: Mapping[RegionKind, Colour] = {
    RegionKind.TILE: colour("#b4b4b4"),
    RegionKind.INTER_TILE: colour("#d6d6d6"),
    RegionKind.CENTRE: colour("#ececec"),
}
#: The region an object is in, by the controller's phase.
PHASE_COLOURS: Mapping[str, Colour] = {
    "STARTING": colour("#9ecae1"),
    "CENTRING": colour("#fdd835"),
    "MOVING": colour("#43a047"),
    "VIBRATING": colour("#fb8c00"),
    "POSITIONING": colour("#00acc1"),
    "REACHED": colour("#1e88e5"),
    "TRACKING_LOST": colour("#e53935"),
    "OFF_ARRAY": colour("#8e0000"),
    "NO_PATH": colour("#8e0000"),
}
NEXT_COLOUR = colour("#a5d6a7")
ROUTE_COLOUR = colour("#dcedc8")
VISITED_COLOUR = colour("#90a4ae")
PLATE_COLOUR = colour("#607d8b")
PLATE_DEAD_COLOUR = colour("#c62828")
#: One colour per object, in order of first appearance.
OBJECT_COLOURS: tuple[Colour, ...] = (
    colour("#d81b60"),
    colour("#3949ab"),
    colour("#f4511e"),
    colour("#00897b"),
    colour("#8e24aa"),
    colour("#6d4c41"),
)
TARGET_COLOUR = colour("#e53935")


def object_colour(index: int) -> Colour:
    """The colour of the ``index``-th object (cycling)."""
    return OBJECT_COLOURS[index % len(OBJECT_COLOURS)]


def quaternions_from_matrices(rot: npt.ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) → unit quaternions (..., 4) as (x, y, z, w), w ≥ 0."""
    m = np.asarray(rot, dtype=np.float64)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"rotations must have shape (..., 3, 3), got {m.shape}")
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    # Four candidates (Shepperd): take the largest for numerical stability.
    cand = np.stack(
        [
            1.0 + tr,
            1.0 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
            1.0 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2],
            1.0 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2],
        ],
        axis=-1,
    )
    k = np.argmax(cand, axis=-1)
    # The largest candidate is >= 1 (the four sum to 4), so s >= 2.
    s = np.sqrt(np.take_along_axis(cand, k[..., None], -1)[..., 0]) * 2.0
    d10, d01 = m[..., 1, 0], m[..., 0, 1]
    d20, d02 = m[..., 2, 0], m[..., 0, 2]
    d21, d12 = m[..., 2, 1], m[..., 1, 2]
    options = np.stack(
        [
            np.stack([(d21 - d12) / s, (d02 - d20) / s, (d10 - d01) / s, s / 4], -1),
            np.stack([s / 4, (d01 + d10) / s, (d02 + d20) / s, (d21 - d12) / s], -1),
            np.stack([(d01 + d10) / s, s / 4, (d12 + d21) / s, (d02 - d20) / s], -1),
            np.stack([(d02 + d20) / s, (d12 + d21) / s, s / 4, (d10 - d01) / s], -1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(options, k[..., None, None], axis=-2)[..., 0, :]
    q *= np.where(q[..., 3:4] < 0, -1.0, 1.0)
    out: FloatArray = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


def _rz(yaw: FloatArray) -> FloatArray:
    c, s = np.rint(np.cos(yaw)), np.rint(np.sin(yaw))  # quarter turns: exact
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def plate_boxes(
    theta: npt.ArrayLike,
    yaw_turns: npt.ArrayLike,
    geometry: ArrayGeometry,
    colours: npt.ArrayLike | None = None,
) -> Boxes:
    """Every tile's plate from its measured joint angles.

    ``theta`` (rows, cols, 3) rad, each tile's joint angles in its own frame
    (NaN: no reading — drawn at the neutral pose); ``yaw_turns`` (rows, cols)
    quarter turns of each tile's mount; ``colours`` (rows, cols, 4) or None.
    Boxes in row-major order, labelled ``"r,c"``.
    """
    geom = geometry
    th = np.array(theta, dtype=np.float64)
    want = (geom.rows, geom.cols, 3)
    if th.shape != want:
        raise ValueError(f"theta must have shape {want} (rows, cols, 3 joints), got {th.shape}")
    d, p, r = pose_from_joint_angles(np.nan_to_num(th), geom.tile)
    missing = np.isnan(th).any(axis=-1)
    d = np.where(missing, 0.0, d)
    p = np.where(missing, NEUTRAL_POSE[1], p)
    r = np.where(missing, NEUTRAL_POSE[2], r)
    tile = geom.tile
    rot_tile = plate_rotation(d, p, tile.plate_model)
    centre_tile = effector_centre(d, p, r) + rot_tile[..., :, 2] * (tile.effector_height / 2)
    yaw = np.asarray(yaw_turns, dtype=np.float64).reshape(geom.rows, geom.cols) * (math.pi / 2)
    rz = _rz(yaw)
    rot = rz @ rot_tile
    bases = np.array(
        [[(*geom.tile_centre(i, j), 0.0) for j in range(geom.cols)] for i in range(geom.rows)]
    )
    centres = np.einsum("...ij,...j->...i", rz, centre_tile) + bases
    n = geom.rows * geom.cols
    half = np.tile(
        [tile.effector_width / 2, tile.effector_width / 2, tile.effector_height / 2], (n, 1)
    )
    cols = None if colours is None else np.asarray(colours, dtype=np.uint8).reshape(n, 4)
    labels = tuple(f"{i},{j}" for i in range(geom.rows) for j in range(geom.cols))
    return Boxes(
        centres=centres.reshape(n, 3),
        half_sizes=half,
        quaternions=quaternions_from_matrices(rot.reshape(n, 3, 3)),
        colours=cols,
        labels=labels,
    )


def route_height(geometry: ArrayGeometry) -> float:
    """z (mm) at which routes and trails are drawn: just above a neutral plate's top."""
    _, phi, r = NEUTRAL_POSE
    return r * math.cos(phi) + geometry.tile.effector_height + 2.0


def region_boxes(
    partition: RegionPartition, fills: Mapping[str, tuple[int, int, int, int]]
) -> Boxes:
    """Every region as a flat box on the base plane (z = 0), coloured by ``fills``
    (region text → RGBA; default by kind), labelled with the region's text."""
    regs = [partition.region(rid) for rid in partition]
    centres = np.array([(r.centre[0], r.centre[1], 0.0) for r in regs])
    half = np.array([(r.size[0] / 2, r.size[1] / 2, 0.5) for r in regs])
    labels = tuple(str(r.id) for r in regs)
    cols = np.array(
        [fills.get(label, REGION_COLOURS[r.kind]) for label, r in zip(labels, regs, strict=True)],
        dtype=np.uint8,
    )
    return Boxes(centres=centres, half_sizes=half, colours=cols, labels=labels)


@dataclass(frozen=True)
class ObjectShape:
    """How an object is drawn: ``kind`` (cube, puck, sphere, tetrahedron, or any
    other name for a marker sphere), ``height`` mm, plan-view ``radius`` mm."""

    kind: str = "marker"
    height: float = 40.0
    radius: float = 20.0

    @classmethod
    def from_fields(cls, data: Mapping[str, object]) -> ObjectShape:
        """From a scene record's object entry (missing values: a 40 mm marker)."""
        h, r = data.get("height", 40.0), data.get("radius", 20.0)
        return cls(
            kind=str(data.get("kind", "marker")),
            height=float(h) if isinstance(h, int | float) else 40.0,
            radius=float(r) if isinstance(r, int | float) else 20.0,
        )


def _tetrahedron(centre: Sequence[float], side: float, col: Colour) -> Mesh:
    a = side
    base_r = a / math.sqrt(3.0)
    h = a * math.sqrt(2.0 / 3.0)
    verts = [
        (base_r * math.cos(k * 2 * math.pi / 3), base_r * math.sin(k * 2 * math.pi / 3), -h / 4)
        for k in range(3)
    ] + [(0.0, 0.0, 3 * h / 4)]
    v = np.asarray(verts) + np.asarray(centre, dtype=np.float64)
    faces = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]], dtype=np.intp)
    return Mesh(vertices=v, faces=faces, vertex_colours=np.tile(np.array(col, np.uint8), (4, 1)))


def object_value(
    shape: ObjectShape, position: Sequence[float], col: Colour, label: str
) -> EntityValue:
    """The object drawn as its shape, centroid at ``position`` (x, y, z) mm."""
    c = np.asarray(position, dtype=np.float64).reshape(1, 3)
    rgba = np.array([col], dtype=np.uint8)
    if shape.kind == "cube":
        half = shape.height / 2
        return Boxes(centres=c, half_sizes=np.full((1, 3), half), colours=rgba, labels=(label,))
    if shape.kind == "puck":
        return Cylinders(
            centres=c,
            lengths=np.array([shape.height]),
            radii=np.array([shape.radius]),
            colours=rgba,
            labels=(label,),
        )
    if shape.kind == "tetrahedron":
        return _tetrahedron(c[0], shape.radius * math.sqrt(3.0), col)
    r = shape.radius if shape.kind == "sphere" else min(shape.radius, shape.height / 2)
    return Ellipsoids(centres=c, half_sizes=np.full((1, 3), r), colours=rgba, labels=(label,))
