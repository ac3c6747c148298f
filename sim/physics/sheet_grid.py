"""The deformable sheet's grid in material coordinates: nodes, regions, springs, bending stencil.

Theory of operation
-------------------
The sheet is one rectangle of material covering the whole array: along each
axis, plate widths E_W and material lengths L alternate (plus ``margin`` of
free overhang at the outer ends). It is cut into a grid of ``nv`` × ``nu``
nodes (row j along material v = north, column i along u = east), whole cells
per plate and per gap. Nodes on a plate are bonded to it (kinematic: they go
where the plate puts them); the others are free.

* **Regions** — each cell is PLATE, STRIP or CENTRE by where it lies, and PVC
  or bare by :attr:`SheetMaterial.pvc_on`.
* **Mass** — each cell's area × areal density, a quarter to each corner node.
* **Stretch** — a square lattice of springs: structural (along u and v) and
  both diagonals of every cell. For uniform strain such a lattice stores the
  energy of a 2D solid with C₁₁ = k_s + k_d, C₁₂ = C₆₆ = k_d (per cell, k the
  spring constants); it is isotropic when k_d = k_s/2, with Poisson's ratio
  1/3 and Young's modulus (4/3)·k_s. So k_s = ¾·E·t and k_d = ⅜·E·t
  (independent of the cell size); a structural spring shared by two cells
  takes half from each. ν = 1/3 instead of the assumed 0.45 makes the sheet
  ~18 % softer in equal biaxial stretch (E/(1 − ν)); uniaxial E·t is exact.
* **Bending** — the quadratic bending energy of an inextensible surface,
  E_b = ½·∫ D·|Δx|² dA (Bergou et al., "A quadratic bending model for
  inextensible surfaces", SGP 2006): for an isometric deformation Δx is the
  mean-curvature normal, so this is the plate energy ½·D·(κ₁ + κ₂)² with the
  Gaussian term dropping out (K = 0). On the grid, Δ is the 5-point
  Laplacian (non-uniform spacing allowed); on a free edge only the second
  difference along the edge is used (free-edge natural condition). Only the
  part of L·x along the node normal n is curvature; its in-plane part is
  non-uniform in-plane strain, which the springs already carry (and which
  a slack sheet, crammed into less plan area than it has, is full of: kept,
  it held the centre square up in crumples 10–20 mm high). So the force is
  −D·A·Lᵀ(n n·L·x), n from the current shape (held over the substep).
* **Compression** — a thin sheet cannot carry more compression than it
  buckles at: below the lattice's resolution it wrinkles (tension-field
  theory, Wagner 1929; Steigmann, *Proc. R. Soc. A* 429, 1990; in cloth
  simulation Choi & Ko, SIGGRAPH 2002, buckle compressed springs the same
  way). A spring of rest length l stands for a strip of sheet l long, which
  buckles (Euler, pinned: the lower bound; clamped ends give 4×) at the
  critical strain π²·D/(l²·E·t); past it the spring's compressive force
  stays at its buckling load k·ε_cr·l = 0.375·π²·D/l per cell share
  (laminate: ε_cr ≈ 0.05 % at 15 mm, 1.1 kN/m per spring; bare rubber 1 %).
  Tension is linear.
* **Bare rubber** — the centre squares' bare rubber is slack (150 mm of it
  between plate corners 111 mm apart, 212 mm along a diagonal of 157 mm) and
  its bending length (D/ρg)^⅓ = 37 mm is a quarter of the square, so it
  hangs as a bag whose excess folds at a scale the 15 mm lattice cannot
  resolve. It is modelled as a tension-field membrane: no bending, no
  compression (``SheetNumerics.rubber_bending`` = True gives it its own D
  and buckling load instead, for comparison: the square then stands in
  crumples). Nodes next to a film-covered cell bend with the laminate's D.

Units: mm, kg, s (so N/m springs read as kg/s², D in kg·mm²/s²).
Units: mm, kg, s (so N/m springs read as kg/s², D in kg·mm²/s²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.physics.layout import PieceKind
from sim.physics.sheet_params import SheetMaterial, SheetNumerics
from tilenet.geometry import ArrayGeometry

__all__ = ["SheetGrid", "Springs", "axis_nodes"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
_MM2_PER_M2 = 1e6


def axis_nodes(
    n_tiles: int, width: float, gap: float, margin: float, cell: float
) -> tuple[FloatArray, IntArray]:
    """Material coordinates (mm, from 0) of the nodes along one axis and, per
    node, the tile index whose plate it is bonded to (−1: free)."""
    n_p = max(1, round(width / cell))
    n_g = max(2, round(gap / cell))
    n_m = round(margin / cell) if margin > 0 else 0
    coords: list[float] = []
    owner: list[int] = []
    u = 0.0
    if n_m:
        coords += list(np.linspace(0.0, margin, n_m, endpoint=False))
        owner += [-1] * n_m
        u = margin
    for k in range(n_tiles):
        coords += list(u + np.linspace(0.0, width, n_p + 1))
        owner += [k] * (n_p + 1)
        u += width
        if k < n_tiles - 1:
            coords += list(u + np.linspace(0.0, gap, n_g + 1)[1:-1])
            owner += [-1] * (n_g - 1)
            u += gap
    if n_m:
        coords += list(u + np.linspace(0.0, margin, n_m + 1)[1:])
        owner += [-1] * n_m
    return np.array(coords), np.array(owner, dtype=np.intp)


@dataclass(frozen=True)
class Springs:
    """One colour of springs (no node twice): node indices ``a``, ``b`` (flat),
    rest length mm, stiffness kg/s² (N/m), damping coefficient kg/s, and the
    compressive force at which the material it stands for buckles, kg·mm/s²
    (mN; ``inf``: never)."""

    a: IntArray
    b: IntArray
    rest: FloatArray
    stiffness: FloatArray
    damping: FloatArray
    buckling: FloatArray


class SheetGrid:
    """Grid, regions, masses, springs and bending stencil of one array's sheet."""

    def __init__(self, array: ArrayGeometry, material: SheetMaterial, numerics: SheetNumerics):
        width = array.tile.effector_width
        gap = array.material_length
        self.u, own_u = axis_nodes(array.cols, width, gap, numerics.margin, numerics.cell)
        v_up, own_v = axis_nodes(array.rows, width, gap, numerics.margin, numerics.cell)
        self.v = v_up
        # Rows run north to south; v runs south to north.
        own_row = np.where(own_v >= 0, array.rows - 1 - own_v, -1)
        self.nu, self.nv = len(self.u), len(self.v)
        self.shape = (self.nv, self.nu)
        tile = np.where(
            (own_row[:, None] >= 0) & (own_u[None, :] >= 0),
            own_row[:, None] * array.cols + own_u[None, :],
            -1,
        )
        self.tile = tile  # (nv, nu) tile a node is bonded to, −1 free
        self.free = (tile < 0).ravel()
        # Position on the plate, from its top-face centre (mm, plate frame).
        lu = self.u - _plate_centre(self.u, own_u)
        lv = self.v - _plate_centre(self.v, own_v)
        self.local = np.stack(np.broadcast_arrays(lu[None, :], lv[:, None]), -1)  # (nv, nu, 2)
        self.cell_kind, self.cell_pvc = _cell_regions(own_u, own_v, material)
        self.node_pvc = _node_any(self.cell_pvc, self.shape)
        self.mass = _node_mass(self.u, self.v, self.cell_pvc, material)
        self.springs = _springs(self.u, self.v, self.cell_pvc, self.free, material, numerics)
        self._bending_setup(material, numerics)

    # -- bending ---------------------------------------------------------------

    def _bending_setup(self, material: SheetMaterial, numerics: SheetNumerics) -> None:
        du, dv = np.diff(self.u), np.diff(self.v)
        rubber_d = material.bending_stiffness(False) if numerics.rubber_bending else 0.0
        d_node = np.where(self.node_pvc, material.bending_stiffness(True), rubber_d)
        d_node = d_node * _MM2_PER_M2 * numerics.bending_scale  # kg·mm²/s²
        eta = np.where(self.node_pvc, material.loss(True), material.loss(False))
        area = np.outer(_node_span(dv), _node_span(du))
        #: Second-difference weights of x[i−1], x[i], x[i+1] along u (nu, 3) and v (nv, 3).
        self.cu = _second_difference(du)
        self.cv = _second_difference(dv)
        #: D·A (nv, nu) at each node, and the Kelvin–Voigt c·A = η·D·A/ω.
        self.bend_weight = d_node * area
        omega = 2 * np.pi * material.loss_frequency
        self.bend_damping = self.bend_weight * eta / omega  # Kelvin–Voigt: c = η·D·A/ω

    def stable_substep(self) -> float:
        """Longest substep (s) the explicit bending force and its damping allow
        on the bonded-to-free part of the sheet: h ≤ 1.5/ω_max with ω_max² the
        Gershgorin bound of M⁻¹·K_b, and h ≤ 0.9/λ_max of M⁻¹·C_b (forward
        Euler on the damping), both over free nodes."""
        ones = np.ones((self.nv, self.nu, 3))
        free = self.free.reshape(self.nv, self.nu)

        def row_sums(weight: FloatArray) -> FloatArray:
            q = self._laplacian(ones, absolute=True) * weight[..., None]
            out: FloatArray = self._laplacian_transpose(q, absolute=True)[..., 0]
            return out

        m = self.mass
        k_rate = float(np.max(row_sums(self.bend_weight)[free] / m[free]))
        c_rate = float(np.max(row_sums(self.bend_damping)[free] / m[free]))
        limits = [1.5 / np.sqrt(k_rate) if k_rate > 0 else np.inf]
        limits.append(0.9 / c_rate if c_rate > 0 else np.inf)
        return float(min(limits))

    def elastic_energy(self, x: FloatArray) -> tuple[float, float]:
        """(stretch, bending) strain energy, J, of node positions (N, 3) mm."""
        stretch = 0.0
        for spr in self.springs:
            d = x[spr.a] - x[spr.b]
            c = np.sqrt(np.einsum("ij,ij->i", d, d)) - spr.rest
            stretch += 0.5 * float(np.sum(spr.stiffness * c * c))
        grid = x.reshape(self.nv, self.nu, 3)
        q = _normal_part(self._laplacian(grid), node_normals(grid))
        bend = 0.5 * float(np.sum(self.bend_weight[..., None] * q * q))
        return stretch * 1e-6, bend * 1e-6  # kg·mm²/s² → J

    def bending_forces(self, x: FloatArray, v: FloatArray) -> FloatArray:
        """The bending force −D·A·Lᵀ(n n·L·x) and its Kelvin–Voigt damping
        −c·A·Lᵀ(n n·L·v) for node positions ``x`` (nv, nu, 3) mm and velocities
        ``v`` mm/s, with the node normals n of ``x`` held: kg·mm/s²."""
        n = node_normals(x)
        q = _normal_part(self._laplacian(x), n) * self.bend_weight[..., None]
        q += _normal_part(self._laplacian(v), n) * self.bend_damping[..., None]
        out: FloatArray = -self._laplacian_transpose(q)
        return out

    def _laplacian(self, x: FloatArray, absolute: bool = False) -> FloatArray:
        cu, cv = (np.abs(self.cu), np.abs(self.cv)) if absolute else (self.cu, self.cv)
        q = np.zeros_like(x)
        q[:, 1:-1] += (
            cu[None, 1:-1, 0, None] * x[:, :-2]
            + cu[None, 1:-1, 1, None] * x[:, 1:-1]
            + cu[None, 1:-1, 2, None] * x[:, 2:]
        )
        q[1:-1] += (
            cv[1:-1, None, 0, None] * x[:-2]
            + cv[1:-1, None, 1, None] * x[1:-1]
            + cv[1:-1, None, 2, None] * x[2:]
        )
        return q

    def _laplacian_transpose(self, y: FloatArray, absolute: bool = False) -> FloatArray:
        cu, cv = (np.abs(self.cu), np.abs(self.cv)) if absolute else (self.cu, self.cv)
        out = np.zeros_like(y)
        yu = y[:, 1:-1]
        out[:, :-2] += cu[None, 1:-1, 0, None] * yu
        out[:, 1:-1] += cu[None, 1:-1, 1, None] * yu
        out[:, 2:] += cu[None, 1:-1, 2, None] * yu
        yv = y[1:-1]
        out[:-2] += cv[1:-1, None, 0, None] * yv
        out[1:-1] += cv[1:-1, None, 1, None] * yv
        out[2:] += cv[1:-1, None, 2, None] * yv
        return out


def node_normals(x: FloatArray) -> FloatArray:
    """Unit normals (nv, nu, 3) of the grid surface ``x`` (nv, nu, 3): the cross
    product of the central differences along u and v (one-sided at the ends),
    the arithmetic of the compiled kernel."""
    tu = np.empty_like(x)
    tu[:, 1:-1] = x[:, 2:] - x[:, :-2]
    tu[:, 0] = x[:, 1] - x[:, 0]
    tu[:, -1] = x[:, -1] - x[:, -2]
    tv = np.empty_like(x)
    tv[1:-1] = x[2:] - x[:-2]
    tv[0] = x[1] - x[0]
    tv[-1] = x[-1] - x[-2]
    n = np.cross(tu, tv)
    norm = np.sqrt(np.einsum("...i,...i->...", n, n))
    out: FloatArray = np.where(norm[..., None] > 0, n / np.maximum(norm, 1e-300)[..., None], 0.0)
    return out


def _normal_part(q: FloatArray, n: FloatArray) -> FloatArray:
    """The component of ``q`` along the unit normals ``n`` (both (nv, nu, 3))."""
    out: FloatArray = n * np.einsum("...i,...i->...", q, n)[..., None]
    return out


def _plate_centre(coords: FloatArray, owner: IntArray) -> FloatArray:
    """Per node, the material coordinate of its plate's centre (0 for free nodes)."""
    out = np.zeros_like(coords)
    for k in np.unique(owner[owner >= 0]):
        on = owner == k
        out[on] = 0.5 * (coords[on].min() + coords[on].max())
    return out


def _cell_regions(
    own_u: IntArray, own_v: IntArray, material: SheetMaterial
) -> tuple[npt.NDArray[np.int8], npt.NDArray[np.bool_]]:
    """Per cell (nv−1, nu−1): PieceKind, and whether it carries the PVC film."""
    on_u = (own_u[:-1] >= 0) & (own_u[1:] >= 0) & (own_u[:-1] == own_u[1:])
    on_v = (own_v[:-1] >= 0) & (own_v[1:] >= 0) & (own_v[:-1] == own_v[1:])
    both = on_v[:, None] & on_u[None, :]
    neither = ~on_v[:, None] & ~on_u[None, :]
    kind = np.where(both, PieceKind.PLATE, np.where(neither, PieceKind.CENTRE, PieceKind.STRIP))
    kind = kind.astype(np.int8)
    pvc = np.isin(kind, [int(k) for k in material.pvc_on])
    return kind, pvc


def _node_any(cell: npt.NDArray[np.bool_], shape: tuple[int, int]) -> npt.NDArray[np.bool_]:
    """Per node: does any adjacent cell have the flag?"""
    out = np.zeros(shape, dtype=bool)
    out[:-1, :-1] |= cell
    out[1:, :-1] |= cell
    out[:-1, 1:] |= cell
    out[1:, 1:] |= cell
    return out


def _node_mass(
    u: FloatArray, v: FloatArray, pvc: npt.NDArray[np.bool_], m: SheetMaterial
) -> FloatArray:
    """Lumped node masses (nv, nu), kg: a quarter of each cell's mass per corner."""
    area = np.outer(np.diff(v), np.diff(u)) / _MM2_PER_M2  # m²
    cell = area * np.where(pvc, m.areal_density(True), m.areal_density(False))
    out = np.zeros((len(v), len(u)))
    for dj in (0, 1):
        for di in (0, 1):
            out[dj : dj + cell.shape[0], di : di + cell.shape[1]] += cell / 4
    return out


def _node_span(d: FloatArray) -> FloatArray:
    """Length each node stands for along an axis: half of each adjacent cell."""
    out = np.zeros(len(d) + 1)
    out[:-1] += d / 2
    out[1:] += d / 2
    return out


def _second_difference(d: FloatArray) -> FloatArray:
    """Weights (n, 3) of x[i−1], x[i], x[i+1] in the non-uniform second
    difference at node i (zero rows at the two ends)."""
    w = np.zeros((len(d) + 1, 3))
    h1, h2 = d[:-1], d[1:]
    w[1:-1, 0] = 2 / (h1 * (h1 + h2))
    w[1:-1, 2] = 2 / (h2 * (h1 + h2))
    w[1:-1, 1] = -(w[1:-1, 0] + w[1:-1, 2])
    return w


def _springs(
    u: FloatArray,
    v: FloatArray,
    pvc: npt.NDArray[np.bool_],
    free: npt.NDArray[np.bool_],
    m: SheetMaterial,
    numerics: SheetNumerics,
) -> list[Springs]:
    """The lattice springs in colours (see the module docstring); springs
    between two bonded nodes are left out (neither end can move).

    Each spring's buckling force (module docstring, *Compression*) is the sum
    over the cells it stands for of its share of ¾·E·t times the cell's
    critical strain π²·D/(l²·E·t): 0.375·π²·D/l per cell share, l its rest
    length."""
    nv, nu = len(v), len(u)
    et = np.where(pvc, m.membrane_stiffness(True), m.membrane_stiffness(False))
    rubber_d = m.bending_stiffness(False) if numerics.rubber_bending else 0.0
    d_cell = np.where(pvc, m.bending_stiffness(True), rubber_d)
    d_cell = d_cell * _MM2_PER_M2 * numerics.bending_scale  # kg·mm²/s²
    if not numerics.buckling:
        d_cell = np.full_like(d_cell, np.inf)
    du, dv = np.diff(u), np.diff(v)
    eta = np.where(pvc, m.loss(True), m.loss(False))
    omega = 2 * np.pi * m.loss_frequency
    idx = np.arange(nv * nu).reshape(nv, nu)
    xy = np.stack(np.broadcast_arrays(u[None, :], v[:, None]), -1)
    # Structural springs along u: half of each adjacent cell's ¾·E·t.
    share_u = np.zeros((nv, nu - 1))
    share_u[:-1] += 0.375 * et
    share_u[1:] += 0.375 * et
    loss_u = np.zeros((nv, nu - 1))
    loss_u[:-1] += 0.375 * et * eta
    loss_u[1:] += 0.375 * et * eta
    share_v = np.zeros((nv - 1, nu))
    share_v[:, :-1] += 0.375 * et
    share_v[:, 1:] += 0.375 * et
    loss_v = np.zeros((nv - 1, nu))
    loss_v[:, :-1] += 0.375 * et * eta
    loss_v[:, 1:] += 0.375 * et * eta
    diag_k, diag_c = 0.375 * et, 0.375 * et * eta
    # Buckling: 0.375·π²·D/l from each cell a spring stands for.
    unit = 0.375 * np.pi**2 * d_cell
    buck_u = np.zeros((nv, nu - 1))
    buck_u[:-1] += unit / du[None, :]
    buck_u[1:] += unit / du[None, :]
    buck_v = np.zeros((nv - 1, nu))
    buck_v[:, :-1] += unit / dv[:, None]
    buck_v[:, 1:] += unit / dv[:, None]
    buck_d = unit / np.hypot(du[None, :], dv[:, None])
    families = [
        (idx[:, :-1], idx[:, 1:], share_u, loss_u, buck_u, 1),  # colour by column parity
        (idx[:-1, :], idx[1:, :], share_v, loss_v, buck_v, 0),  # by row parity
        (idx[:-1, :-1], idx[1:, 1:], diag_k, diag_c, buck_d, 0),
        (idx[:-1, 1:], idx[1:, :-1], diag_k, diag_c, buck_d, 0),
    ]
    out: list[Springs] = []
    for a, b, k, c_loss, buck, by in families:
        jj, ii = np.meshgrid(np.arange(a.shape[0]), np.arange(a.shape[1]), indexing="ij")
        colour = (ii if by else jj) % 2
        keep = free[a] | free[b]
        rest = np.linalg.norm(xy.reshape(-1, 2)[a] - xy.reshape(-1, 2)[b], axis=-1)
        for col in (0, 1):
            sel = keep & (colour == col)
            out.append(
                Springs(
                    a=a[sel].astype(np.intp),
                    b=b[sel].astype(np.intp),
                    rest=rest[sel],
                    stiffness=k[sel],
                    damping=c_loss[sel] / omega,
                    buckling=np.broadcast_to(buck, k.shape)[sel],
                )
            )
    return out
