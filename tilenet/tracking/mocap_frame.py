"""Motive's frame and the array frame: positions and orientations both ways.

Motive streams rigid bodies in its own world: metres by default (``units``),
Y-up by default (``up``), its own origin and heading. The array frame is mm,
x east, y north, z up, origin at the array centre (docs/conventions.md). The
chain, applied by the NatNet client to every streamed body::

    p_array = C · U · (s · p_streamed) + t        R_array = C · U · R_streamed · Uᵀ

with ``s`` mm per streamed unit, ``U`` the Y-up → Z-up rotation (+90° about x,
``(x, y, z) → (x, −z, y)``; identity when Motive streams Z-up) and ``(C, t)``
the calibration ``array_from_mocap`` (:mod:`tilenet.tracking.calibration`),
which maps Z-up mocap mm to the array frame. Conjugating the orientation by
``U`` keeps a body's own axes in the same convention as the world, so a body
lying flat has its z axis up in both frames; the heading (yaw) of its x axis
is the same either way.

:meth:`MotiveFrame.streamed_from_array` is the exact inverse: what Motive
would stream for an array-frame pose — the simulated Motive uses it, so a
client with the same calibration recovers the array-frame pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from tilenet.tracking.calibration import FloatArray, RigidTransform

__all__ = [
    "MotiveFrame",
    "matrix_from_quaternion",
    "quaternion_from_matrix",
    "yaw_of_rotation",
    "zup_from_yup",
]

Quaternion = tuple[float, float, float, float]

#: Rotation taking Motive's Y-up world to Z-up: +90° about x.
ZUP_FROM_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def zup_from_yup(points: Any) -> FloatArray:
    """``(..., 3)`` Y-up coordinates to Z-up: ``(x, y, z) → (x, −z, y)``."""
    p = np.asarray(points, dtype=np.float64)
    out: FloatArray = p @ ZUP_FROM_YUP.T
    return out


def matrix_from_quaternion(q: Quaternion) -> FloatArray:
    """Rotation matrix (3, 3) from a quaternion (qx, qy, qz, qw); normalised first.

    A zero or non-finite quaternion gives the identity (Motive sends zeros for
    a body it has never seen).
    """
    x, y, z, w = q
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0 or not math.isfinite(n):
        return np.eye(3)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_matrix(m: npt.ArrayLike) -> Quaternion:
    """Unit quaternion (qx, qy, qz, qw), qw ≥ 0, of a proper rotation matrix (3, 3)."""
    r = np.asarray(m, dtype=np.float64)
    trace = float(r[0, 0] + r[1, 1] + r[2, 2])
    # Shepperd: divide by the largest of the four candidates for accuracy.
    candidates = [trace, float(r[0, 0]), float(r[1, 1]), float(r[2, 2])]
    k = int(np.argmax(candidates))
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4)
    else:
        i = k - 1
        j, l = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + r[i, i] - r[j, j] - r[l, l], 0.0))
        v = [0.0, 0.0, 0.0]
        v[i] = s / 4
        v[j] = (r[j, i] + r[i, j]) / s
        v[l] = (r[l, i] + r[i, l]) / s
        q = (v[0], v[1], v[2], (r[l, j] - r[j, l]) / s)
    sign = -1.0 if q[3] < 0 else 1.0
    return (float(sign * q[0]), float(sign * q[1]), float(sign * q[2]), float(sign * q[3]))


def yaw_of_rotation(m: npt.ArrayLike) -> float:
    """Heading (rad about +z, CCW from +x) of the rotated x axis."""
    r = np.asarray(m, dtype=np.float64)
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


@dataclass(frozen=True)
class MotiveFrame:
    """How Motive's streamed coordinates relate to the array frame (see module doc).

    ``up``: Motive's up axis ("y" by default, "z" if its streaming settings
    say so); ``units``: what it streams ("m" by default); ``array_from_mocap``:
    the calibration, Z-up mocap mm → array mm (identity: Motive's origin and
    heading are the array's).
    """

    up: Literal["y", "z"] = "y"
    units: Literal["m", "mm"] = "m"
    array_from_mocap: RigidTransform = field(default_factory=RigidTransform.identity)
    _rot: FloatArray = field(init=False, repr=False, compare=False)
    _orient_right: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.up not in ("y", "z") or self.units not in ("m", "mm"):
            raise ValueError(f"up must be 'y' or 'z' and units 'm' or 'mm', got {self!r}")
        u = ZUP_FROM_YUP if self.up == "y" else np.eye(3)
        object.__setattr__(self, "_rot", self.array_from_mocap.rotation @ u)
        object.__setattr__(self, "_orient_right", u.T)

    @property
    def mm_per_unit(self) -> float:
        """Millimetres per streamed unit."""
        return 1000.0 if self.units == "m" else 1.0

    def array_position(self, streamed: npt.ArrayLike) -> FloatArray:
        """Array-frame mm of a streamed position (Motive units and axes), ``(..., 3)``."""
        p = np.asarray(streamed, dtype=np.float64) * self.mm_per_unit
        out: FloatArray = p @ self._rot.T + self.array_from_mocap.translation
        return out

    def array_rotation(self, streamed: Quaternion) -> FloatArray:
        """Array-frame orientation matrix (3, 3) of a streamed quaternion."""
        out: FloatArray = self._rot @ matrix_from_quaternion(streamed) @ self._orient_right
        return out

    def streamed_from_array(
        self, position_mm: npt.ArrayLike, orientation: Quaternion = (0.0, 0.0, 0.0, 1.0)
    ) -> tuple[tuple[float, float, float], Quaternion]:
        """What Motive streams for an array-frame pose: (position in units, quaternion).

        ``position_mm`` (3,) array frame; ``orientation`` (qx, qy, qz, qw) in
        the array frame. Exact inverse of :meth:`array_position` and
        :meth:`array_rotation`.
        """
        p = np.asarray(position_mm, dtype=np.float64)
        if p.shape != (3,):
            raise ValueError(f"position_mm must have shape (3,), got {p.shape}")
        local = self._rot.T @ (p - self.array_from_mocap.translation) / self.mm_per_unit
        r = self._rot.T @ matrix_from_quaternion(orientation) @ self._orient_right.T
        return (float(local[0]), float(local[1]), float(local[2])), quaternion_from_matrix(r)
