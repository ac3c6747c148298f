"""Transforms between a tile's frame and the array frame.

The array frame has x east, y north, z up, origin at the centre of the array's
base plane. Tile (row, col) has its frame at its base centre O_B, rotated about
z by its mounting yaw (quarter turns, counter-clockwise from above). Only δ
changes between frames; φ and r are frame-independent. Units mm and rad.

δ on the wire (SetPose, StagePose, PoseTaken, StateReport, NeighbourPose) is
array-frame in [−π, π) (:func:`wire_delta`); a tile's own IK takes δ_tile in
[0, 2π) (:func:`delta_array_to_tile`). Those two functions are the only places
δ is wrapped: the host, the tiles and the dry run all call them.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from tilenet.geometry import ArrayGeometry
from tilenet.kinematics import plate_corners

__all__ = [
    "delta_array_to_tile",
    "delta_tile_to_array",
    "plate_corners_array",
    "tile_to_array",
    "wire_delta",
]

FloatArray = npt.NDArray[np.float64]
_TWO_PI = 2.0 * math.pi


def delta_array_to_tile(delta: npt.ArrayLike, yaw: npt.ArrayLike) -> FloatArray:
    """δ in a tile frame (rad, [0, 2π)) from δ in the array frame and the tile's yaw (rad)."""
    out: FloatArray = np.mod(np.asarray(delta, np.float64) - np.asarray(yaw, np.float64), _TWO_PI)
    return out


def delta_tile_to_array(delta: npt.ArrayLike, yaw: npt.ArrayLike) -> FloatArray:
    """δ in the array frame (rad, [0, 2π)) from δ in a tile frame and the tile's yaw (rad)."""
    out: FloatArray = np.mod(np.asarray(delta, np.float64) + np.asarray(yaw, np.float64), _TWO_PI)
    return out


def wire_delta(delta: float) -> float:
    """δ (rad, any turn) as the wire carries it: the same direction in [−π, π)."""
    return (delta + math.pi) % _TWO_PI - math.pi


def _rotation_z(yaw: float) -> FloatArray:
    # Quarter turns are exact: avoid cos(π/2) = 6e-17 leaking into corner labels.
    c, s = round(math.cos(yaw), 15), round(math.sin(yaw), 15)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tile_to_array(points: npt.ArrayLike, row: int, col: int, array: ArrayGeometry) -> FloatArray:
    """Points (..., 3) in tile (row, col)'s frame → the array frame, mm."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[-1:] != (3,):
        raise ValueError(f"points must have shape (..., 3), got {pts.shape}")
    x, y = array.tile_centre(row, col)
    rot = _rotation_z(array.yaw(row, col))
    out: FloatArray = pts @ rot.T + np.array([x, y, 0.0])
    return out


def plate_corners_array(poses: npt.ArrayLike, array: ArrayGeometry) -> FloatArray:
    """Plate corners of every tile in the array frame, shape (rows, cols, 4, 3), mm.

    ``poses`` has shape (rows, cols, 3): (δ, φ, r) per tile with δ measured in
    the ARRAY frame. Corners are returned in array-frame NE, NW, SW, SE order:
    a tile mounted a quarter turn counter-clockwise has its plate-frame NE corner
    at the array-frame NW position, so the labels are rotated with the mount.
    Under the ``"paper"`` plate model the labels still follow the plate frame,
    which itself yaws by δ.
    """
    p = np.asarray(poses, dtype=np.float64)
    want = (array.rows, array.cols, 3)
    if p.shape != want:
        raise ValueError(f"poses must have shape {want} (rows, cols, δ φ r), got {p.shape}")
    turns = np.array(
        [[array.yaw_turns(r, c) for c in range(array.cols)] for r in range(array.rows)]
    )
    yaw = turns * (math.pi / 2)
    local = plate_corners(delta_array_to_tile(p[..., 0], yaw), p[..., 1], p[..., 2], array.tile)
    cos_y = np.rint(np.cos(yaw))
    sin_y = np.rint(np.sin(yaw))
    x = cos_y[..., None] * local[..., 0] - sin_y[..., None] * local[..., 1]
    y = sin_y[..., None] * local[..., 0] + cos_y[..., None] * local[..., 1]
    centres = np.array(
        [[array.tile_centre(r, c) for c in range(array.cols)] for r in range(array.rows)]
    )
    out = np.stack([x + centres[..., 0:1], y + centres[..., 1:2], local[..., 2]], axis=-1)
    # Relabel corners by the mount: array corner k is plate corner (k − turns) mod 4.
    idx = (np.arange(4) - turns[..., None]) % 4
    rolled: FloatArray = np.take_along_axis(out, idx[..., None], axis=-2)
    return rolled
