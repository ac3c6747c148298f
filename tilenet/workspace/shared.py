"""The shared workspace: α_max(D), β_max(D) and the minimum material length L_min(D).

α_max(D) is the largest α over all pose pairs of two edge-adjacent tiles that
both range over a workspace grid W; β_max(D) likewise for diagonal tiles; the
tiles are decoupled (every pose pair allowed) when L ≥ L_min = max(α_max, β_max/√2).

Reduced evaluation (what the paper describes: pairs, never P⁹ combinations):

* Swapping the roles of A and B turns the west/north/north-west/north-east
  neighbours into the east/south/south-east/south-west ones, so only those four
  offsets matter.
* W is invariant under δ → −δ (the grid's δ values are symmetric about 0), and
  mirroring the pair across the line of centres swaps the NE–NW and SE–SW corner
  pairs of the east neighbour: one corner pair suffices there. The same mirror
  maps the south-east diagonal onto the south-west one.
* Under the mirror plate model the plate never yaws, so with a grid that keeps
  the square's quarter turns (``n_delta`` a multiple of 4) the south neighbour
  is the east one turned by 90°: one offset and one corner pair give α_max,
  one diagonal gives β_max. The paper model's plate yaws by δ and breaks this,
  so there the south neighbour's two corner pairs are evaluated too.
* Each remaining corner-pair term max over (a, b) of |q_b + o(D) − p_a| is
  evaluated for all D at once from one Gram matrix: |q + o − p|² =
  |q|² + |p|² − 2p·q + 2o·(q − p) + |o|², a matrix product plus rank-one terms.

The naive evaluation computes α (both corner pairs) for all eight neighbours
of a tile, every pose pair, every D, by explicit differences; tests and the
benchmark use it as the check.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tilenet.geometry import TileGeometry
from tilenet.kinematics import plate_corners
from tilenet.workspace.material import DIAGONAL_CORNERS, EDGE_CORNERS, corner_offset

__all__ = [
    "SharedWorkspace",
    "alpha_beta_max",
    "alpha_beta_max_naive",
]

FloatArray = npt.NDArray[np.float64]
Progress = Callable[[float], None]
_DEFAULT_TILE = TileGeometry()
# Rows of A poses per Gram block: bounds memory to _CHUNK × P float64s.
_CHUNK = 512


@dataclass(frozen=True, slots=True)
class SharedWorkspace:
    """α_max, β_max and L_min (mm) per spacing D (mm), arrays of shape (K,)."""

    spacing: FloatArray
    alpha_max: FloatArray
    beta_max: FloatArray

    @property
    def l_min(self) -> FloatArray:
        """Smallest material length that decouples the tiles: max(α_max, β_max/√2)."""
        out: FloatArray = np.maximum(self.alpha_max, self.beta_max / math.sqrt(2))
        return out


def _max_gap(
    pa: FloatArray, qb: FloatArray, offsets: FloatArray, progress: Progress | None = None
) -> FloatArray:
    """max over (a, b) of |qb[b] + offsets[k] − pa[a]| for every k, shape (K,)."""
    pa2 = np.einsum("ij,ij->i", pa, pa)
    qb2 = np.einsum("ij,ij->i", qb, qb)
    o2 = np.einsum("ij,ij->i", offsets, offsets)
    q_o = qb @ offsets.T  # (P, K)
    p_o = pa @ offsets.T
    best = np.full(len(offsets), -np.inf)
    n = len(pa)
    for start in range(0, n, _CHUNK):
        stop = min(start + _CHUNK, n)
        base = qb2[None, :] - 2.0 * (pa[start:stop] @ qb.T) + pa2[start:stop, None]
        for k in range(len(offsets)):
            term = base + (2.0 * q_o[:, k])[None, :] - (2.0 * p_o[start:stop, k])[:, None]
            best[k] = max(best[k], float(term.max()) + o2[k])
        if progress is not None:
            progress(stop / n)
    out: FloatArray = np.sqrt(np.maximum(best, 0.0))
    return out


def alpha_beta_max(
    spacings: npt.ArrayLike,
    poses: npt.ArrayLike,
    tile: TileGeometry = _DEFAULT_TILE,
    progress: Progress | None = None,
) -> SharedWorkspace:
    """Reduced α_max(D), β_max(D) over all pose pairs of the grid ``poses``.

    ``poses`` (P, 3): a pose grid symmetric under δ → −δ and, for the mirror
    model, under δ → δ + π/2 (as :func:`radially_symmetric_poses` builds);
    ``spacings`` (K,) in mm. Plate model from ``tile``.
    """
    d = np.atleast_1d(np.asarray(spacings, dtype=np.float64))
    w = np.asarray(poses, dtype=np.float64)
    corners = plate_corners(w[:, 0], w[:, 1], w[:, 2], tile)
    terms: list[tuple[tuple[int, int], int, int, str]] = [((0, 1), *EDGE_CORNERS[(0, 1)][0], "a")]
    if tile.plate_model != "mirror":
        terms += [((1, 0), *pair, "a") for pair in EDGE_CORNERS[(1, 0)]]
    terms.append(((1, 1), *DIAGONAL_CORNERS[(1, 1)], "b"))
    a_max = np.zeros(len(d))
    b_max = np.zeros(len(d))
    for i, (offset, ia, ib, kind) in enumerate(terms):
        offsets = np.stack([corner_offset(offset, float(x)) for x in d])

        def part(frac: float, i: int = i) -> None:
            if progress is not None:
                progress((i + frac) / len(terms))

        gap = _max_gap(corners[:, ia], corners[:, ib], offsets, part)
        if kind == "a":
            a_max = np.maximum(a_max, gap)
        else:
            b_max = np.maximum(b_max, gap)
    return SharedWorkspace(spacing=d, alpha_max=a_max, beta_max=b_max)


def alpha_beta_max_naive(
    spacings: Sequence[float] | npt.ArrayLike,
    poses: npt.ArrayLike,
    tile: TileGeometry = _DEFAULT_TILE,
) -> SharedWorkspace:
    """α_max, β_max by brute force: all eight neighbours, all pose pairs, every D."""
    d = np.atleast_1d(np.asarray(spacings, dtype=np.float64))
    w = np.asarray(poses, dtype=np.float64)
    corners = plate_corners(w[:, 0], w[:, 1], w[:, 2], tile)
    a_max = np.zeros(len(d))
    b_max = np.zeros(len(d))
    n = len(w)
    step = max(1, _CHUNK // 8)
    for k, spacing in enumerate(d):
        for offset, pairs in EDGE_CORNERS.items():
            cb = corners + corner_offset(offset, float(spacing))
            for start in range(0, n, step):
                ca = corners[start : start + step, None]
                gaps = [
                    np.linalg.norm(cb[None, :, ib] - ca[..., ia, :], axis=-1) for ia, ib in pairs
                ]
                a_max[k] = max(a_max[k], float(np.max(np.maximum(*gaps))))
        for offset, (ia, ib) in DIAGONAL_CORNERS.items():
            cb = corners + corner_offset(offset, float(spacing))
            for start in range(0, n, step):
                ca = corners[start : start + step, None]
                gap = np.linalg.norm(cb[None, :, ib] - ca[..., ia, :], axis=-1)
                b_max[k] = max(b_max[k], float(gap.max()))
    return SharedWorkspace(spacing=d, alpha_max=a_max, beta_max=b_max)
