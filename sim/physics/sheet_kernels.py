"""Compiled substeps of the sheet (numba), the same arithmetic as :mod:`sim.physics.sheet_solver`.

Optional: needs the ``[fast]`` extra (``numba``). :data:`AVAILABLE` says
whether it imported; :func:`sim.physics.sheet_solver.substeps` falls back to
the numpy path otherwise. The kernel runs ``n`` substeps in one call: the
forces (gravity, the bending stencil and its damping, external loads),
symplectic Euler for free nodes, the bonded nodes put on their plates, one
XPBD sweep over the springs colour by colour (in the numpy path's order), the
floor, and v = (x − x_prev)/h. A test holds the two paths together.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from sim.physics.bilinear import inverse_bilinear_cell

__all__ = ["AVAILABLE", "locate_in_block", "locate_near", "run_substeps"]

FloatArray = npt.NDArray[np.float64]

try:
    _numba: Any = importlib.import_module("numba")
except ImportError:  # the [fast] extra is optional
    _numba = None

#: Whether the compiled kernel can run here.
AVAILABLE: bool = _numba is not None
#: One cell's inverse bilinear map (compiled with the rest by :func:`_compile`).
_inverse_bilinear = inverse_bilinear_cell


def _substeps_py(  # a kernel takes flat arrays, not objects
    x: FloatArray,
    v: FloatArray,
    mass: FloatArray,
    w: FloatArray,
    free: npt.NDArray[np.bool_],
    load: FloatArray,
    bonded: npt.NDArray[np.intp],
    bonded_from: FloatArray,
    bonded_to: FloatArray,
    fractions: FloatArray,
    spr: FloatArray,
    spr_ab: npt.NDArray[np.intp],
    colours: npt.NDArray[np.intp],
    cu: FloatArray,
    cv: FloatArray,
    bend: FloatArray,
    active: npt.NDArray[np.bool_],
    nv: int,
    nu: int,
    h: float,
    gravity: float,
    floor: float,
    reaction: FloatArray,
) -> None:
    """``spr`` (S, 4): rest, stiffness, damping, buckling force; ``spr_ab`` (S, 2); ``colours``
    the start of each colour in them (plus the end); ``bend`` (2, nv, nu):
    D·A and the damping c·A per node; ``active`` (nv, nu): whether the
    5-point stencil at a node touches a free node (the others only push
    bonded nodes, which are then put on their plates); ``fractions`` (n,) how
    far along its ramp each substep's bonded position is. ``reaction`` (N, 3)
    receives, at the bonded nodes, the mean force the sheet exerted on them
    over the call (kg·mm/s²): the springs' constraint forces Δλ·∇C/h², the
    bending force, external loads and the nodes' own (and lumped) weight —
    what the plates carry."""
    n_nodes = nv * nu
    reaction[:, :] = 0.0
    inv_h2 = 1.0 / (h * h)
    f = np.zeros((n_nodes, 3))
    qx = np.zeros((n_nodes, 3))
    qv = np.zeros((n_nodes, 3))
    x_prev = np.zeros((n_nodes, 3))
    # Per spring, constant over the call (h and the masses are): γ and the
    # denominator of Δλ (module docstring of sheet_solver).
    n_spr = spr.shape[0]
    gam = np.empty(n_spr)
    inv_den = np.empty(n_spr)
    for s in range(n_spr):
        k_s = spr[s, 1]
        alpha = 1.0 / (k_s * h * h)
        gam[s] = spr[s, 2] / (k_s * h)
        inv_den[s] = 1.0 / ((1.0 + gam[s]) * (w[spr_ab[s, 0]] + w[spr_ab[s, 1]]) + alpha)
    for k in range(fractions.shape[0]):
        f[:, :] = load
        _laplacian2(x, v, qx, qv, cu, cv, active, nv, nu)
        _bend_forces(qx, qv, f, bend, cu, cv, active, nv, nu)
        for r in range(bonded.shape[0]):
            p = bonded[r]
            for c in range(3):
                reaction[p, c] += f[p, c]
            reaction[p, 2] -= gravity * mass[p]
        _integrate(x, v, x_prev, f, mass, w, free, h, gravity)
        frac = fractions[k]
        for r in range(bonded.shape[0]):
            p = bonded[r]
            for c in range(3):
                x[p, c] = bonded_from[r, c] + frac * (bonded_to[r, c] - bonded_from[r, c])
        for col in range(colours.shape[0] - 1):
            for s in range(colours[col], colours[col + 1]):
                _project(
                    x,
                    x_prev,
                    w,
                    spr_ab[s, 0],
                    spr_ab[s, 1],
                    spr[s, 0],
                    gam[s],
                    inv_den[s],
                    spr[s, 3] * h * h,
                    reaction,
                    inv_h2,
                )
        _floor_and_velocity(x, v, x_prev, free, h, floor)
    n_sub = max(fractions.shape[0], 1)
    for r in range(bonded.shape[0]):
        p = bonded[r]
        for c in range(3):
            reaction[p, c] /= n_sub


def _integrate(
    x: FloatArray,
    v: FloatArray,
    x_prev: FloatArray,
    f: FloatArray,
    mass: FloatArray,
    w: FloatArray,
    free: npt.NDArray[np.bool_],
    h: float,
    gravity: float,
) -> None:
    """Remember x; symplectic Euler for the free nodes under f and gravity."""
    for p in range(x.shape[0]):
        x_prev[p, 0], x_prev[p, 1], x_prev[p, 2] = x[p, 0], x[p, 1], x[p, 2]
        if free[p]:
            f[p, 2] -= gravity * mass[p]
            for c in range(3):
                v[p, c] += h * f[p, c] * w[p]
                x[p, c] += h * v[p, c]


def _floor_and_velocity(
    x: FloatArray,
    v: FloatArray,
    x_prev: FloatArray,
    free: npt.NDArray[np.bool_],
    h: float,
    floor: float,
) -> None:
    """Free nodes below the floor back on it (sticking), then v = (x − x_prev)/h."""
    for p in range(x.shape[0]):
        if free[p] and x[p, 2] < floor:
            x[p, 2] = floor
            x[p, 0], x[p, 1] = x_prev[p, 0], x_prev[p, 1]
        for c in range(3):
            v[p, c] = (x[p, c] - x_prev[p, c]) / h


def _laplacian2(
    x: FloatArray,
    v: FloatArray,
    qx: FloatArray,
    qv: FloatArray,
    cu: FloatArray,
    cv: FloatArray,
    active: npt.NDArray[np.bool_],
    nv: int,
    nu: int,
) -> None:
    """qx = n n·L·x and qv = n n·L·v at the active nodes (the u then the v
    stencil, the numpy path's order of additions; n the node normal)."""
    for j in range(nv):
        for i in range(nu):
            p = j * nu + i
            for c in range(3):
                qx[p, c] = 0.0
                qv[p, c] = 0.0
            if not active[j, i]:
                continue
            if 0 < i < nu - 1:
                a0, a1, a2 = cu[i, 0], cu[i, 1], cu[i, 2]
                for c in range(3):
                    qx[p, c] += a0 * x[p - 1, c] + a1 * x[p, c] + a2 * x[p + 1, c]
                    qv[p, c] += a0 * v[p - 1, c] + a1 * v[p, c] + a2 * v[p + 1, c]
            if 0 < j < nv - 1:
                b0, b1, b2 = cv[j, 0], cv[j, 1], cv[j, 2]
                for c in range(3):
                    qx[p, c] += b0 * x[p - nu, c] + b1 * x[p, c] + b2 * x[p + nu, c]
                    qv[p, c] += b0 * v[p - nu, c] + b1 * v[p, c] + b2 * v[p + nu, c]
            _keep_normal_part(x, qx, qv, p, i, j, nv, nu)


def _keep_normal_part(
    x: FloatArray, qx: FloatArray, qv: FloatArray, p: int, i: int, j: int, nv: int, nu: int
) -> None:
    """qx[p], qv[p] ← their components along node p's unit normal (the cross
    product of the central differences along u and v, one-sided at the ends;
    zero where it vanishes): only that part of L·x is curvature, the rest is
    in-plane strain (:func:`sim.physics.sheet_grid.node_normals`)."""
    pu = p + 1 if i < nu - 1 else p
    mu = p - 1 if i > 0 else p
    pv = p + nu if j < nv - 1 else p
    mv = p - nu if j > 0 else p
    ux, uy, uz = x[pu, 0] - x[mu, 0], x[pu, 1] - x[mu, 1], x[pu, 2] - x[mu, 2]
    vx, vy, vz = x[pv, 0] - x[mv, 0], x[pv, 1] - x[mv, 1], x[pv, 2] - x[mv, 2]
    nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    nn = np.sqrt(nx * nx + ny * ny + nz * nz)
    if nn > 0.0:
        nx, ny, nz = nx / nn, ny / nn, nz / nn
    else:
        nx, ny, nz = 0.0, 0.0, 0.0
    a = qx[p, 0] * nx + qx[p, 1] * ny + qx[p, 2] * nz
    b = qv[p, 0] * nx + qv[p, 1] * ny + qv[p, 2] * nz
    qx[p, 0], qx[p, 1], qx[p, 2] = a * nx, a * ny, a * nz
    qv[p, 0], qv[p, 1], qv[p, 2] = b * nx, b * ny, b * nz


def _bend_forces(
    qx: FloatArray,
    qv: FloatArray,
    f: FloatArray,
    bend: FloatArray,
    cu: FloatArray,
    cv: FloatArray,
    active: npt.NDArray[np.bool_],
    nv: int,
    nu: int,
) -> None:
    """f −= Lᵀ(D·A·qx) + Lᵀ(c·A·qv): the bending force and its damping."""
    for j in range(nv):
        for i in range(nu):
            if not active[j, i]:
                continue
            p = j * nu + i
            wk, wc = bend[0, j, i], bend[1, j, i]
            if 0 < i < nu - 1:
                a0, a1, a2 = cu[i, 0], cu[i, 1], cu[i, 2]
                for c in range(3):
                    y = wk * qx[p, c]
                    z = wc * qv[p, c]
                    f[p - 1, c] -= a0 * y + a0 * z
                    f[p, c] -= a1 * y + a1 * z
                    f[p + 1, c] -= a2 * y + a2 * z
            if 0 < j < nv - 1:
                b0, b1, b2 = cv[j, 0], cv[j, 1], cv[j, 2]
                for c in range(3):
                    y = wk * qx[p, c]
                    z = wc * qv[p, c]
                    f[p - nu, c] -= b0 * y + b0 * z
                    f[p, c] -= b1 * y + b1 * z
                    f[p + nu, c] -= b2 * y + b2 * z


def _project(
    x: FloatArray,
    x_prev: FloatArray,
    w: FloatArray,
    a: int,
    b: int,
    rest: float,
    gamma: float,
    inv_den: float,
    cap: float,
    reaction: FloatArray,
    inv_h2: float,
) -> None:
    dx, dy, dz = x[a, 0] - x[b, 0], x[a, 1] - x[b, 1], x[a, 2] - x[b, 2]
    length = np.sqrt(dx * dx + dy * dy + dz * dz)
    inv = 1.0 / max(length, 1e-12)
    nx, ny, nz = dx * inv, dy * inv, dz * inv
    rx = (x[a, 0] - x_prev[a, 0]) - (x[b, 0] - x_prev[b, 0])
    ry = (x[a, 1] - x_prev[a, 1]) - (x[b, 1] - x_prev[b, 1])
    rz = (x[a, 2] - x_prev[a, 2]) - (x[b, 2] - x_prev[b, 2])
    dc = nx * rx + ny * ry + nz * rz
    dl = min((-(length - rest) - gamma * dc) * inv_den, cap)
    wa, wb = w[a] * dl, w[b] * dl
    if w[a] == 0.0:  # bonded: the constraint force Δλ·∇C/h² lands on its plate
        f = dl * inv_h2
        reaction[a, 0] += nx * f
        reaction[a, 1] += ny * f
        reaction[a, 2] += nz * f
    if w[b] == 0.0:
        f = dl * inv_h2
        reaction[b, 0] -= nx * f
        reaction[b, 1] -= ny * f
        reaction[b, 2] -= nz * f
    x[a, 0] += nx * wa
    x[a, 1] += ny * wa
    x[a, 2] += nz * wa
    x[b, 0] -= nx * wb
    x[b, 1] -= ny * wb
    x[b, 2] -= nz * wb


def locate_in_block(  # compiled by _compile; sheet_bodies calls it too
    x: FloatArray,
    nv: int,
    nu: int,
    j_lo: int,
    j_hi: int,
    i_lo: int,
    i_hi: int,
    px: float,
    py: float,
) -> tuple[int, float, float, float]:
    """The highest cell in rows [j_lo, j_hi) × columns [i_lo, i_hi) containing
    plan point (px, py): (cell or −1, s, t, z)."""
    best = -np.inf
    found, bs, bt = -1, 0.0, 0.0
    for j in range(j_lo, j_hi):
        for i in range(i_lo, i_hi):
            a = j * nu + i
            b, c, d = a + 1, a + nu, a + nu + 1
            ok, s, t = _inverse_bilinear(
                x[a, 0], x[a, 1], x[b, 0], x[b, 1], x[c, 0], x[c, 1], x[d, 0], x[d, 1], px, py
            )
            if not ok:
                continue
            z = (1 - t) * ((1 - s) * x[a, 2] + s * x[b, 2]) + t * ((1 - s) * x[c, 2] + s * x[d, 2])
            if z > best:
                best, found, bs, bt = z, j * (nu - 1) + i, s, t
    return found, bs, bt, best


def _locate_near_py(
    x: FloatArray,
    nv: int,
    nu: int,
    j0: int,
    i0: int,
    reach: int,
    pts: FloatArray,
    cell: npt.NDArray[np.intp],
    st: FloatArray,
) -> None:
    """For each plan point, the highest sheet cell within ``reach`` cells of
    (j0, i0) that contains it: ``cell`` (−1 if none) and ``st`` (n, 3): s, t, z."""
    for p in range(pts.shape[0]):
        found, s, t, z = locate_in_block(
            x,
            nv,
            nu,
            max(j0 - reach, 0),
            min(j0 + reach + 1, nv - 1),
            max(i0 - reach, 0),
            min(i0 + reach + 1, nu - 1),
            pts[p, 0],
            pts[p, 1],
        )
        cell[p] = found
        if found >= 0:
            st[p, 0], st[p, 1], st[p, 2] = s, t, z


def _compile() -> tuple[Callable[..., None] | None, Callable[..., None] | None]:
    if _numba is None:
        return None, None
    jit = _numba.njit(cache=True, fastmath=False, boundscheck=False)
    global _laplacian2, _bend_forces, _project, _inverse_bilinear, _integrate, _keep_normal_part
    global _floor_and_velocity, locate_in_block
    _integrate = jit(_integrate)
    _floor_and_velocity = jit(_floor_and_velocity)
    _keep_normal_part = jit(_keep_normal_part)
    _laplacian2 = jit(_laplacian2)
    _bend_forces = jit(_bend_forces)
    _project = jit(_project)
    _inverse_bilinear = jit(_inverse_bilinear)
    locate_in_block = jit(locate_in_block)
    return jit(_substeps_py), jit(_locate_near_py)


_KERNEL, _LOCATE = _compile()


def locate_near(
    x: FloatArray, nv: int, nu: int, j0: int, i0: int, reach: int, pts: FloatArray
) -> tuple[npt.NDArray[np.intp], FloatArray]:
    """Compiled :func:`_locate_near_py`: (cell (n,), s-t-z (n, 3)); RuntimeError
    without numba."""
    if _LOCATE is None:
        raise RuntimeError("the compiled sheet kernel needs numba: pip install 'tilenet[fast]'")
    cell = np.empty(len(pts), dtype=np.intp)
    st = np.zeros((len(pts), 3))
    _LOCATE(x, nv, nu, j0, i0, reach, np.ascontiguousarray(pts, dtype=np.float64), cell, st)
    return cell, st


def run_substeps(*args: Any) -> None:
    """Run the compiled kernel (arguments as :func:`_substeps_py`);
    ``RuntimeError`` if numba is not installed."""
    if _KERNEL is None:
        raise RuntimeError("the compiled sheet kernel needs numba: pip install 'tilenet[fast]'")
    _KERNEL(*args)
