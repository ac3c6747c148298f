"""Time stepping of the sheet: extended position-based dynamics (XPBD) in small substeps.

Theory of operation
-------------------
Each substep of length h (Macklin et al., "Small steps in physics
simulation", SCA 2019; constraint form from Macklin, Müller & Chentanez,
"XPBD: position-based simulation of compliant constrained dynamics", MIG 2016):

1. forces — gravity on every node (and on the objects' masses lumped onto
   the nodes under them), the bending force and its Kelvin–Voigt
   damping (:class:`~sim.physics.sheet_grid.SheetGrid`), and external loads;
   free nodes' velocities are advanced by h·f/m and their positions by h·v
   (symplectic Euler); bonded nodes are put where their plate is;
2. springs — every spring, colour by colour (a colour touches no node twice,
   so a colour is one vectorised Gauss–Seidel sweep), is projected once as an
   XPBD constraint C = |x_a − x_b| − rest with compliance α = 1/k and damping
   c (the spring's Kelvin–Voigt dashpot): with α̃ = α/h² and γ = c/(k·h),
   Δλ = (−C − γ·∇C·(x − x_prev)) / ((1 + γ)(w_a + w_b) + α̃), a compressive
   Δλ capped at the spring's buckling load × h² (:mod:`~sim.physics.sheet_grid`,
   *Compression*). With one iteration per substep XPBD converges to the
   compliant dynamics as h → 0, but at h = 0.5 ms a stiff lattice is far from
   converged: a taut strip is as stiff as m/h² lets it be (the validation
   measures it), not as stiff as E·t says; slack sheets, where gravity and
   geometry set the shape, are unaffected (the sag matches the catenary).
   The force each constraint puts on a bonded node, Δλ·∇C/h², is summed
   with the bending force, loads and weight there into
   :attr:`SheetState.reaction` — what the plates carry (by construction the
   sheet's whole weight at rest);
3. floor — free nodes below the floor are put back on it and keep their
   previous plan position (a sticking, perfectly inelastic contact);
4. velocities — v = (x − x_prev)/h.

Units: mm, kg, s. Deterministic: fixed order, no randomness.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sim.physics import sheet_kernels
from sim.physics.sheet_grid import SheetGrid, Springs

__all__ = ["SheetState", "advance", "energies", "substep"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class SheetState:
    """Positions ``x`` and velocities ``v`` (N, 3) of the grid's nodes, mm and mm/s,
    flat in row-major (j, i) order; ``extra_mass`` (N,) kg lumped on by objects
    for the current step and ``load`` (N, 3) kg·mm/s² their forces (both
    cleared every step); ``external`` (N, 3) kg·mm/s² steady forces that stay
    until changed (e.g. a test weight)."""

    def __init__(self, grid: SheetGrid, x: FloatArray, gravity: float, floor: float) -> None:
        self.grid = grid
        n = grid.nu * grid.nv
        self.x = x.reshape(n, 3).copy()
        self.v = np.zeros((n, 3))
        self.extra_mass = np.zeros(n)
        self.load = np.zeros((n, 3))
        self.external = np.zeros((n, 3))
        #: Mean force (N, 3) kg·mm/s² the sheet exerted on each bonded node over
        #: the last :func:`advance` (zero at free nodes): what the plates carry.
        self.reaction = np.zeros((n, 3))
        self.gravity = gravity
        self.floor = floor
        self._mass = grid.mass.ravel()
        self._free = grid.free
        self._free_idx = np.flatnonzero(grid.free)
        self._bonded_idx = np.flatnonzero(~grid.free)
        # The springs flat, colour after colour, for the compiled kernel.
        springs = [s for s in grid.springs if s.a.size]
        self._spr = np.concatenate(
            [np.stack([s.rest, s.stiffness, s.damping, s.buckling], -1) for s in springs]
        )
        self._spr_ab = np.concatenate([np.stack([s.a, s.b], -1) for s in springs]).astype(np.intp)
        self._colours = np.cumsum([0] + [s.a.size for s in springs]).astype(np.intp)
        self._bend = np.stack([grid.bend_weight, grid.bend_damping])
        free2 = grid.free.reshape(grid.nv, grid.nu)
        active = free2.copy()
        active[1:] |= free2[:-1]
        active[:-1] |= free2[1:]
        active[:, 1:] |= free2[:, :-1]
        active[:, :-1] |= free2[:, 1:]
        self._active = active

    def inverse_mass(self) -> FloatArray:
        """1/(m + lumped object mass) for free nodes, 0 for bonded ones."""
        out: FloatArray = np.where(self._free, 1.0 / (self._mass + self.extra_mass), 0.0)
        return out


def energies(state: SheetState) -> dict[str, float]:
    """The sheet's energies, J: kinetic, gravitational (from z = 0), stretch
    and bending strain (lumped object masses not included)."""
    m = state._mass
    stretch, bend = state.grid.elastic_energy(state.x)
    return {
        "kinetic": 0.5 * float(np.sum(m[:, None] * state.v * state.v)) * 1e-6,
        "gravity": float(np.sum(m * state.gravity * state.x[:, 2])) * 1e-6,
        "stretch": stretch,
        "bending": bend,
    }


def substep(
    state: SheetState, h: float, bonded_x: FloatArray, w: FloatArray, reaction: FloatArray
) -> None:
    """Advance ``state`` by ``h`` s with the bonded nodes going to ``bonded_x``
    ((N_bonded, 3) mm, in flat order of the bonded nodes) and inverse masses
    ``w``; add the forces on the bonded nodes to ``reaction`` (N, 3)."""
    grid = state.grid
    x, v = state.x, state.v
    shape = (grid.nv, grid.nu, 3)
    f = grid.bending_forces(x.reshape(shape), v.reshape(shape))
    f = f.reshape(-1, 3) + state.load + state.external
    f[:, 2] -= state.gravity * (state._mass + state.extra_mass)
    bonded = state._bonded_idx
    reaction[bonded] += f[bonded]
    free = state._free_idx
    v[free] += h * f[free] * w[free, None]
    x_prev = x.copy()
    x[free] += h * v[free]
    x[~state._free] = bonded_x
    for spr in grid.springs:
        if spr.a.size == 0:
            continue
        _project(x, x_prev, w, spr, h, reaction)
    below = x[:, 2] < state.floor
    if below.any():
        below &= state._free
        x[below, 2] = state.floor
        x[below, :2] = x_prev[below, :2]
    v[:] = (x - x_prev) / h


def _project(
    x: FloatArray,
    x_prev: FloatArray,
    w: FloatArray,
    spr: Springs,
    h: float,
    reaction: FloatArray,
) -> None:
    """One XPBD projection of a colour of distance springs (see the module
    docstring); the constraint forces Δλ·∇C/h² on bonded ends go to ``reaction``."""
    a, b, rest, k, c = spr.a, spr.b, spr.rest, spr.stiffness, spr.damping
    xa, xb = x[a], x[b]
    d = xa - xb
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    n = d / np.maximum(length, 1e-12)[:, None]
    wa, wb = w[a], w[b]
    alpha = 1.0 / (k * h * h)
    gamma = c / (k * h)
    rel = (xa - x_prev[a]) - (xb - x_prev[b])
    dc = np.einsum("ij,ij->i", n, rel)
    dl = (-(length - rest) - gamma * dc) / ((1.0 + gamma) * (wa + wb) + alpha)
    dl = np.minimum(dl, spr.buckling * h * h)  # a compressive force no more than buckling
    step = n * dl[:, None]
    x[a] = xa + step * wa[:, None]
    x[b] = xb - step * wb[:, None]
    force = step / (h * h)
    on_a, on_b = wa == 0.0, wb == 0.0
    np.add.at(reaction, a[on_a], force[on_a])
    np.add.at(reaction, b[on_b], -force[on_b])


def advance(
    state: SheetState,
    h: float,
    bonded_from: FloatArray,
    bonded_to: FloatArray,
    fractions: FloatArray,
    *,
    compiled: bool,
) -> None:
    """``len(fractions)`` substeps of ``h`` s; in substep k the bonded nodes are at
    ``bonded_from + fractions[k]·(bonded_to − bonded_from)``. ``compiled``: use
    the numba kernel (:mod:`sim.physics.sheet_kernels`), else numpy."""
    w = state.inverse_mass()
    if not compiled:
        state.reaction[:] = 0.0
        for frac in fractions:
            substep(state, h, bonded_from + frac * (bonded_to - bonded_from), w, state.reaction)
        state.reaction /= max(len(fractions), 1)
        return
    g = state.grid
    sheet_kernels.run_substeps(
        state.x,
        state.v,
        state._mass + state.extra_mass,
        w,
        state._free,
        state.load + state.external,
        state._bonded_idx,
        bonded_from,
        bonded_to,
        np.asarray(fractions, dtype=np.float64),
        state._spr,
        state._spr_ab,
        state._colours,
        g.cu,
        g.cv,
        state._bend,
        state._active,
        g.nv,
        g.nu,
        h,
        state.gravity,
        state.floor,
        state.reaction,
    )
