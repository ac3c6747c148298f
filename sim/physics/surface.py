"""The 2.5D manipulation surface: plates, material strips and centre patches.

Theory of operation
-------------------
The surface is a height field z(x, y) over the array frame (x east, y north,
z up, mm), assembled from four kinds of *piece*. Each piece is a quadrilateral
in plan view with parameters (s, t) ∈ [0, 1]², corners ``q00, q10, q01, q11``
(3D points) and a height function of (s, t); neighbouring pieces share their
boundary curves exactly, so the field is continuous.

* **plate** — the top face of a tile's end-effector: the E_W square at height
  E_H above O_E along the plate normal, posed by :func:`tilenet.kinematics.plate_corners`.
  Its plan view is a parallelogram and z is bilinear in (s, t), which is exact
  for a plane. s runs along +x, t along +y of the plate frame.
* **strip** — the material between the facing edges of two edge neighbours.
  For each s along the edge, the section between the two edge points A(s) and
  B(s) is a catenary of arc length L in the vertical plane through them
  (:mod:`sim.physics.catenary`), sagging when slack and straight once the
  chord reaches L; t is the horizontal fraction from A to B. The catenary is
  solved at :data:`STRIP_SAMPLES` stations along the edge (lazily, per strip,
  per pose update) and its sag below the chord interpolated linearly between
  stations.
* **centre** — the square between four tiles, bounded by the sides of its four
  strips. It is a Coons-style transfinite patch: z = P(u, v) − √(d_u² + d_v²),
  where P is bilinear in the four corner heights and d_u, d_v ≤ 0 are the
  strips' sags below their chords blended across the patch in each
  direction. Adding d_u + d_v (the plain Coons patch, or the sum of two sags)
  keeps the boundaries but doubles the depth at the middle of a uniformly slack
  square — ~31 mm too deep against MuJoCo in our notes. Combining in
  quadrature keeps every boundary curve and makes a uniformly slack square sag
  by √2 × the strip sag, which is exactly the catenary of length √2·L over the
  diagonal corner gap (the material the paper assigns to diagonal neighbours).

Plan-view pieces are found by inverse bilinear mapping among the nine pieces
that can overlap a point's nominal grid cell (4 plates, 4 strips, 1 centre);
points in no piece are off the array (NaN height). Piece numbering and the
candidate tables live in :mod:`sim.physics.layout`, the plan-view inversion in
:mod:`sim.physics.bilinear`.

Not modelled: material stretch, bending stiffness, snap-through, the sheet
giving way under the object's weight, strips tilting out of the vertical plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.physics.bilinear import EDGE_TOL, bilinear, inverse_bilinear, inverse_bilinear_point
from sim.physics.catenary import CatenaryParams, catenary_offset, solve_catenary
from sim.physics.layout import BLOCK_REACH, PieceKind, layout
from tilenet.geometry import ArrayGeometry
from tilenet.kinematics import plate_corners

__all__ = ["BLOCK_REACH", "STRIP_SAMPLES", "PieceKind", "SurfaceGeometry", "SurfacePoint"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

#: Stations along each strip's edge at which the catenary is solved.
STRIP_SAMPLES = 5
_STATIONS = np.linspace(0.0, 1.0, STRIP_SAMPLES)[None, :, None]


@dataclass(frozen=True)
class SurfacePoint:
    """Points located on the surface: ``piece`` index (−1 off the array),
    piece parameters ``s``, ``t`` ∈ [0, 1], shape (N,)."""

    piece: IntArray
    s: FloatArray
    t: FloatArray


_STRIP, _CENTRE = int(PieceKind.STRIP), int(PieceKind.CENTRE)


class SurfaceGeometry:
    """The surface for one set of plate poses (immutable once built).

    ``poses`` is (rows, cols, 3) of (δ, φ, r) per tile in the ARRAY frame
    (δ measured from the array's +x, rad; r mm), i.e. already including any
    mounting yaw. The plate model is ``array.tile.plate_model``.

    Work is lazy and local: plate corners and strip catenaries are computed for
    the tiles and strips a query touches, and taken over from ``previous``
    (the surface before the latest pose update) for tiles whose pose is
    unchanged, so a single object costs the same on any array size.
    """

    def __init__(
        self, array: ArrayGeometry, poses: FloatArray, previous: SurfaceGeometry | None = None
    ) -> None:
        self.array = array
        lay = layout(array.rows, array.cols)
        self.layout = lay
        self.poses = poses
        self._flat_poses = poses.reshape(-1, 3)
        if previous is not None and previous.array is not array:
            previous = None  # only the same configuration object shares work
        self._x00: float
        self._y00: float
        self._pitch: float
        self._tile_xy: FloatArray
        if previous is not None:
            self._x00, self._y00, self._pitch = previous._x00, previous._y00, previous._pitch
            self._tile_xy = previous._tile_xy
        else:
            x00, y00 = array.tile_centre(0, 0)
            self._x00, self._y00, self._pitch = x00, y00, array.spacing
            cx = x00 + np.arange(array.cols) * array.spacing
            cy = y00 - np.arange(array.rows) * array.spacing
            grid = np.broadcast_arrays(cx[None, :], cy[:, None])
            self._tile_xy = np.stack(grid, -1).reshape(-1, 2)
        n_tiles = array.rows * array.cols
        self._corners = np.empty((n_tiles, 4, 3))
        self._tile_done = np.zeros(n_tiles, dtype=bool)
        self._length = array.material_length
        ns_ = lay.n_strip
        self._cat = np.empty((5, ns_, STRIP_SAMPLES))  # a, x0, h, v, taut (as 0/1)
        self._cat_done = np.zeros(ns_, dtype=bool)
        # The previous surface's strips: Newton's warm start.
        self._prev_cat = previous._cat if previous is not None else None
        self._prev_done = previous._cat_done if previous is not None else None
        self._quad_cache: dict[int, list[float]] = {}
        self._blocks_ready: set[tuple[int, int]] = set()
        self._strip_cache: dict[int, list[list[float]]] = {}
        self._all_quads: FloatArray | None = None
        if previous is not None:
            same = np.all(previous._flat_poses == self._flat_poses, axis=-1)
            keep = same & previous._tile_done
            self._corners[keep] = previous._corners[keep]
            self._tile_done[keep] = True
            src = lay.quad_source[lay.strip0 : lay.centre0] // 4
            strip_keep = previous._cat_done & same[src].all(axis=-1)
            self._cat[:, strip_keep] = previous._cat[:, strip_keep]
            self._cat_done[strip_keep] = True

    # -- plates -----------------------------------------------------------------

    def _ensure_tiles(self, tiles: IntArray | list[int]) -> None:
        idx = np.asarray(tiles, dtype=np.intp)
        need = idx[~self._tile_done[idx]]
        if need.size == 0:
            return
        p = self._flat_poses[need]
        # Array-frame δ straight into the tile-frame formula: the plate's
        # orientation in the array frame does not depend on the mounting yaw,
        # and the corner labels come out array-frame, as in
        # tilenet.frames.plate_corners_array (a test holds the two equal);
        # this form works on just the tiles a query needs.
        c = plate_corners(p[:, 0], p[:, 1], p[:, 2], self.array.tile)
        c[..., :2] += self._tile_xy[need][:, None, :]
        self._corners[need] = c
        self._tile_done[need] = True

    @property
    def corners(self) -> FloatArray:
        """Plate top corners, (rows, cols, 4, 3) in CORNER_NAMES order, array frame, mm."""
        self._ensure_tiles(np.arange(self._tile_done.size))
        out: FloatArray = self._corners.reshape(self.array.rows, self.array.cols, 4, 3)
        return out

    @property
    def quads(self) -> FloatArray:
        """Every piece's q00, q10, q01, q11, (n_piece, 4, 3), array frame, mm."""
        if self._all_quads is None:
            flat = self.corners.reshape(-1, 3)
            self._all_quads = flat[self.layout.quad_source]
        return self._all_quads

    def _quad_list(self, pid: int) -> list[float]:
        """Piece ``pid``'s corners as 12 floats (q00 xyz, q10, q01, q11)."""
        q = self._quad_cache.get(pid)
        if q is None:
            self._prepare_block(*self.layout.piece_cell[pid])
            q = self._corners.reshape(-1, 3)[self.layout.quad_source[pid]].ravel().tolist()
            self._quad_cache[pid] = q
        return q

    # -- strips ---------------------------------------------------------------

    def _solve_strips(self, strip_ids: IntArray) -> None:
        """Solve (and cache) the catenaries of the given strips (0-based among strips)."""
        need = strip_ids[~self._cat_done[strip_ids]]
        if need.size == 0:
            return
        if need.size > 1 and np.any(need[1:] <= need[:-1]):
            need = np.unique(need)
        lay = self.layout
        src = lay.quad_source[lay.strip0 + need]
        self._ensure_tiles(np.unique(src // 4))
        q = self._corners.reshape(-1, 3)[src]  # (n, 4, 3)
        s = _STATIONS
        a_pt = (1 - s) * q[:, None, 0] + s * q[:, None, 1]
        b_pt = (1 - s) * q[:, None, 2] + s * q[:, None, 3]
        d = b_pt - a_pt
        guess = None
        if (
            self._prev_cat is not None
            and self._prev_done is not None
            and self._prev_done[need].all()
        ):
            guess = self._prev_cat[2, need] / (2.0 * self._prev_cat[0, need])
        p = solve_catenary(np.hypot(d[..., 0], d[..., 1]), d[..., 2], self._length, guess)
        cat = self._cat
        cat[0, need], cat[1, need], cat[2, need], cat[3, need] = p.a, p.x0, p.h, p.v
        cat[4, need] = p.taut
        self._cat_done[need] = True

    def strip_sag(self, strip_ids: IntArray, s: FloatArray, t: FloatArray) -> FloatArray:
        """Height of strip material below its chord at (s, t) (≤ 0, mm).

        ``strip_ids`` index strips from 0 (not piece indices)."""
        self._solve_strips(strip_ids)
        pos = np.clip(s, 0.0, 1.0) * (STRIP_SAMPLES - 1)
        k = np.minimum(pos.astype(np.intp), STRIP_SAMPLES - 2)
        w = pos - k
        out = np.zeros_like(s)
        for kk, ww in ((k, 1.0 - w), (k + 1, w)):
            params = CatenaryParams(
                a=self._cat[0, strip_ids, kk],
                x0=self._cat[1, strip_ids, kk],
                h=self._cat[2, strip_ids, kk],
                v=self._cat[3, strip_ids, kk],
                taut=self._cat[4, strip_ids, kk] > 0.5,
            )
            out += ww * (catenary_offset(params, t) - params.v * t)
        return out

    def strip_taut(self, strip_ids: IntArray) -> npt.NDArray[np.bool_]:
        """(n, STRIP_SAMPLES) flags: is each station of each strip straight?"""
        self._solve_strips(strip_ids)
        out: npt.NDArray[np.bool_] = self._cat[4, strip_ids] > 0.5
        return out

    # -- locating and evaluating ----------------------------------------------

    def locate(self, x: npt.ArrayLike, y: npt.ArrayLike) -> SurfacePoint:
        """Find the piece under each plan-view point (x, y) (mm, array frame)."""
        xx = np.atleast_1d(np.asarray(x, dtype=np.float64)).ravel()
        yy = np.atleast_1d(np.asarray(y, dtype=np.float64)).ravel()
        lay = self.layout
        cand_rows, cand_cols = lay.candidates.shape[:2]
        cf = (xx - self._x00) / self._pitch
        rf = (self._y00 - yy) / self._pitch
        c0 = np.clip(np.floor(cf).astype(np.intp), 0, cand_cols - 1)
        r0 = np.clip(np.floor(rf).astype(np.intp), 0, cand_rows - 1)
        cand = lay.candidates[r0, c0]  # (N, 9)
        valid = cand >= 0
        quads = self.quads[np.where(valid, cand, 0), :, :2]  # (N, 9, 4, 2)
        p = np.stack([xx, yy], axis=-1)[:, None, :]
        s, t = inverse_bilinear(quads, p)
        lo, hi = -EDGE_TOL, 1.0 + EDGE_TOL
        inside = valid & (s >= lo) & (s <= hi) & (t >= lo) & (t <= hi)
        first = np.argmax(inside, axis=1)
        rows = np.arange(xx.size)
        found = inside[rows, first]
        piece = np.where(found, cand[rows, first], -1)
        return SurfacePoint(
            piece=piece,
            s=np.clip(np.where(found, s[rows, first], 0.0), 0.0, 1.0),
            t=np.clip(np.where(found, t[rows, first], 0.0), 0.0, 1.0),
        )

    def material_point(self, where: SurfacePoint) -> FloatArray:
        """3D positions (N, 3) of the surface material at located points
        (array frame, mm); NaN rows for points off the array."""
        piece = where.piece
        on = piece >= 0
        pid = np.where(on, piece, 0)
        s, t = where.s, where.t
        xyz = bilinear(self.quads[pid], s, t)
        kind = self.layout.kind[pid]
        strip = on & (kind == PieceKind.STRIP)
        if strip.any():
            sid = pid[strip] - self.layout.strip0
            xyz[strip, 2] += self.strip_sag(sid, s[strip], t[strip])
        centre = on & (kind == PieceKind.CENTRE)
        if centre.any():
            xyz[centre, 2] -= self._centre_depth(pid[centre], s[centre], t[centre])
        xyz[~on] = np.nan
        return xyz

    def _centre_depth(self, pid: IntArray, u: FloatArray, v: FloatArray) -> FloatArray:
        """Depth (≥ 0, mm) of centre patches below their bilinear corner surface."""
        lay = self.layout
        st = lay.centre_strips[pid - lay.centre0] - lay.strip0  # (n, 4): S, N, W, E
        n = u.size
        ids = st.T.reshape(-1)
        ss = np.concatenate([np.ones(n), np.zeros(n), np.ones(n), np.zeros(n)])
        tt = np.concatenate([u, u, v, v])
        sag = self.strip_sag(ids, ss, tt).reshape(4, n)
        d_u = (1 - v) * sag[0] + v * sag[1]
        d_v = (1 - u) * sag[2] + u * sag[3]
        out: FloatArray = np.sqrt(d_u * d_u + d_v * d_v)
        return out

    def heights(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Surface height z (mm) at plan-view points, same shape as ``x``
        broadcast with ``y``; NaN off the array."""
        xx, yy = np.broadcast_arrays(
            np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        )
        z = self.material_point(self.locate(xx, yy))[:, 2]
        out: FloatArray = z.reshape(xx.shape)
        return out

    # -- one point at a time (the object's hot path) -----------------------------
    # Plain-float versions of locate/material_point for single points: a handful
    # of numpy calls cost more than the whole scalar evaluation. Tests hold the
    # two paths equal.

    def _prepare_block(self, r0: int, c0: int) -> None:
        """Corners and catenaries around candidate cell (r0, c0), in one batch each."""
        if (r0, c0) in self._blocks_ready:
            return
        tiles, strips = self.layout.block(r0, c0)
        self._ensure_tiles(tiles)
        if strips.size:
            self._solve_strips(strips)
        # Every cell of the block now has its own pieces ready.
        rows, cols = self.layout.candidates.shape[:2]
        reach = BLOCK_REACH
        self._blocks_ready.update(
            (r, c)
            for r in range(max(r0 - reach, 0), min(r0 + reach + 1, rows))
            for c in range(max(c0 - reach, 0), min(c0 + reach + 1, cols))
        )

    def locate_point(self, x: float, y: float, hint: int = -1) -> tuple[int, float, float] | None:
        """(piece, s, t) under the plan-view point (x, y) (mm), None off the array.

        ``hint``: a piece to try first (e.g. the one found for this point last
        step); pieces only share boundaries, so the answer is the same."""
        if hint >= 0:
            st = inverse_bilinear_point(self._quad_list(hint), x, y)
            if st is not None:
                return hint, st[0], st[1]
        lay = self.layout
        cand_rows, cand_cols = lay.candidates.shape[:2]
        c0 = min(max(math.floor((x - self._x00) / self._pitch), 0), cand_cols - 1)
        r0 = min(max(math.floor((self._y00 - y) / self._pitch), 0), cand_rows - 1)
        if (r0, c0) not in self._blocks_ready:
            self._prepare_block(r0, c0)
        for pid in lay.candidate_lists[r0][c0]:
            st = inverse_bilinear_point(self._quad_list(pid), x, y)
            if st is not None:
                return pid, st[0], st[1]
        return None

    def material_point_at(self, pid: int, s: float, t: float) -> tuple[float, float, float]:
        """The material point with parameters (s, t) of piece ``pid``, array frame, mm."""
        q = self._quad_list(pid)
        a, b, c, d = (1 - s) * (1 - t), s * (1 - t), (1 - s) * t, s * t
        x = a * q[0] + b * q[3] + c * q[6] + d * q[9]
        y = a * q[1] + b * q[4] + c * q[7] + d * q[10]
        z = a * q[2] + b * q[5] + c * q[8] + d * q[11]
        lay = self.layout
        kind = lay.kind_list[pid]
        if kind == _STRIP:
            z += self._sag_point(pid - lay.strip0, s, t)
        elif kind == _CENTRE:
            south, north, west, east = lay.centre_strip_lists[pid - lay.centre0]
            d_u = (1 - t) * self._sag_point(south, 1.0, s) + t * self._sag_point(north, 0.0, s)
            d_v = (1 - s) * self._sag_point(west, 1.0, t) + s * self._sag_point(east, 0.0, t)
            z -= math.sqrt(d_u * d_u + d_v * d_v)
        return x, y, z

    def height_point(self, x: float, y: float, hint: int = -1) -> tuple[float, int]:
        """Surface height (mm) at one plan-view point, NaN off the array, and
        the piece found (−1 off the array); ``hint`` as for :meth:`locate_point`."""
        where = self.locate_point(x, y, hint)
        if where is None:
            return math.nan, -1
        return self.material_point_at(*where)[2], where[0]

    def _sag_point(self, sid: int, s: float, t: float) -> float:
        st = self._strip_cache.get(sid)
        if st is None:
            self._prepare_block(*self.layout.piece_cell[self.layout.strip0 + sid])
            self._solve_strips(np.array([sid]))
            st = self._cat[:, sid].tolist()
            self._strip_cache[sid] = st
        pos = min(max(s, 0.0), 1.0) * (STRIP_SAMPLES - 1)
        k = min(int(pos), STRIP_SAMPLES - 2)
        w = pos - k
        total = 0.0
        for kk, ww in ((k, 1.0 - w), (k + 1, w)):
            if ww == 0.0 or st[4][kk] > 0.5:
                continue
            a, x0, h, v = st[0][kk], st[1][kk], st[2][kk], st[3][kk]
            x = t * h
            total += ww * (
                2.0 * a * math.sinh((x - 2.0 * x0) / (2.0 * a)) * math.sinh(x / (2.0 * a)) - v * t
            )
        return total
