"""Compiled object path of the sheet (numba): the arithmetic of the point masses on the sheet.

Optional, like :mod:`sim.physics.sheet_kernels` (the ``[fast]`` extra):
:data:`AVAILABLE` says whether it compiled. One call per step does, for
every object, what :class:`~sim.physics.deformable.DeformableSurface` does
in Python around the sheet's substeps — before them (:func:`step_bodies`):
the friction of the region under it, one step of the rolling / sliding /
flying / falling point mass of :mod:`sim.physics.point_mass` over the sheet
as it is (support height and normal from five footprint samples), and the
lumping of an object in contact onto the nodes under its footprint; after
them (:func:`carry_bodies`): carrying it by the displacement of the material
point under it. ``tests/test_physics_sheet_model.py`` holds the two paths
together.

State travels in flat arrays, one row per object (:mod:`sim.physics.sheet_rows`:
``F_*`` floats, ``I_*`` integers, ``S_*`` the object's constants, and the
packing of :class:`~sim.physics.point_mass.Body` objects into them and back).
Units: mm, mm/s, mm/s², kg, s; array frame.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from sim.physics import sheet_kernels
from sim.physics.point_mass import footprint_slope, normal_from_slope
from sim.physics.sheet_locate import REACH
from sim.physics.sheet_rows import (
    F_AS,
    F_GX,
    F_GY,
    F_PATCH,
    F_POS,
    F_VEL,
    F_VS,
    I_CONTACT,
    I_HINT,
    I_ON_ARRAY,
    I_RUBBER,
    I_STICKING,
    S_CH,
    S_MASS,
    S_MU_K,
    S_MU_K_R,
    S_MU_S,
    S_MU_S_R,
    S_RHO,
    S_ROLLS,
    S_RR,
)

__all__ = ["AVAILABLE", "carry_bodies", "step_bodies"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

try:
    _numba: Any = importlib.import_module("numba")
except ImportError:  # the [fast] extra is optional
    _numba = None

#: Whether the compiled object path can run here.
AVAILABLE: bool = _numba is not None and sheet_kernels.AVAILABLE


#: The support's slope and normal: plain float functions, compiled by :func:`_compile`.
_slope, _normal = footprint_slope, normal_from_slope


def _point(x: FloatArray, nu: int, cell: int, s: float, t: float) -> tuple[float, float, float]:
    """The sheet point at (cell, s, t): the bilinear mix of its four nodes."""
    j = cell // (nu - 1)
    i = cell - j * (nu - 1)
    a = j * nu + i
    b, c, d = a + 1, a + nu, a + nu + 1
    px = (1 - t) * ((1 - s) * x[a, 0] + s * x[b, 0]) + t * ((1 - s) * x[c, 0] + s * x[d, 0])
    py = (1 - t) * ((1 - s) * x[a, 1] + s * x[b, 1]) + t * ((1 - s) * x[c, 1] + s * x[d, 1])
    pz = (1 - t) * ((1 - s) * x[a, 2] + s * x[b, 2]) + t * ((1 - s) * x[c, 2] + s * x[d, 2])
    return px, py, pz


def _locate(
    x: FloatArray, nv: int, nu: int, hint: int, px: float, py: float
) -> tuple[int, float, float, float]:
    """Near the hint cell first, then anywhere (the Python path's order)."""
    if hint >= 0:
        j0 = hint // (nu - 1)
        i0 = hint - j0 * (nu - 1)
        found, s, t, z = sheet_kernels.locate_in_block(
            x,
            nv,
            nu,
            max(j0 - REACH, 0),
            min(j0 + REACH + 1, nv - 1),
            max(i0 - REACH, 0),
            min(i0 + REACH + 1, nu - 1),
            px,
            py,
        )
        if found >= 0:
            return found, s, t, z
    return sheet_kernels.locate_in_block(x, nv, nu, 0, nv - 1, 0, nu - 1, px, py)


def _support(
    x: FloatArray,
    nv: int,
    nu: int,
    fs: FloatArray,
    ints: IntArray,
    rho: float,
    px: float,
    py: float,
    cells: IntArray,
    st: FloatArray,
) -> tuple[bool, float, float, float]:
    """:meth:`DeformableSurface._support`: (on the sheet, z, gx, gy) under
    (px, py); the five samples' cells and (s, t) go to ``cells``/``st``, the
    centre's cell to the hint, the slopes to the state."""
    hint = ints[I_HINT]
    offsets = ((0.0, 0.0), (rho, 0.0), (-rho, 0.0), (0.0, rho), (0.0, -rho))
    h = [0.0, 0.0, 0.0, 0.0, 0.0]
    for k in range(5):
        c, s, t, z = _locate(x, nv, nu, hint, px + offsets[k][0], py + offsets[k][1])
        cells[k] = c
        st[k, 0], st[k, 1] = s, t
        h[k] = z if c >= 0 else np.nan
    if cells[0] < 0:
        return False, 0.0, 0.0, 0.0
    gx = _slope(h[0], h[1], h[2], rho)
    gy = _slope(h[0], h[3], h[4], rho)
    total, count = 0.0, 0
    for k in range(1, 5):
        if not math.isnan(h[k]):
            total += h[k]
            count += 1
    z = total / count if count else h[0]
    ints[I_HINT] = cells[0]
    fs[F_GX], fs[F_GY], fs[F_PATCH] = gx, gy, 1.0
    return True, z, gx, gy


def _decelerate(
    vx: float, vy: float, vz: float, ox: float, oy: float, oz: float, speed_old: float, dv: float
) -> tuple[float, float, float]:
    k = dv / speed_old
    rx, ry, rz = vx - ox * k, vy - oy * k, vz - oz * k
    if rx * ox + ry * oy + rz * oz <= 0.0:
        return 0.0, 0.0, 0.0
    return rx, ry, rz


def _redirect(
    vx: float, vy: float, vz: float, nx: float, ny: float, nz: float
) -> tuple[float, float, float]:
    vn = vx * nx + vy * ny + vz * nz
    tx, ty, tz = vx - nx * vn, vy - ny * vn, vz - nz * vn
    tt = tx * tx + ty * ty + tz * tz
    if tt == 0.0:
        return tx, ty, tz
    k = math.sqrt((tt + vn * vn) / tt)
    return tx * k, ty * k, tz * k


def _tangential(
    sp: FloatArray,
    mu_s: float,
    mu_k: float,
    v: tuple[float, float, float],
    f: tuple[float, float, float],
    g_n: float,
    dt: float,
) -> tuple[float, float, float, bool]:
    """:func:`sim.physics.point_mass._tangential`: new relative velocity, sticking."""
    f_mag = math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
    speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    ms, mk = mu_s * g_n, mu_k * g_n
    rolls = sp[S_ROLLS] > 0.5
    rr = sp[S_RR]
    if rolls and speed == 0.0 and f_mag <= rr * g_n:
        return 0.0, 0.0, 0.0, True
    if rolls and 2.0 / 7.0 * f_mag <= ms:
        k = 5.0 / 7.0 * dt
        nx, ny, nz = v[0] + f[0] * k, v[1] + f[1] * k, v[2] + f[2] * k
        if rr > 0 and speed > 0:
            nx, ny, nz = _decelerate(nx, ny, nz, v[0], v[1], v[2], speed, 5.0 / 7.0 * rr * g_n * dt)
        return nx, ny, nz, False
    if speed == 0.0:
        if f_mag <= ms:
            return 0.0, 0.0, 0.0, True
        k = (1.0 - mk / f_mag) * dt
        return f[0] * k, f[1] * k, f[2] * k, False
    nx, ny, nz = v[0] + f[0] * dt, v[1] + f[1] * dt, v[2] + f[2] * dt
    rx, ry, rz = _decelerate(nx, ny, nz, v[0], v[1], v[2], speed, mk * dt)
    return rx, ry, rz, False


def _leave(fs: FloatArray, ints: IntArray) -> None:
    """:func:`sim.physics.point_mass.leave_array`."""
    if ints[I_CONTACT]:
        for k in range(3):
            fs[F_VEL + k] += fs[F_VS + k]
    ints[I_CONTACT], ints[I_ON_ARRAY], ints[I_STICKING] = 0, 0, 0


def _step_contact(
    x: FloatArray,
    nv: int,
    nu: int,
    fs: FloatArray,
    ints: IntArray,
    sp: FloatArray,
    mu_s: float,
    mu_k: float,
    dt: float,
    g: float,
    cells: IntArray,
    st: FloatArray,
) -> None:
    """:func:`sim.physics.point_mass.step_contact`."""
    rho = sp[S_RHO]
    px, py = fs[F_POS], fs[F_POS + 1]
    ok, _, gx, gy = _support(x, nv, nu, fs, ints, rho, px, py, cells, st)
    if not ok:
        _leave(fs, ints)
        return
    n = _normal(gx, gy)
    pull = (-fs[F_AS], -fs[F_AS + 1], -g - fs[F_AS + 2])
    pull_n = pull[0] * n[0] + pull[1] * n[1] + pull[2] * n[2]
    g_n = -pull_n
    if g_n < 0.0:  # launched: the surface falls away faster than gravity
        for k in range(3):
            fs[F_VEL + k] += fs[F_VS + k]
        ints[I_CONTACT], ints[I_STICKING] = 0, 0
        return
    f = (pull[0] - n[0] * pull_n, pull[1] - n[1] * pull_n, pull[2] - n[2] * pull_n)
    v = _redirect(fs[F_VEL], fs[F_VEL + 1], fs[F_VEL + 2], n[0], n[1], n[2])
    vx, vy, vz, sticking = _tangential(sp, mu_s, mu_k, v, f, g_n, dt)
    ints[I_STICKING] = 1 if sticking else 0
    nx, ny = px + vx * dt, py + vy * dt
    ok, z, gx, gy = _support(x, nv, nu, fs, ints, rho, nx, ny, cells, st)
    if not ok:
        fs[F_POS], fs[F_POS + 1] = nx, ny
        fs[F_VEL], fs[F_VEL + 1], fs[F_VEL + 2] = vx, vy, vz
        _leave(fs, ints)
        return
    n2 = _normal(gx, gy)
    fs[F_POS], fs[F_POS + 1], fs[F_POS + 2] = nx, ny, z + sp[S_CH]
    r = _redirect(vx, vy, vz, n2[0], n2[1], n2[2])
    fs[F_VEL], fs[F_VEL + 1], fs[F_VEL + 2] = r[0], r[1], r[2]


def _step_airborne(
    x: FloatArray,
    nv: int,
    nu: int,
    fs: FloatArray,
    ints: IntArray,
    sp: FloatArray,
    dt: float,
    g: float,
    cells: IntArray,
    st: FloatArray,
) -> None:
    """:func:`sim.physics.point_mass.step_airborne`."""
    fs[F_VEL + 2] -= g * dt
    for k in range(3):
        fs[F_POS + k] += fs[F_VEL + k] * dt
    ok, z, gx, gy = _support(x, nv, nu, fs, ints, sp[S_RHO], fs[F_POS], fs[F_POS + 1], cells, st)
    if not ok:
        _leave(fs, ints)
        return
    rest = z + sp[S_CH]
    if fs[F_POS + 2] <= rest:
        n = _normal(gx, gy)
        fs[F_POS + 2] = rest
        rx = fs[F_VEL] - fs[F_VS]
        ry = fs[F_VEL + 1] - fs[F_VS + 1]
        rz = fs[F_VEL + 2] - fs[F_VS + 2]
        vn = rx * n[0] + ry * n[1] + rz * n[2]
        fs[F_VEL], fs[F_VEL + 1], fs[F_VEL + 2] = rx - n[0] * vn, ry - n[1] * vn, rz - n[2] * vn
        ints[I_CONTACT] = 1


def _step_fallen(fs: FloatArray, sp: FloatArray, dt: float, g: float) -> None:
    """:func:`sim.physics.point_mass.step_fallen`."""
    floor = sp[S_CH]
    if fs[F_POS + 2] <= floor:
        fs[F_VEL], fs[F_VEL + 1], fs[F_VEL + 2] = 0.0, 0.0, 0.0
        return
    vx, vy, vz = fs[F_VEL], fs[F_VEL + 1], fs[F_VEL + 2] - g * dt
    px, py, pz = fs[F_POS] + vx * dt, fs[F_POS + 1] + vy * dt, fs[F_POS + 2] + vz * dt
    if pz <= floor:
        pz, vx, vy, vz = floor, 0.0, 0.0, 0.0
    fs[F_POS], fs[F_POS + 1], fs[F_POS + 2] = px, py, pz
    fs[F_VEL], fs[F_VEL + 1], fs[F_VEL + 2] = vx, vy, vz


def _footprint(
    nu: int, cells: IntArray, st: FloatArray, nodes: IntArray, weights: FloatArray
) -> int:
    """The nodes under the footprint (the ring samples, or the centre if the
    ring is off the sheet) and their bilinear weights, normalised, in the
    Python path's order (each corner over the samples); returns how many."""
    lo, hi = 1, 5
    if cells[1] < 0 and cells[2] < 0 and cells[3] < 0 and cells[4] < 0:
        lo, hi = 0, 1
    n = 0
    for corner in range(4):
        for k in range(lo, hi):
            c = cells[k]
            if c < 0:
                continue
            s, t = st[k, 0], st[k, 1]
            j = c // (nu - 1)
            base = j * nu + (c - j * (nu - 1))
            du, dv = corner % 2, corner // 2
            nodes[n] = base + du + dv * nu
            weights[n] = (s if du else 1 - s) * (t if dv else 1 - t)
            n += 1
    total = 0.0
    for k in range(n):
        total += weights[k]
    for k in range(n):
        weights[k] /= total
    return n


def _land(
    node_mass: FloatArray,
    free: npt.NDArray[np.bool_],
    v: FloatArray,
    fs: FloatArray,
    m: float,
    lv: tuple[float, float, float],
    nodes: IntArray,
    weights: FloatArray,
    n: int,
) -> None:
    """A landing hands its normal momentum (relative velocity ``lv``) to the nodes."""
    nrm = _normal(fs[F_GX], fs[F_GY]) if fs[F_PATCH] > 0.5 else (0.0, 0.0, 1.0)
    vn = lv[0] * nrm[0] + lv[1] * nrm[1] + lv[2] * nrm[2]
    before = np.empty((n, 3))
    for k in range(n):
        for c in range(3):
            before[k, c] = v[nodes[k], c]
    for k in range(n):  # as numpy's v[idx] += ...: a repeated node takes its last share
        p = nodes[k]
        if not free[p]:
            continue
        share = m * weights[k] / (node_mass[p] + m * weights[k])
        for c in range(3):
            v[p, c] = before[k, c] + share * vn * nrm[c]


def _lump(
    nu: int,
    node_mass: FloatArray,
    free: npt.NDArray[np.bool_],
    extra_mass: FloatArray,
    load: FloatArray,
    v: FloatArray,
    fs: FloatArray,
    m: float,
    a_rel: tuple[float, float, float],
    rolling: bool,
    g: float,
    landing: bool,
    lv: tuple[float, float, float],
    cells: IntArray,
    st: FloatArray,
) -> None:
    """:meth:`DeformableSurface._lump`: the object's mass (and the reaction of
    its relative motion, or its landing momentum) onto the nodes under its
    footprint; a rolling ball lumps 2/7 of its mass and applies the rest of
    its force explicitly."""
    nodes = np.empty(16, dtype=np.int64)
    weights = np.empty(16)
    n = _footprint(nu, cells, st, nodes, weights)
    if rolling:
        k5 = 5.0 / 7.0
        force = (
            k5 * -fs[F_AS] - a_rel[0],
            k5 * -fs[F_AS + 1] - a_rel[1],
            k5 * (-g - fs[F_AS + 2]) - a_rel[2],
        )
        lumped = 2.0 / 7.0 * m
    else:
        force = (-a_rel[0], -a_rel[1], -a_rel[2])
        lumped = m
    for k in range(n):
        p = nodes[k]
        extra_mass[p] += lumped * weights[k]
        for c in range(3):
            if rolling:
                load[p, c] += m * weights[k] * force[c]
            else:
                load[p, c] -= m * weights[k] * a_rel[c]
    if landing:
        _land(node_mass, free, v, fs, m, lv, nodes, weights, n)


def _step_bodies_py(
    x: FloatArray,
    v: FloatArray,
    nv: int,
    nu: int,
    cell_pvc: npt.NDArray[np.bool_],
    node_mass: FloatArray,
    free: npt.NDArray[np.bool_],
    extra_mass: FloatArray,
    load: FloatArray,
    fstate: FloatArray,
    istate: IntArray,
    spec: FloatArray,
    dt: float,
    g: float,
    anchors: FloatArray,
) -> None:
    """Every object, in row order, before the sheet's substeps (module
    docstring). ``anchors`` (n, 6) receives, per object left in contact, the
    material point under it: cell (−1: none), s, t and its position."""
    cells = np.empty(5, dtype=np.int64)
    st = np.zeros((5, 2))
    for b in range(fstate.shape[0]):
        fs, ints, sp = fstate[b], istate[b], spec[b]
        anchors[b, 0] = -1.0
        if not ints[I_ON_ARRAY]:
            _step_fallen(fs, sp, dt, g)
            continue
        hint = ints[I_HINT]
        if hint >= 0:
            ints[I_RUBBER] = 0 if cell_pvc[hint] else 1
        rubber = ints[I_RUBBER] == 1
        mu_s = sp[S_MU_S_R] if rubber else sp[S_MU_S]
        mu_k = sp[S_MU_K_R] if rubber else sp[S_MU_K]
        was_contact = ints[I_CONTACT] == 1
        vb = (fs[F_VEL], fs[F_VEL + 1], fs[F_VEL + 2])
        if was_contact:
            va = (vb[0] + fs[F_VS], vb[1] + fs[F_VS + 1], vb[2] + fs[F_VS + 2])
            _step_contact(x, nv, nu, fs, ints, sp, mu_s, mu_k, dt, g, cells, st)
        else:
            va = vb
            _step_airborne(x, nv, nu, fs, ints, sp, dt, g, cells, st)
        if not (ints[I_ON_ARRAY] and ints[I_CONTACT]) or cells[0] < 0:
            continue
        c0, s0, t0 = cells[0], st[0, 0], st[0, 1]
        px, py, pz = _point(x, nu, c0, s0, t0)
        anchors[b, 0], anchors[b, 1], anchors[b, 2] = c0, s0, t0
        anchors[b, 3], anchors[b, 4], anchors[b, 5] = px, py, pz
        m = sp[S_MASS]
        if was_contact:
            inv_dt = 1.0 / dt
            a_rel = (
                (fs[F_VEL] - vb[0]) * inv_dt,
                (fs[F_VEL + 1] - vb[1]) * inv_dt,
                (fs[F_VEL + 2] - vb[2]) * inv_dt,
            )
            rolling = sp[S_ROLLS] > 0.5 and ints[I_STICKING] == 0
            _lump(
                nu,
                node_mass,
                free,
                extra_mass,
                load,
                v,
                fs,
                m,
                a_rel,
                rolling,
                g,
                False,
                a_rel,
                cells,
                st,
            )
        else:
            lv = (va[0] - fs[F_VS], va[1] - fs[F_VS + 1], va[2] - fs[F_VS + 2])
            zero = (0.0, 0.0, 0.0)
            _lump(
                nu, node_mass, free, extra_mass, load, v, fs, m, zero, False, g, True, lv, cells, st
            )


def _carry_bodies_py(
    x: FloatArray,
    nu: int,
    fstate: FloatArray,
    istate: IntArray,
    anchors: FloatArray,
    dt: float,
    tau: float,
) -> None:
    """:meth:`DeformableSurface._carry_bodies`: every object left in contact
    moves with the material point under it; its surface velocity and
    (low-passed) acceleration follow that point."""
    k_lp = 1.0 - math.exp(-dt / tau) if tau > 0 else 1.0
    inv_dt = 1.0 / dt
    for b in range(fstate.shape[0]):
        fs, ints = fstate[b], istate[b]
        if anchors[b, 0] < 0 or not (ints[I_ON_ARRAY] and ints[I_CONTACT]):
            continue
        ax, ay, az = _point(x, nu, int(anchors[b, 0]), anchors[b, 1], anchors[b, 2])
        move = (ax - anchors[b, 3], ay - anchors[b, 4], az - anchors[b, 5])
        for k in range(3):
            v_s = move[k] * inv_dt
            a_raw = (v_s - fs[F_VS + k]) * inv_dt
            fs[F_AS + k] += (a_raw - fs[F_AS + k]) * k_lp
            fs[F_VS + k] = v_s
            fs[F_POS + k] += move[k]
        fs[F_PATCH] = 0.0


def _compile() -> tuple[Callable[..., None] | None, Callable[..., None] | None]:
    if not AVAILABLE:
        return None, None
    jit = _numba.njit(cache=True, fastmath=False, boundscheck=False)
    global _point, _locate, _slope, _normal, _support, _decelerate
    global _redirect, _tangential, _leave, _step_contact, _step_airborne, _step_fallen, _lump
    global _footprint, _land
    _point, _locate = jit(_point), jit(_locate)
    _slope, _normal, _support = jit(_slope), jit(_normal), jit(_support)
    _decelerate, _redirect, _tangential = jit(_decelerate), jit(_redirect), jit(_tangential)
    _leave, _step_contact, _step_airborne = jit(_leave), jit(_step_contact), jit(_step_airborne)
    _step_fallen, _lump = jit(_step_fallen), jit(_lump)
    _footprint, _land = jit(_footprint), jit(_land)
    return jit(_step_bodies_py), jit(_carry_bodies_py)


_STEP, _CARRY = _compile()


def step_bodies(*args: Any) -> None:
    """Compiled :func:`_step_bodies_py`; RuntimeError without numba."""
    if _STEP is None:
        raise RuntimeError("the compiled object path needs numba: pip install 'tilenet[fast]'")
    _STEP(*args)


def carry_bodies(*args: Any) -> None:
    """Compiled :func:`_carry_bodies_py`; RuntimeError without numba."""
    if _CARRY is None:
        raise RuntimeError("the compiled object path needs numba: pip install 'tilenet[fast]'")
    _CARRY(*args)
