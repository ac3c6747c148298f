"""Bilinear patches in plan view: forward map and its inverse, vectorised and scalar.

A patch has corners q00, q10, q01, q11 and parameters (s, t) ∈ [0, 1]²:
p(s, t) = (1 − t)·((1 − s)·q00 + s·q10) + t·((1 − s)·q01 + s·q11). The inverse
solves the quadratic in t with the cancellation-free root form, which also
covers parallelograms (no t² term). Units are the caller's (mm here).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = [
    "EDGE_TOL",
    "bilinear",
    "inverse_bilinear",
    "inverse_bilinear_cell",
    "inverse_bilinear_point",
]

FloatArray = npt.NDArray[np.float64]

#: Plan-view tolerance on (s, t) so points on shared boundaries are never lost.
EDGE_TOL = 1e-9


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    out: FloatArray = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def inverse_bilinear(quads: FloatArray, p: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(s, t) with p = bilinear(quads; s, t) in plan view.

    ``quads`` (..., 4, 2) as q00, q10, q01, q11; ``p`` (..., 2). NaN where no
    real solution exists. Solves the quadratic in t from
    (p − q00) × (e + t·g) = t·f × (e + t·g) with the cancellation-free root form,
    which also covers parallelograms (no t² term). Of its two roots, the one
    whose (s, t) lies in the patch wins; where both or neither do, the one with
    t nearer the middle (in a non-convex quad the map folds, and the root nearer
    the middle can be the fold's, outside the patch, while the other is inside).
    """
    q00, q10, q01, q11 = quads[..., 0, :], quads[..., 1, :], quads[..., 2, :], quads[..., 3, :]
    e = q10 - q00
    f = q01 - q00
    g = q00 - q10 - q01 + q11
    h = p - q00
    a2 = _cross(f, g)
    b1 = _cross(f, e) - _cross(h, g)
    c0 = -_cross(h, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b1 * b1 - 4.0 * a2 * c0
        root = np.sqrt(disc)
        q = -0.5 * (b1 + np.where(b1 >= 0.0, root, -root))
        t1 = q / a2
        t2 = c0 / q
        s1, s2 = _s_at(t1, e, f, g, h), _s_at(t2, e, f, g, h)
        in1, in2 = _inside(s1, t1), _inside(s2, t2)
        nearer1 = np.abs(t1 - 0.5) < np.abs(t2 - 0.5)
        nearer1 = np.where(np.isfinite(t1) & np.isfinite(t2), nearer1, ~np.isfinite(t2))
        first = np.where(in1 != in2, in1, nearer1)
    return np.where(first, s1, s2), np.where(first, t1, t2)


def _s_at(t: FloatArray, e: FloatArray, f: FloatArray, g: FloatArray, h: FloatArray) -> FloatArray:
    """s on the patch's line at parameter ``t`` nearest the point (h = p − q00)."""
    d = e + t[..., None] * g
    s: FloatArray = np.sum((h - t[..., None] * f) * d, axis=-1) / np.sum(d * d, axis=-1)
    return s


def _inside(s: FloatArray, t: FloatArray) -> npt.NDArray[np.bool_]:
    lo, hi = -EDGE_TOL, 1.0 + EDGE_TOL
    out: npt.NDArray[np.bool_] = (s >= lo) & (s <= hi) & (t >= lo) & (t <= hi)
    return out


def bilinear(q: FloatArray, s: FloatArray, t: FloatArray) -> FloatArray:
    """q (..., 4, D) as q00, q10, q01, q11 → (..., D)."""
    s_ = s[..., None]
    t_ = t[..., None]
    out: FloatArray = (1 - t_) * ((1 - s_) * q[..., 0, :] + s_ * q[..., 1, :]) + t_ * (
        (1 - s_) * q[..., 2, :] + s_ * q[..., 3, :]
    )
    return out


def inverse_bilinear_point(q: list[float], px: float, py: float) -> tuple[float, float] | None:
    """Scalar :func:`inverse_bilinear` with the inside test; q as 12 floats."""
    inside, s, t = inverse_bilinear_cell(q[0], q[1], q[3], q[4], q[6], q[7], q[9], q[10], px, py)
    return (s, t) if inside else None


def inverse_bilinear_cell(  # scalars, not arrays: sheet_kernels compiles it with numba
    x00: float,
    y00: float,
    x10: float,
    y10: float,
    x01: float,
    y01: float,
    x11: float,
    y11: float,
    px: float,
    py: float,
) -> tuple[bool, float, float]:
    """(inside, s, t) of plan point (px, py) in one patch: :func:`inverse_bilinear`'s
    arithmetic and root choice, (s, t) clipped to [0, 1]; (False, 0, 0) outside."""
    ex, ey = x10 - x00, y10 - y00
    fx, fy = x01 - x00, y01 - y00
    gx, gy = x00 - x10 - x01 + x11, y00 - y10 - y01 + y11
    hx, hy = px - x00, py - y00
    a2 = fx * gy - fy * gx
    b1 = (fx * ey - fy * ex) - (hx * gy - hy * gx)
    c0 = -(hx * ey - hy * ex)
    disc = b1 * b1 - 4.0 * a2 * c0
    if disc < 0.0:
        return False, 0.0, 0.0
    root = math.sqrt(disc)
    qq = -0.5 * (b1 + (root if b1 >= 0.0 else -root))
    lo, hi = -EDGE_TOL, 1.0 + EDGE_TOL
    found, best_s, best_t = False, 0.0, 0.0
    for k in range(2):
        if (a2 if k == 0 else qq) == 0.0:
            continue
        t = qq / a2 if k == 0 else c0 / qq
        dx, dy = ex + t * gx, ey + t * gy
        den = dx * dx + dy * dy
        if den == 0.0 or not math.isfinite(t):
            continue
        s = ((hx - t * fx) * dx + (hy - t * fy) * dy) / den
        if lo <= s <= hi and lo <= t <= hi and (not found or abs(t - 0.5) < abs(best_t - 0.5)):
            found, best_s, best_t = True, s, t
    if not found:
        return False, 0.0, 0.0
    return True, min(max(best_s, 0.0), 1.0), min(max(best_t, 0.0), 1.0)
