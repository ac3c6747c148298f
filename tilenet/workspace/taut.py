"""Pulling the material taut between a receiving and an assisting tile.

Set-up (array frame, mm and rad): the receiving tile A sits at the origin in a
fixed pose; the assisting tile B is its east neighbour at spacing D, tilting
along δ = 0, i.e. away from A along the line of centres. Tilting B away tightens
the strip between A's east edge and B's west edge; α = L makes it taut.

γ is the inclination to the horizontal of the straight line between
corresponding facing-edge corners (A's NE to B's NW, A's SE to B's SW; the larger
of the two), which is the taut strip's slope.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tilenet.geometry import TileGeometry
from tilenet.kinematics import joint_angles_from_pose, phi_max, plate_corners
from tilenet.workspace.material import EDGE_CORNERS, corner_offset
from tilenet.workspace.single import flat_r_range

__all__ = ["TautCurves", "TautOptimum", "pulling_taut", "strip_alpha_gamma", "taut_optimum"]

FloatArray = npt.NDArray[np.float64]
_DEFAULT_TILE = TileGeometry()
RECEIVING_FLAT: tuple[float, float, float] = (0.0, 0.0, 10.0)
_EAST = (0, 1)


def strip_alpha_gamma(
    phi: npt.ArrayLike,
    r: npt.ArrayLike,
    spacing: float,
    tile: TileGeometry = _DEFAULT_TILE,
    receiving: tuple[float, float, float] = RECEIVING_FLAT,
) -> tuple[FloatArray, FloatArray]:
    """(α mm, γ rad) of the strip for assisting poses (0, φ, r), broadcast shape."""
    p, rr = np.broadcast_arrays(np.asarray(phi, np.float64), np.asarray(r, np.float64))
    ca = plate_corners(*receiving, tile)
    cb = plate_corners(np.zeros_like(p), p, rr, tile) + corner_offset(_EAST, spacing)
    alphas = []
    gammas = []
    for ia, ib in EDGE_CORNERS[_EAST]:
        v = cb[..., ib, :] - ca[ia]
        alphas.append(np.linalg.norm(v, axis=-1))
        gammas.append(np.arctan2(np.abs(v[..., 2]), np.hypot(v[..., 0], v[..., 1])))
    return np.maximum(*alphas), np.maximum(*gammas)


@dataclass(frozen=True, slots=True)
class TautCurves:
    """Per radius r (J,) and material length L (K,): the largest reachable φ (rad)
    of the assisting tile with α ≤ L, and the largest γ (rad) over those poses.
    Shapes (J, K); NaN where even φ = 0 violates α ≤ L or is unreachable.
    ``taut`` (J, K, bool): the φ limit is set by the material, not the workspace."""

    radii: FloatArray
    lengths: FloatArray
    phi: FloatArray
    gamma: FloatArray
    taut: npt.NDArray[np.bool_]


def pulling_taut(
    spacing: float,
    lengths: npt.ArrayLike,
    radii: npt.ArrayLike,
    tile: TileGeometry = _DEFAULT_TILE,
    receiving: tuple[float, float, float] = RECEIVING_FLAT,
    n_phi: int = 1201,
) -> TautCurves:
    """Largest reachable φ and γ against L for several r of the assisting tile."""
    ll = np.atleast_1d(np.asarray(lengths, np.float64))
    rr = np.atleast_1d(np.asarray(radii, np.float64))
    top = phi_max(rr, 0.0, tile)  # (J,)
    frac = np.linspace(0.0, 1.0, n_phi)
    phis = np.nan_to_num(top)[:, None] * frac[None, :]  # (J, n)
    a, g = strip_alpha_gamma(phis, rr[:, None], spacing, tile, receiving)
    allowed = (a[:, :, None] <= ll[None, None, :]) & np.isfinite(top)[:, None, None]
    any_ok = allowed.any(axis=1)
    # φ grows with the index, so the last allowed index is the largest φ.
    last = n_phi - 1 - np.argmax(allowed[:, ::-1, :], axis=1)
    phi_best = np.where(any_ok, np.take_along_axis(phis, last, axis=1), np.nan)
    g_masked = np.where(allowed, g[:, :, None], -np.inf)
    gamma_best = np.where(any_ok, g_masked.max(axis=1), np.nan)
    taut = any_ok & (last < n_phi - 1)
    return TautCurves(radii=rr, lengths=ll, phi=phi_best, gamma=gamma_best, taut=taut)


@dataclass(frozen=True, slots=True)
class TautOptimum:
    """The assisting pose (0, φ, r) with α = L that maximises γ (rad, mm)."""

    r: float
    phi: float
    gamma: float
    alpha: float


def taut_optimum(
    spacing: float,
    length: float,
    tile: TileGeometry = _DEFAULT_TILE,
    receiving: tuple[float, float, float] = RECEIVING_FLAT,
    n_r: int = 600,
    n_phi: int = 121,
) -> TautOptimum | None:
    """Search (r, φ) of the assisting tile on the curve α = L for the largest γ.

    A grid over r (flat range) × φ (0 to the largest φ_max along δ = 0) locates
    every sign change of α − L between reachable neighbours along r; each is
    refined by bisection in r. None if the material can never be made taut.
    """
    r_lo, r_hi = flat_r_range(tile)
    radii = np.linspace(r_lo, r_hi, n_r)
    tops = phi_max(radii, 0.0, tile)
    phis = np.linspace(0.0, float(np.nanmax(tops)), n_phi)
    r_grid, p_grid = np.meshgrid(radii, phis, indexing="ij")  # (n_r, n_phi)
    reach = p_grid <= np.nan_to_num(tops, nan=-1.0)[:, None]
    a, _ = strip_alpha_gamma(p_grid, r_grid, spacing, tile, receiving)
    f = a - length
    cross = reach[:-1] & reach[1:] & (np.sign(f[:-1]) != np.sign(f[1:]))
    ii, jj = np.nonzero(cross)
    if len(ii) == 0:
        return None
    lo, hi = radii[ii].copy(), radii[ii + 1].copy()
    p = phis[jj]
    f_lo = f[ii, jj]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        fm = strip_alpha_gamma(p, mid, spacing, tile, receiving)[0] - length
        same = np.sign(fm) == np.sign(f_lo)
        lo = np.where(same, mid, lo)
        hi = np.where(same, hi, mid)
        f_lo = np.where(same, fm, f_lo)
    r_star = 0.5 * (lo + hi)
    a_star, g_star = strip_alpha_gamma(p, r_star, spacing, tile, receiving)
    # Bisection assumed reachability between reachable grid neighbours; verify it.
    g_star = np.where(joint_angles_from_pose(0.0, p, r_star, tile).ok, g_star, -np.inf)
    if not np.any(np.isfinite(g_star)):
        return None
    k = int(np.argmax(g_star))
    return TautOptimum(
        r=float(r_star[k]), phi=float(p[k]), gamma=float(g_star[k]), alpha=float(a_star[k])
    )
