"""The workspace of one tile, sampled: full and radially symmetric.

The full workspace is every (δ, φ, r) with admissible leg angles; the radially
symmetric one keeps φ ≤ φ_rs(r) = min over δ of φ_max(r, δ), so it is the same
along every tilt direction. Tile frame; mm and rad.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tilenet.geometry import TileGeometry
from tilenet.kinematics import effector_centre, joint_angles_from_pose, phi_radially_symmetric

__all__ = [
    "WorkspaceSweep",
    "flat_r_range",
    "radially_symmetric_poses",
    "rs_peak",
    "sweep_workspace",
]

FloatArray = npt.NDArray[np.float64]
Progress = Callable[[float], None]
_DEFAULT_TILE = TileGeometry()


def flat_r_range(tile: TileGeometry = _DEFAULT_TILE) -> tuple[float, float]:
    """(r_min, r_max) in mm reachable at φ = 0: there every knee is at height r/2."""
    return (
        tile.leg_length * math.sin(tile.theta_min),
        tile.leg_length * math.sin(tile.theta_max),
    )


@dataclass(frozen=True, slots=True)
class WorkspaceSweep:
    """Sampled workspace: poses (N, 3) as (δ, φ, r) and their O_E points (N, 3), mm.

    ``in_rs`` (N, bool) marks the poses inside the radially symmetric workspace.
    """

    poses: FloatArray
    points: FloatArray
    in_rs: npt.NDArray[np.bool_]


def sweep_workspace(
    tile: TileGeometry = _DEFAULT_TILE,
    n_delta: int = 120,
    n_phi: int = 60,
    n_r: int = 60,
    phi_top: float = math.radians(30),
    progress: Progress | None = None,
) -> WorkspaceSweep:
    """Sweep δ ∈ [0, 2π), φ ∈ [0, phi_top], r over the flat range; keep reachable poses."""
    r_lo, r_hi = flat_r_range(tile)
    radii = np.linspace(r_lo, r_hi, n_r)
    deltas = np.linspace(0.0, 2 * math.pi, n_delta, endpoint=False)
    phis = np.linspace(0.0, phi_top, n_phi)
    phi_rs = phi_radially_symmetric(radii, tile)
    kept: list[FloatArray] = []
    rs: list[npt.NDArray[np.bool_]] = []
    for k, (r, limit) in enumerate(zip(radii, phi_rs, strict=True)):
        d, p = np.meshgrid(deltas, phis, indexing="ij")
        rr = np.full(d.shape, r)
        ok = joint_angles_from_pose(d, p, rr, tile).ok
        pose = np.stack([d[ok], p[ok], rr[ok]], axis=-1)
        kept.append(pose)
        rs.append(pose[:, 1] <= limit + 1e-12)
        if progress is not None:
            progress((k + 1) / n_r)
    poses = np.concatenate(kept) if kept else np.empty((0, 3))
    in_rs = np.concatenate(rs) if rs else np.empty(0, dtype=bool)
    return WorkspaceSweep(
        poses=poses, points=effector_centre(poses[:, 0], poses[:, 1], poses[:, 2]), in_rs=in_rs
    )


def rs_peak(tile: TileGeometry = _DEFAULT_TILE, samples: int = 64) -> tuple[float, float]:
    """(r mm, φ rad) where φ_rs(r) is largest.

    φ_rs(r) rises while the upper leg limit is what binds and falls once the
    lower one does, with a kink between; a uniform r grid would step over the
    kink, so pose grids add this r explicitly. Dense sampling, then four
    rounds of resampling the bracket around the best sample.
    """
    r_lo, r_hi = flat_r_range(tile)
    lo, hi = np.array(r_lo), np.array(r_hi)
    for n in (samples, 16, 16, 16, 16):
        radii = np.linspace(lo, hi, n)
        vals = np.nan_to_num(phi_radially_symmetric(radii, tile), nan=-1.0)
        k = int(np.argmax(vals))
        step = (hi - lo) / (n - 1)
        lo, hi = np.maximum(radii[k] - step, r_lo), np.minimum(radii[k] + step, r_hi)
    return float(radii[k]), float(vals[k])


def radially_symmetric_poses(
    tile: TileGeometry = _DEFAULT_TILE, n_r: int = 40, n_phi: int = 6, n_delta: int = 24
) -> FloatArray:
    """A grid over the radially symmetric workspace, (P, 3) poses (δ, φ, r).

    r spans the flat range with ``n_r`` values plus the r of the φ_rs peak
    (:func:`rs_peak`); at each r, φ takes ``n_phi``
    values from 0 to φ_rs(r) inclusive (so the boundary is in the grid) and δ
    takes ``n_delta`` equally spaced values from 0. ``n_delta`` must be a
    multiple of 4 so the grid keeps the square's symmetries, on which the
    reduced α_max/β_max evaluation relies. Flat poses appear once per r.
    """
    if n_delta % 4 or n_delta <= 0:
        raise ValueError(f"n_delta must be a positive multiple of 4, got {n_delta}")
    if n_r < 1 or n_phi < 1:
        raise ValueError(f"n_r and n_phi must be at least 1, got {n_r} and {n_phi}")
    r_lo, r_hi = flat_r_range(tile)
    radii = np.union1d(np.linspace(r_lo, r_hi, n_r), [rs_peak(tile)[0]])
    phi_rs = phi_radially_symmetric(radii, tile)
    deltas = np.linspace(0.0, 2 * math.pi, n_delta, endpoint=False)
    out: list[FloatArray] = []
    for r, top in zip(radii, phi_rs, strict=True):
        if not np.isfinite(top):
            continue
        # φ_rs sits exactly on a leg limit; the δ-turned copies of that point
        # differ from it by rounding, so back off by far less than any figure shows.
        top -= 1e-12
        out.append(np.array([[0.0, 0.0, r]]))
        if n_phi > 1 and top > 0:
            phis = np.linspace(0.0, top, n_phi)[1:]
            d, p = np.meshgrid(deltas, phis, indexing="ij")
            out.append(np.stack([d.ravel(), p.ravel(), np.full(d.size, r)], axis=-1))
    return np.concatenate(out)
