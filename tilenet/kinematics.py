"""Kinematics of one tile: pose (δ, φ, r) ⇄ leg angles θ, plate orientation, corners.

Theory of operation
-------------------
Each tile is a mirror-symmetric 3-RSR mechanism (Mete et al. 2021). Leg i has
its base on a circle of radius R at azimuth Φᵢ; its two halves have length
a = l/2; θᵢ is the lower half's angle above the base XY plane. With the legs
folding outward the knee sits at ``Mᵢ = (R + a cos θᵢ)·uᵢ + a sin θᵢ·ẑ``
(uᵢ the outward radial unit vector). Every knee lies on the mid-plane, the
perpendicular bisector of O_B O_E, so with O_E = r·n,
n = (sin φ cos δ, sin φ sin δ, cos φ)::

    n·Mᵢ = r/2   ⇔   a·(Aᵢ cos θᵢ + B sin θᵢ) = r/2 − R·Aᵢ,
                     Aᵢ = sin φ cos(δ − Φᵢ),  B = cos φ.

Writing A cos θ + B sin θ = ρ sin(θ + ψ) with ρ = √(A² + B²), ψ = atan2(A, B)
gives θ = asin(s) − ψ, s = (r/2 − R·A)/(a·ρ); the other root, π − asin(s) − ψ,
is the hyper-extended leg and is never used. ``|s| > 1`` has no real
solution. Inward folding replaces ``R + a cos θ`` by ``R − a cos θ``.

Forward kinematics is the plane through the three knees: its upward unit
normal is n and its distance from O_B is r/2.

Plate orientation: the mechanism's plate is the mirror image of the base across
the mid-plane, ``Rz(δ)·Ry(2φ)·Rz(−δ)`` (``"mirror"``, default). The paper's
literal formula ``Rz(δ)·Ry(φ)`` is kept as ``"paper"`` for comparison.

Frames and units: everything here is in the TILE frame (origin O_B, z up, x as
the tile is mounted; see ``docs/conventions.md``); lengths mm, angles rad.
All functions are vectorised over any leading shape and broadcast their
arguments; results are float64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numpy as np
import numpy.typing as npt

from tilenet.geometry import TileGeometry

__all__ = [
    "CORNER_NAMES",
    "IKFailure",
    "IKSolution",
    "SaturatedPose",
    "effector_centre",
    "joint_angles_from_pose",
    "phi_max",
    "phi_radially_symmetric",
    "plate_corners",
    "plate_rotation",
    "pose_from_joint_angles",
    "saturate_pose",
]

FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike
PlateModelName = Literal["mirror", "paper"]

#: Order of the four plate corners returned by :func:`plate_corners`: the plate
#: frame's (+x,+y), (−x,+y), (−x,−y), (+x,−y) corners, named as seen in the tile
#: frame with x east and y north. Counter-clockwise from above, starting at +45°.
CORNER_NAMES: tuple[str, str, str, str] = ("NE", "NW", "SW", "SE")
_CORNER_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])

_DEFAULT_TILE = TileGeometry()
_TWO_PI = 2.0 * math.pi
# Below this |sin φ| the tilt direction is numerically meaningless; δ := 0.
_FLAT_EPS = 1e-12
_BISECT_STEPS = 56


class IKFailure(IntEnum):
    """Why a pose has no admissible leg angles (per pose, see :class:`IKSolution`).

    When several legs fail, the reported reason is the most severe:
    UNREACHABLE (some leg has no real solution) before ABOVE_MAX before BELOW_MIN.
    """

    OK = 0
    UNREACHABLE = 1
    BELOW_MIN = 2
    ABOVE_MAX = 3


@dataclass(frozen=True, slots=True)
class IKSolution:
    """Result of :func:`joint_angles_from_pose` over a batch of shape ``S``.

    ``theta`` (S + (3,), rad): leg angles, NaN for every leg of a pose that is
    not ok (never clamped). ``ok`` (S, bool). ``reason`` (S, int8 of
    :class:`IKFailure`). ``leg_reason`` (S + (3,), int8): the reason per leg.
    ``theta_raw`` (S + (3,)): the real solution where one exists, even outside
    the limits (NaN where unreachable) — for diagnostics only.
    """

    theta: FloatArray
    ok: npt.NDArray[np.bool_]
    reason: npt.NDArray[np.int8]
    leg_reason: npt.NDArray[np.int8]
    theta_raw: FloatArray


@dataclass(frozen=True, slots=True)
class SaturatedPose:
    """Result of :func:`saturate_pose` (tile frame, rad and mm, batch shape ``S``).

    ``delta``, ``phi``, ``r`` (S): the pose actually taken; ``theta`` (S + (3,)):
    its leg angles; ``saturated`` (S, bool): φ was reduced; ``ok`` (S, bool):
    False where not even φ = 0 is reachable at that r (then pose and θ are NaN).
    """

    delta: FloatArray
    phi: FloatArray
    r: FloatArray
    theta: FloatArray
    saturated: npt.NDArray[np.bool_]
    ok: npt.NDArray[np.bool_]


def _f64(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def _leg_basis(tile: TileGeometry) -> tuple[FloatArray, FloatArray]:
    az = np.asarray(tile.leg_azimuths, dtype=np.float64)
    return np.cos(az), np.sin(az)


def _solve_legs(
    delta: FloatArray, phi: FloatArray, r: FloatArray, tile: TileGeometry
) -> FloatArray:
    """Raw θ (..., 3) of the bent-leg root, NaN where a leg has no real solution.

    θ = asin(s) − ψ is evaluated as one atan2: with c = √(1 − s²),
    sin θ ∝ s·B − c·A and cos θ ∝ c·B + s·A (the common factor ρ cancels).
    """
    cos_az, sin_az = _leg_basis(tile)
    sp = np.sin(phi)
    b = np.cos(phi)[..., None]
    a_i = (sp * np.cos(delta))[..., None] * cos_az
    a_i += (sp * np.sin(delta))[..., None] * sin_az
    # In-place arithmetic: at 10⁶ poses the temporaries, not the maths, dominate.
    rhs = a_i * (-tile.base_radius)
    rhs += (0.5 * r)[..., None]
    if tile.fold == "inward":
        # Knee at (R − a cos θ): the equation becomes a(−A cos θ + B sin θ) = r/2 − R·A.
        a_i = -a_i
    rho = a_i * a_i
    rho += b * b
    np.sqrt(rho, out=rho)
    rho *= tile.half_leg
    s = np.divide(rhs, rho, out=rhs)
    c = s * s
    np.subtract(1.0, c, out=c)
    with np.errstate(invalid="ignore"):
        np.sqrt(c, out=c)
    sin_t = s * b
    sin_t -= c * a_i
    c *= b
    c += s * a_i
    theta: FloatArray = np.arctan2(sin_t, c, out=sin_t)
    # r < 0 has no mechanism solution; NaN r/δ/φ already propagate.
    negative = r < 0
    if negative.any():
        theta[negative] = np.nan
    return theta


def joint_angles_from_pose(
    delta: ArrayLike, phi: ArrayLike, r: ArrayLike, tile: TileGeometry = _DEFAULT_TILE
) -> IKSolution:
    """Inverse kinematics: pose (δ rad, φ rad, r mm) in the tile frame → θ (rad).

    Arguments broadcast to a common shape ``S``; the result's ``theta`` has shape
    ``S + (3,)``. A pose is ok only if all three legs have a real, non
    hyper-extended solution within ``[theta_min, theta_max]``; otherwise its θ is
    NaN and ``reason`` says why. Negative or non-finite input is UNREACHABLE.
    """
    d, p, rr = np.broadcast_arrays(_f64(delta), _f64(phi), _f64(r))
    raw = _solve_legs(d, p, rr, tile)
    below = raw < tile.theta_min
    above = raw > tile.theta_max
    nan = np.isnan(raw)
    leg_reason = below.astype(np.int8) * np.int8(IKFailure.BELOW_MIN)
    leg_reason[above] = IKFailure.ABOVE_MAX
    leg_reason[nan] = IKFailure.UNREACHABLE
    any_nan, any_above, any_below = nan.any(-1), above.any(-1), below.any(-1)
    reason = np.where(
        any_nan,
        np.int8(IKFailure.UNREACHABLE),
        np.where(
            any_above,
            np.int8(IKFailure.ABOVE_MAX),
            np.where(any_below, np.int8(IKFailure.BELOW_MIN), np.int8(IKFailure.OK)),
        ),
    ).astype(np.int8)
    ok: npt.NDArray[np.bool_] = np.asarray(~(any_nan | any_above | any_below))
    theta = np.where(ok[..., None], raw, np.nan)
    return IKSolution(theta=theta, ok=ok, reason=reason, leg_reason=leg_reason, theta_raw=raw)


def _reachable(
    delta: FloatArray, phi: FloatArray, r: FloatArray, tile: TileGeometry
) -> npt.NDArray[np.bool_]:
    """Mask of IK ok, cheaper than building a full :class:`IKSolution`."""
    theta = _solve_legs(delta, phi, r, tile)
    ok: npt.NDArray[np.bool_] = np.all(
        (theta >= tile.theta_min) & (theta <= tile.theta_max), axis=-1
    )
    return ok


def pose_from_joint_angles(
    theta: ArrayLike, tile: TileGeometry = _DEFAULT_TILE
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Forward kinematics: θ (..., 3) rad → (δ, φ, r) in the tile frame.

    Closed form: the plane through the three knees has upward unit normal n and
    distance r/2 from O_B. δ ∈ [0, 2π), δ := 0 where the plate is flat
    (|sin φ| < 1e-12). Limits are not checked here (use IK for that).
    """
    th = _f64(theta)
    if th.shape[-1:] != (3,):
        raise ValueError(f"theta must have shape (..., 3), got {th.shape}")
    cos_az, sin_az = _leg_basis(tile)
    half = tile.half_leg
    sign = 1.0 if tile.fold == "outward" else -1.0
    radial = tile.base_radius + sign * half * np.cos(th)
    knees = np.stack([radial * cos_az, radial * sin_az, half * np.sin(th)], axis=-1)
    e1 = knees[..., 1, :] - knees[..., 0, :]
    e2 = knees[..., 2, :] - knees[..., 0, :]
    normal = np.cross(e1, e2)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    # Legs are numbered counter-clockwise, so e1 × e2 points up; flip defensively.
    normal = np.where(normal[..., 2:3] < 0, -normal, normal)
    dist = np.einsum("...i,...i->...", normal, knees[..., 0, :])
    r = 2.0 * dist
    horiz = np.hypot(normal[..., 0], normal[..., 1])
    phi = np.arctan2(horiz, normal[..., 2])
    delta = np.mod(np.arctan2(normal[..., 1], normal[..., 0]), _TWO_PI)
    delta = np.where(horiz < _FLAT_EPS, 0.0, delta)
    # mod can return exactly 2π for tiny negative angles.
    delta = np.where(delta >= _TWO_PI, 0.0, delta)
    return delta, phi, r


def effector_centre(delta: ArrayLike, phi: ArrayLike, r: ArrayLike) -> FloatArray:
    """O_E = r·n in the tile frame, shape ``S + (3,)``, mm."""
    d, p, rr = np.broadcast_arrays(_f64(delta), _f64(phi), _f64(r))
    sp = np.sin(p)
    return np.stack([rr * sp * np.cos(d), rr * sp * np.sin(d), rr * np.cos(p)], axis=-1)


def _rz(angle: FloatArray) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(angle), np.ones_like(angle)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def _ry(angle: FloatArray) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(angle), np.ones_like(angle)
    return np.stack(
        [np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2
    )


def plate_rotation(
    delta: ArrayLike, phi: ArrayLike, model: PlateModelName = "mirror"
) -> FloatArray:
    """Rotation from the plate frame to the tile frame, shape ``S + (3, 3)``.

    ``"mirror"``: Rz(δ)·Ry(2φ)·Rz(−δ) — the plate tilts by 2φ toward δ (its edge
    on the δ side goes down) and never yaws. ``"paper"``: Rz(δ)·Ry(φ) — tilts by
    φ and yaws by δ, as the paper writes it.
    """
    d, p = np.broadcast_arrays(_f64(delta), _f64(phi))
    if model == "mirror":
        return _rz(d) @ _ry(2.0 * p) @ _rz(-d)
    if model == "paper":
        return _rz(d) @ _ry(p)
    raise ValueError(f"plate model must be 'mirror' or 'paper', got {model!r}")


def plate_corners(
    delta: ArrayLike, phi: ArrayLike, r: ArrayLike, tile: TileGeometry = _DEFAULT_TILE
) -> FloatArray:
    """The four top corners of the plate in the tile frame, shape ``S + (4, 3)``, mm.

    Plate-frame corners are (±E_W/2, ±E_W/2, E_H), in :data:`CORNER_NAMES` order
    (NE, NW, SW, SE of the plate frame). The model is ``tile.plate_model``.
    """
    d, p, rr = np.broadcast_arrays(_f64(delta), _f64(phi), _f64(r))
    half = tile.effector_width / 2.0
    local = np.empty((4, 3))
    local[:, :2] = _CORNER_SIGNS * half
    local[:, 2] = tile.effector_height
    rot = plate_rotation(d, p, tile.plate_model)
    centre = effector_centre(d, p, rr)
    corners: FloatArray = np.einsum("...ij,kj->...ki", rot, local) + centre[..., None, :]
    return corners


def _phi_boundary(
    delta: FloatArray, r: FloatArray, lo: FloatArray, hi: FloatArray, tile: TileGeometry
) -> FloatArray:
    """Bisect φ between a reachable ``lo`` and an unreachable ``hi`` (same δ, r)."""
    for _ in range(_BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        good = _reachable(delta, mid, r, tile)
        lo = np.where(good, mid, lo)
        hi = np.where(good, hi, mid)
    return lo


def saturate_pose(
    delta: ArrayLike, phi: ArrayLike, r: ArrayLike, tile: TileGeometry = _DEFAULT_TILE
) -> SaturatedPose:
    """The nearest reachable pose with the same δ and r: the requested φ if it is
    reachable, otherwise a reachable φ on the workspace boundary below it (the
    tilt scaled down toward flat). Tile frame; rad, mm; vectorised.

    Where φ = 0 itself is unreachable at that r, ``ok`` is False and the pose is
    NaN: saturation never changes r.
    """
    d, p, rr = np.broadcast_arrays(_f64(delta), _f64(phi), _f64(r))
    d, p, rr = d.copy(), p.copy(), rr.copy()
    # A negative tilt is the same pose with δ turned by π; saturate in that form.
    neg = p < 0
    d[neg] += math.pi
    p[neg] = -p[neg]
    ok_req = _reachable(d, p, rr, tile)
    zero = np.zeros_like(p)
    ok_flat = _reachable(d, zero, rr, tile) & np.isfinite(p) & np.isfinite(d)
    need = ~ok_req & ok_flat
    phi_out = np.where(ok_req, p, np.nan)
    if np.any(need):
        phi_out[need] = _phi_boundary(d[need], rr[need], zero[need], p[need], tile)
    ok = ok_req | ok_flat
    delta_out = np.where(ok, np.mod(d, _TWO_PI), np.nan)
    r_out = np.where(ok, rr, np.nan)
    sol = joint_angles_from_pose(delta_out, phi_out, r_out, tile)
    return SaturatedPose(
        delta=delta_out, phi=phi_out, r=r_out, theta=sol.theta, saturated=need, ok=ok & sol.ok
    )


def phi_max(r: ArrayLike, delta: ArrayLike, tile: TileGeometry = _DEFAULT_TILE) -> FloatArray:
    """Largest reachable φ (rad) at radius r (mm) along tilt direction δ (tile frame).

    NaN where φ = 0 is unreachable at that r. The search bisects between φ = 0
    and φ = π/2 to ~1e-16 rad.
    """
    rr, d = np.broadcast_arrays(_f64(r), _f64(delta))
    zero = np.zeros(rr.shape)
    top = np.full(rr.shape, math.pi / 2)
    flat_ok = _reachable(d, zero, rr, tile)
    top_ok = _reachable(d, top, rr, tile)
    out = np.full(rr.shape, np.nan)
    out[top_ok & flat_ok] = math.pi / 2
    need = flat_ok & ~top_ok
    if np.any(need):
        out[need] = _phi_boundary(d[need], rr[need], zero[need], top[need], tile)
    return out


def phi_radially_symmetric(
    r: ArrayLike, tile: TileGeometry = _DEFAULT_TILE, samples: int = 61
) -> FloatArray:
    """φ_rs(r) = min over δ of φ_max(r, δ), rad; NaN where φ = 0 is unreachable.

    The legs' three-fold and mirror symmetry make δ ∈ [Φ₁ − π/3, Φ₁] a
    fundamental domain (for equally spaced azimuths; otherwise the full circle
    is searched). It is sampled ``samples`` times, then the bracket around the
    smallest sample is resampled (16 points, 5 rounds, each shrinking it ~7×),
    all vectorised over r.
    """
    rr = _f64(r)
    az = np.sort(np.mod(np.asarray(tile.leg_azimuths), _TWO_PI))
    gaps = np.diff(np.concatenate([az, az[:1] + _TWO_PI]))
    if np.allclose(gaps, _TWO_PI / 3):
        lo = np.full(rr.shape, az[0] - math.pi / 3)
        hi = np.full(rr.shape, az[0])
    else:
        lo = np.zeros(rr.shape)
        hi = np.full(rr.shape, _TWO_PI)
        samples *= 3
    best = np.full(rr.shape, np.inf)
    for n in (samples, 16, 16, 16, 16, 16):
        frac = np.linspace(0.0, 1.0, n)
        grid = lo[..., None] + (hi - lo)[..., None] * frac
        # NaN (φ = 0 unreachable) is the same for every δ: it stays NaN below.
        vals = np.nan_to_num(phi_max(rr[..., None], grid, tile), nan=np.inf)
        k = np.argmin(vals, axis=-1)
        best = np.minimum(best, np.take_along_axis(vals, k[..., None], -1)[..., 0])
        step = (hi - lo) / (n - 1)
        centre = np.take_along_axis(grid, k[..., None], -1)[..., 0]
        lo, hi = centre - step, centre + step
    out: FloatArray = np.where(np.isinf(best), np.nan, best)
    return out
