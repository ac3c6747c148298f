"""Mocap → array calibration: a least-squares rigid transform from marker points.

Procedure: put a marker (or a small rigid body) at points whose array-frame
coordinates are known — tile end-effector centres at the neutral pose, say —
average its mocap position at each (:func:`average_position`), then call
:func:`calibrate` with the two point lists. The result maps mocap coordinates
(mm, Z-up, after the client's up-axis and unit conversion) to the array frame
(mm, x east, y north, z up) and reports the fit residual.

Modes:

* ``"3d"`` — Kabsch/Umeyama: any rotation (no reflection) and translation; needs
  ≥ 3 points not all on one line.
* ``"2d"`` — rotation about z only, translation in x, y and a z offset; for a
  mocap system whose vertical already agrees with the array's. Needs ≥ 2
  distinct points in the xy plane. Robust when all points lie in one plane
  (tile centres usually do), where the full 3D fit still works but tilt is
  weakly determined by the marker noise.

``array_from_mocap.apply(p)`` works on ``(..., 3)`` arrays.
"""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt

from tilenet.tracking.base import ObjectTracker
from tilenet.tracking.errors import MocapCalibrationError

__all__ = [
    "CalibrationResult",
    "RigidTransform",
    "average_position",
    "calibrate",
    "load_transform",
]

FloatArray = npt.NDArray[np.float64]
CalibrationMode = Literal["3d", "2d"]

# Relative size of the second singular value below which points count as collinear.
_DEGENERATE_RATIO = 1e-6


def _check_points(points: npt.ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise MocapCalibrationError(f"{name} of shape (n, 3)", f"shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MocapCalibrationError(f"finite {name}", "NaN or infinity")
    return arr


@dataclass(frozen=True)
class RigidTransform:
    """``p_to = rotation @ p_from + translation``; rotation (3, 3), translation (3,) mm."""

    rotation: FloatArray
    translation: FloatArray

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=np.float64)
        t = np.asarray(self.translation, dtype=np.float64)
        if r.shape != (3, 3) or t.shape != (3,):
            raise ValueError(
                f"rotation must be (3, 3) and translation (3,), got {r.shape} and {t.shape}"
            )
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise ValueError(f"rotation must be a proper rotation matrix, got {r.tolist()}")
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation", t)

    @classmethod
    def identity(cls) -> RigidTransform:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_yaw(cls, yaw: float, translation: Sequence[float]) -> RigidTransform:
        """Rotation by ``yaw`` rad about +z, then ``translation`` (mm)."""
        c, s = math.cos(yaw), math.sin(yaw)
        return cls(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.asarray(translation))

    def apply(self, points: npt.ArrayLike) -> FloatArray:
        """Transform ``(..., 3)`` points (mm)."""
        p = np.asarray(points, dtype=np.float64)
        if p.shape[-1:] != (3,):
            raise ValueError(f"points must have shape (..., 3), got {p.shape}")
        out: FloatArray = p @ self.rotation.T + self.translation
        return out

    def apply_rotation(self, matrix: npt.ArrayLike) -> FloatArray:
        """Rotate an orientation matrix (3, 3) expressed in the 'from' frame."""
        out: FloatArray = self.rotation @ np.asarray(matrix, dtype=np.float64)
        return out

    def inverse(self) -> RigidTransform:
        return RigidTransform(self.rotation.T, -(self.rotation.T @ self.translation))

    @property
    def yaw(self) -> float:
        """Rotation about +z (rad) of the transformed x axis."""
        return math.atan2(float(self.rotation[1, 0]), float(self.rotation[0, 0]))

    def to_dict(self) -> dict[str, list[float] | list[list[float]]]:
        return {"rotation": self.rotation.tolist(), "translation_mm": self.translation.tolist()}

    @classmethod
    def from_dict(cls, data: object, source: str = "<value>") -> RigidTransform:
        if not isinstance(data, dict) or "rotation" not in data or "translation_mm" not in data:
            raise MocapCalibrationError(
                f"{source}: an object with 'rotation' (3×3) and 'translation_mm' (3)", data
            )
        try:
            return cls(
                np.asarray(data["rotation"], float), np.asarray(data["translation_mm"], float)
            )
        except (ValueError, TypeError) as exc:
            raise MocapCalibrationError(f"{source}: a proper rotation and a 3-vector", exc) from exc


def load_transform(path: str | Path) -> RigidTransform:
    """Read a transform written by :meth:`CalibrationResult.save` (or a bare one)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise MocapCalibrationError(f"a readable JSON calibration file at {p}", exc) from exc
    if isinstance(data, dict) and "array_from_mocap" in data:
        data = data["array_from_mocap"]
    return RigidTransform.from_dict(data, str(p))


@dataclass(frozen=True)
class CalibrationResult:
    """The fitted ``array_from_mocap`` and its residuals (mm) at the given points."""

    array_from_mocap: RigidTransform
    mode: CalibrationMode
    residuals_mm: FloatArray  # (n,) distance of each fitted point from its target
    n_points: int

    @property
    def rms_mm(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_mm**2)))

    @property
    def max_mm(self) -> float:
        return float(np.max(self.residuals_mm))

    def save(self, path: str | Path) -> None:
        data = {
            "array_from_mocap": self.array_from_mocap.to_dict(),
            "mode": self.mode,
            "n_points": self.n_points,
            "rms_mm": self.rms_mm,
            "max_mm": self.max_mm,
        }
        Path(path).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")


def _kabsch(src: FloatArray, dst: FloatArray) -> FloatArray:
    """Proper rotation minimising ‖R src_i − dst_i‖² for centred (n, d) point sets."""
    h = src.T @ dst
    u, _, vt = np.linalg.svd(h)
    d = np.ones(src.shape[1])
    d[-1] = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r: FloatArray = vt.T @ np.diag(d) @ u.T
    return r


def _check_spread(centred: FloatArray, need_rank: int, what: str) -> None:
    s = np.linalg.svd(centred, compute_uv=False)
    if s[0] <= 0 or (need_rank >= 2 and s[1] < _DEGENERATE_RATIO * s[0]):
        raise MocapCalibrationError(what, f"singular values {np.round(s, 9).tolist()}")


def calibrate(
    mocap_points: npt.ArrayLike,
    array_points: npt.ArrayLike,
    *,
    mode: CalibrationMode = "3d",
) -> CalibrationResult:
    """Fit ``array_from_mocap`` so that ``apply(mocap_points) ≈ array_points``.

    Both are ``(n, 3)`` mm, row i the same physical point. Raises
    :class:`MocapCalibrationError` with too few or degenerate points.
    """
    src = _check_points(mocap_points, "mocap points")
    dst = _check_points(array_points, "array points")
    if src.shape != dst.shape:
        raise MocapCalibrationError("as many mocap as array points", f"{len(src)} and {len(dst)}")
    n = len(src)
    if mode == "3d":
        if n < 3:
            raise MocapCalibrationError("≥ 3 points for a 3D fit", f"{n}")
        src_c, dst_c = src - src.mean(0), dst - dst.mean(0)
        _check_spread(src_c, 2, "mocap points not all on one line")
        _check_spread(dst_c, 2, "array points not all on one line")
        r = _kabsch(src_c, dst_c)
        t = dst.mean(0) - r @ src.mean(0)
    elif mode == "2d":
        if n < 2:
            raise MocapCalibrationError("≥ 2 points for a 2D fit", f"{n}")
        src_c, dst_c = src[:, :2] - src[:, :2].mean(0), dst[:, :2] - dst[:, :2].mean(0)
        _check_spread(src_c, 1, "mocap points at distinct xy positions")
        _check_spread(dst_c, 1, "array points at distinct xy positions")
        r2 = _kabsch(src_c, dst_c)
        r = np.eye(3)
        r[:2, :2] = r2
        t = dst.mean(0) - r @ src.mean(0)
    else:
        raise MocapCalibrationError("mode '3d' or '2d'", repr(mode))
    transform = RigidTransform(r, t)
    residuals = np.linalg.norm(transform.apply(src) - dst, axis=1)
    return CalibrationResult(transform, mode, residuals, n)


async def average_position(tracker: ObjectTracker, n_samples: int) -> FloatArray:
    """Mean (3,) position (mm, the tracker's frame) of the next ``n_samples`` valid samples.

    Invalid samples are skipped; bound the wait with ``asyncio.timeout()``.
    """
    if n_samples < 1:
        raise ValueError(f"n_samples must be ≥ 1, got {n_samples}")
    got: list[tuple[float, float, float]] = []
    while len(got) < n_samples:
        sample = await tracker.sample()
        if sample.valid:
            got.append(sample.position)
        await asyncio.sleep(0)
    mean: FloatArray = np.asarray(got, dtype=np.float64).mean(axis=0)
    return mean
