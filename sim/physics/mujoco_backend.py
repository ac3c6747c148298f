"""The optional MuJoCo backend: rigid plates, a 2D flex sheet over the gaps, one rigid object.

Needs the ``[mujoco]`` extra (``mujoco-core==4.0.1``; the 4.0 release changed
the flex API, so the version is pinned exactly). Import it through
:func:`sim.physics.backends.make_physics`, which names the extra when the
package is missing.

What it models
--------------
* **Plates** — one rigid box per tile (E_W × E_W × 10 mm, top face where
  :func:`tilenet.frames.plate_corners_array` puts it), each a body with three
  slide and three hinge joints (intrinsic x-y-z). Plates are *kinematic*:
  every internal step their joint positions and velocities are overwritten
  with the commanded trajectory (they are heavy and gravity-compensated, so
  the step's own reaction forces barely move them in between). Mocap bodies
  cannot carry an elastic flex in MuJoCo 4.0, hence joints.
* **Sheet** — a triangulated 2D ``flex`` over the inter-tile strips and centre
  squares only (not over the plates), with Saint Venant–Kirchhoff membrane
  elasticity (``young`` 2 MPa, ``poisson`` 0.45, ``thickness`` 1.5 mm, the
  figures in ``shared/notes/simulation.md``) and, by default, the shell's
  bending stiffness (:attr:`MuJoCoSheet.bending`; without it a slack strip
  buckles into an M and sags only ~33 mm). Every sheet vertex is a body on
  three world-axis slides (MuJoCo's fast Newton path for flex stiffness); the
  vertices on a plate edge are heavy, weightless and driven with their plate
  like the plate itself, the others are point masses (rubber, 1.1 g/cm³ ×
  thickness × their share of the area). The strips' outer ends are free
  edges. The grid is ~19 mm across the gaps at rest and ~25 mm along the
  plate edges (:class:`MuJoCoSheet`). Slack: the flex is compiled with the
  tiles at the spacing where the gap between level plates equals the
  material length L (rest length = L), then the plates are moved to the real
  spacing D, the free vertices are dropped into a sine-shaped first guess of
  the sag, and the sheet settles (:attr:`MuJoCoSheet.settle`, 0.5 s) before
  time 0.
* **Object** — a free rigid body of the paper's shape: box 40 mm, cylinder
  Ø70 × 25 mm, sphere r 25 mm, or a regular tetrahedron of side 20 mm
  (convex mesh; its rounded corners are not modelled). Mass from
  ``density`` (default 700 kg/m³, an assumption for printed parts: cube
  45 g, puck 67 g, sphere 46 g, tetrahedron 0.7 g). It touches the plates,
  the sheet and a floor at z = 0; the plates and sheet do not touch each
  other.
* **Friction** — MuJoCo has one Coulomb coefficient per contact. To keep the
  2.5D model's static/kinetic pair, the object's coefficient is switched
  each step: ``mu_kinetic`` once its contact points slip faster than 3 mm/s
  and speeding up, back to ``mu_static`` when they slow below
  :data:`STICK_SPEED`. MuJoCo's soft contacts creep (~0.4 mm/s just inside
  the cone with ``impratio`` 10) and slip a little, decaying, as an object
  lands; neither is breaking away. The
  sphere rolls (condim 3); a positive ``rolling_resistance`` c becomes
  MuJoCo rolling friction c·r (condim 6).

Driving and time
----------------
:meth:`MuJoCoSurface.set_plate_poses` gives each plate a new target; the
plate moves there at constant speed over the time since the previous update
(so a 100 Hz pose stream is followed with a 10 ms lag, at a speed that
is constant within each interval), then holds. Two updates with no step between them teleport
the plates (and the sheet's edges), carrying along an object that rests on
a plate; one resting on the sheet is pushed out by the contacts. A pose
stream should be smooth (the motors' true state): each update changes the
plate velocity at once, and a step in velocity makes the object slip, as it
would on real plates. MuJoCo steps at ``timestep`` (default 2 ms,
``integrator="discrete"``, ``solver="Newton"``); :meth:`step` advances the requested time
and runs the whole MuJoCo steps that fit, so state is quantised to
``timestep``.

What it does not model (compared with the real sheet)
-----------------------------------------------------
Rubber over the plates (the object touches the plate box directly), the PVC
film's own properties, sheet thickness in the surface height (the flex's
collision radius is 0.75 mm), hysteresis or damping of real rubber (a small
Rayleigh damping is used for stability), the legs and linkages, and
object–object contact (one object at a time).

Measured (2×2, defaults, ``tests/test_physics_mujoco.py`` and
``bench/physics_mujoco.py``): a sphere on a plate tilted 0.3 rad accelerates
at 2055 mm/s² (5/7·g·sin φ = 2071 mm/s², −0.8 %); puck, cube and
tetrahedron slide at +3.5, +1.3 and −0.9 % of g(sin φ − μ_k cos φ) and hold (< 0.4 mm in
0.5 s) 0.02 rad below atan μ_s; level strips sag 40.8 mm at mid-span
(2.5D's inextensible catenary: 44.9 mm; the shell's bending stiffness,
D ≈ 7·10⁻⁴ N·m against 16 N/m² of weight, holds it higher) and the centre
square 70.1 mm (2.5D: 63.6); with every plate tilted 0.44 rad outward
(taut sheet) heights agree with the 2.5D model within 3.2 mm. Speed on 2×2
with one object: 0.6–1.1× real time (2.5D in the same runs: 9–17×, i.e.
MuJoCo costs ~20× as much; build and settle 1–2 s) on a shared 2-core
machine, one core per simulation; 0.4× inside the full closed loop; 4×4
(5871 DoF) 0.09×, or 0.26× without bending.

Frames and units at this interface: array frame (x east, y north, z up,
origin at the array centre's base plane), mm, mm/s, s, like every
:class:`~sim.physics.SurfacePhysics`. Inside, MuJoCo works in SI (m, kg, s).

Determinism: MuJoCo is deterministic on one machine for the same inputs;
the only randomness is the optional placement ``jitter`` from
``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco  # type: ignore[import-untyped,import-not-found,unused-ignore]  # no stubs
import numpy as np
import numpy.typing as npt

from sim.physics.base import (
    NoObjectError,
    ObjectState,
    PlacementError,
    StepError,
    SurfacePhysics,
    placement_point,
)
from sim.physics.objects import ObjectKind, ObjectSpec, object_spec
from tilenet.frames import plate_corners_array
from tilenet.geometry import ArrayGeometry

__all__ = [
    "MUJOCO_VERSION",
    "STICK_SPEED",
    "MuJoCoSheet",
    "MuJoCoSurface",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

#: The MuJoCo release this backend was written and checked against.
MUJOCO_VERSION = "4.0.1"
#: Slip speed (mm/s) below which the object is held by static friction.
STICK_SPEED = 2.0
# Contact-point slip (mm/s) above which friction drops to the kinetic value.
_BREAK_SPEED = 3.0
_MM = 1e-3  # m per mm
_GRAVITY = 9.81  # m/s²
_PLATE_THICKNESS = 10.0  # mm
_PLATE_MASS = 5.0  # kg: heavy, so a step's reaction forces barely move it
_RUBBER_DENSITY = 1100.0  # kg/m³
_NEUTRAL = (0.0, 0.0, 90.0)
_PARK = (5.0, 5.0, 1.0)  # m: where the unused objects wait, out of everything's way


@dataclass(frozen=True)
class MuJoCoSheet:
    """Sheet and solver parameters (SI where marked, else mm and s).

    ``cell``: grid pitch across the gaps at rest, mm, and ``cell_along`` along
    the plate edges (each is split into whole cells of about this size). ``young`` Pa, ``poisson``,
    ``thickness`` mm: the membrane. ``bending``: add the shell's bending
    stiffness (smoother sag, 3–6× the cost). ``damping``: Rayleigh damping of
    the elasticity, s. ``radius``: flex collision radius, mm. ``timestep``: MuJoCo step, s.
    ``settle``: time the sheet is left to sag before time 0, s.
    """

    cell: float = 19.0
    cell_along: float = 25.0
    young: float = 2e6
    poisson: float = 0.45
    thickness: float = 1.5
    bending: bool = True
    damping: float = 2e-3
    radius: float = 0.75
    timestep: float = 0.002
    settle: float = 0.5


def _axis_breaks(
    n: int, spacing: float, width: float, cells_plate: int, cells_gap: int
) -> tuple[FloatArray, IntArray]:
    """Grid coordinates (mm, centred on 0) along one axis of n tiles of ``width``
    at pitch ``spacing``, and per coordinate the tile index whose plate it lies
    on (−1 in a gap)."""
    coords: list[float] = []
    owner: list[int] = []
    start = -(n - 1) / 2 * spacing
    for k in range(n):
        c = start + k * spacing
        lo, hi = c - width / 2, c + width / 2
        for i in range(cells_plate + 1):
            if k > 0 and i == 0:
                continue  # shared with the gap's last point
            coords.append(lo + (hi - lo) * i / cells_plate)
            owner.append(k)
        if k < n - 1:
            g_hi = c + spacing - width / 2
            for i in range(1, cells_gap + 1):
                coords.append(hi + (g_hi - hi) * i / cells_gap)
                owner.append(-1 if i < cells_gap else k + 1)
    return np.array(coords), np.array(owner, dtype=np.intp)


def _rotation_xyz(rot: FloatArray) -> FloatArray:
    """Angles (a, b, c) with rot = Rx(a)·Ry(b)·Rz(c) (intrinsic x-y-z), rad; (..., 3)."""
    b = np.arcsin(np.clip(rot[..., 0, 2], -1.0, 1.0))
    a = np.arctan2(-rot[..., 1, 2], rot[..., 2, 2])
    c = np.arctan2(-rot[..., 0, 1], rot[..., 0, 0])
    out: FloatArray = np.stack([a, b, c], axis=-1)
    return out


def _rotation_from_xyz(angles: FloatArray) -> FloatArray:
    """Rx(a)·Ry(b)·Rz(c) for angles (..., 3) rad → (..., 3, 3)."""
    a, b, c = angles[..., 0], angles[..., 1], angles[..., 2]
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    out: FloatArray = np.stack(
        [
            np.stack([cb * cc, -cb * sc, sb], -1),
            np.stack([ca * sc + sa * sb * cc, ca * cc - sa * sb * sc, -sa * cb], -1),
            np.stack([sa * sc - ca * sb * cc, sa * cc + ca * sb * sc, ca * cb], -1),
        ],
        -2,
    )
    return out


def _plate_frames(corners: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Top-face centres (..., 3) mm and rotations (..., 3, 3) from NE, NW, SW, SE corners."""
    centre = corners.mean(axis=-2)
    ex = corners[..., 0, :] - corners[..., 1, :]
    ex /= np.linalg.norm(ex, axis=-1, keepdims=True)
    ey = corners[..., 0, :] - corners[..., 3, :]
    ey -= ex * np.sum(ey * ex, axis=-1, keepdims=True)
    ey /= np.linalg.norm(ey, axis=-1, keepdims=True)
    ez = np.cross(ex, ey)
    rot: FloatArray = np.stack([ex, ey, ez], axis=-1)
    return centre, rot


class _Mesh:
    """The sheet's triangle grid in the compile (rest) layout, mm.

    ``verts`` (V, 3); ``plate`` (V,): flat tile index a vertex is attached to,
    or −1 for a free vertex; ``tris`` (T, 3) counter-clockwise from above;
    ``area`` (V,): each vertex's share of the sheet area, mm².
    """

    def __init__(self, array: ArrayGeometry, sheet: MuJoCoSheet, rest_spacing: float, z: float):
        width = array.tile.effector_width
        gap = rest_spacing - width
        cp = max(1, round(width / sheet.cell_along))
        cg = max(2, round(gap / sheet.cell))
        xs, own_x = _axis_breaks(array.cols, rest_spacing, width, cp, cg)
        ys_up, own_y_up = _axis_breaks(array.rows, rest_spacing, width, cp, cg)
        # Rows run north to south: y decreasing with the row index.
        ys, own_y = ys_up, (array.rows - 1 - own_y_up)
        own_y = np.where(own_y_up < 0, -1, own_y)
        nx, ny = len(xs), len(ys)
        self.xs, self.ys = xs, ys
        index = -np.ones((ny, nx), dtype=np.intp)

        def cell_on_plate(i: int, j: int) -> bool:
            # Cell between x[i..i+1], y[j..j+1] lies on a plate if both its
            # axis intervals do.
            ox = own_x[i] if own_x[i] == own_x[i + 1] else -1
            if ox < 0 and own_x[i] >= 0 and own_x[i + 1] >= 0:
                ox = -1
            oy = own_y[j] if own_y[j] == own_y[j + 1] else -1
            return ox >= 0 and oy >= 0

        tris_ij: list[tuple[tuple[int, int], ...]] = []
        for j in range(ny - 1):
            for i in range(nx - 1):
                if cell_on_plate(i, j):
                    continue
                a, b, c, d = (j, i), (j, i + 1), (j + 1, i + 1), (j + 1, i)
                # Alternate the diagonal so the mesh has no preferred shear direction.
                if (i + j) % 2 == 0:
                    tris_ij += [(a, b, c), (a, c, d)]
                else:
                    tris_ij += [(a, b, d), (b, c, d)]
        verts: list[tuple[float, float, float]] = []
        plate: list[int] = []
        for tri in tris_ij:
            for j, i in tri:
                if index[j, i] < 0:
                    index[j, i] = len(verts)
                    verts.append((float(xs[i]), float(ys[j]), z))
                    on = own_x[i] >= 0 and own_y[j] >= 0
                    plate.append(int(own_y[j]) * array.cols + int(own_x[i]) if on else -1)
        self.verts = np.array(verts)
        self.plate = np.array(plate, dtype=np.intp)
        self.tris = np.array([[index[j, i] for j, i in tri] for tri in tris_ij], dtype=np.intp)
        p = self.verts[self.tris]
        cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        if np.any(cross[:, 2] <= 0):
            # ys increase with j here, so (a, b, c) as built is counter-clockwise.
            raise AssertionError("sheet triangles must be counter-clockwise")
        area = np.zeros(len(verts))
        np.add.at(area, self.tris.ravel(), np.repeat(cross[:, 2] / 6.0, 3))
        self.area = area


def _object_xml(kind: ObjectKind, spec: ObjectSpec, density: float) -> tuple[str, str]:
    """(asset XML, body XML) of one object kind, parked out of the way."""
    name = f"obj_{kind.value}"
    px, py, pz = _PARK
    px += 0.3 * list(ObjectKind).index(kind)
    common = f'name="{name}_geom" density="{density}" contype="1" conaffinity="0"'
    asset = ""
    if kind is ObjectKind.CUBE:
        geom = f'<geom type="box" size="0.02 0.02 0.02" {common}/>'
    elif kind is ObjectKind.PUCK:
        geom = f'<geom type="cylinder" size="0.035 0.0125" {common}/>'
    elif kind is ObjectKind.SPHERE:
        geom = f'<geom type="sphere" size="0.025" {common}/>'
    else:
        a = 0.020
        h = a * math.sqrt(2.0 / 3.0)
        rc = a / math.sqrt(3.0)
        zb = -h / 4.0  # base face below the centroid
        pts = [(rc * math.cos(t), rc * math.sin(t), zb) for t in (0.0, 2.094395, 4.18879)]
        pts.append((0.0, 0.0, zb + h))
        flat = " ".join(f"{c:.7f}" for p in pts for c in p)
        asset = f'<mesh name="tetra_mesh" vertex="{flat}"/>'
        geom = f'<geom type="mesh" mesh="tetra_mesh" {common}/>'
    body = (
        f'<body name="{name}" pos="{px} {py} {pz}" gravcomp="1">'
        f'<freejoint name="{name}_free"/>{geom}</body>'
    )
    return asset, body


class MuJoCoSurface(SurfacePhysics):
    """MuJoCo model of the array's surface with one object (see the module docstring).

    ``poses`` (default: every tile at the neutral (0, 0, 90)) as for
    :meth:`set_plate_poses`; ``seed`` and ``jitter`` (mm, standard deviation of
    the placement noise) as in :class:`~sim.physics.Surface25D`; ``sheet`` the
    sheet and solver parameters; ``density`` of the objects, kg/m³.
    """

    def __init__(
        self,
        array: ArrayGeometry,
        *,
        poses: npt.ArrayLike | None = None,
        seed: int = 0,
        jitter: float = 0.0,
        sheet: MuJoCoSheet | None = None,
        density: float = 700.0,
    ) -> None:
        self.array = array
        self.sheet = sheet if sheet is not None else MuJoCoSheet()
        self._rng = np.random.default_rng(seed)
        self._jitter = float(jitter)
        self._n_tiles = array.rows * array.cols
        width = array.tile.effector_width
        self._rest_spacing = width + array.material_length
        neutral = np.broadcast_to(np.asarray(_NEUTRAL), (array.rows, array.cols, 3))
        rest_array = array.model_copy(update={"spacing": self._rest_spacing})
        rest_corners = plate_corners_array(neutral, rest_array).reshape(-1, 4, 3)
        self._rest_centre, _ = _plate_frames(rest_corners)
        self._mesh = _Mesh(array, self.sheet, self._rest_spacing, float(self._rest_centre[0, 2]))
        self._build(density)
        self._spec: ObjectSpec | None = None
        self._body = -1
        self._geom = -1
        self._on_array = False
        self._t = 0.0
        self._t_pose = 0.0
        self._last_slip = 0.0
        self._slipping = False
        self._sticking = False
        self._stepped_since_pose = False
        self._settle(neutral, poses)

    # -- model ------------------------------------------------------------------

    def _build(self, density: float) -> None:
        sh = self.sheet
        mesh = self._mesh
        w = self.array.tile.effector_width * _MM / 2.0
        ht = _PLATE_THICKNESS * _MM / 2.0
        plates = []
        for k in range(self._n_tiles):
            x, y, z = self._rest_centre[k] * _MM
            joints = "".join(
                f'<joint name="p{k}_{n}" type="{t}" axis="{ax}" limited="false"/>'
                for n, t, ax in (
                    ("x", "slide", "1 0 0"),
                    ("y", "slide", "0 1 0"),
                    ("z", "slide", "0 0 1"),
                    ("rx", "hinge", "1 0 0"),
                    ("ry", "hinge", "0 1 0"),
                    ("rz", "hinge", "0 0 1"),
                )
            )
            plates.append(
                f'<body name="plate{k}" pos="{x} {y} {z}" gravcomp="1">{joints}'
                f'<geom name="plate{k}_geom" type="box" size="{w} {w} {ht}" pos="0 0 {-ht}" '
                f'mass="{_PLATE_MASS}" contype="0" conaffinity="1" condim="1" '
                f'friction="0 0 0"/></body>'
            )
        verts = []
        thick = sh.thickness * _MM
        r = sh.radius * _MM
        slides = "".join(f'<joint type="slide" axis="{ax}"/>' for ax in ("1 0 0", "0 1 0", "0 0 1"))
        for v, (pos, k) in enumerate(zip(mesh.verts, mesh.plate, strict=True)):
            x, y, z = pos * _MM
            z -= r  # the flex's top flush with the plate top
            if k >= 0:
                # Driven with its plate: heavy and weightless, so a step's
                # elastic and contact forces barely move it before it is rewritten.
                inertial = f'mass="{_PLATE_MASS}" diaginertia="1e-3 1e-3 1e-3"'
                extra = ' gravcomp="1"'
            else:
                mass = _RUBBER_DENSITY * thick * mesh.area[v] * _MM * _MM
                inertial = f'mass="{mass}" diaginertia="1e-9 1e-9 1e-9"'
                extra = ""
            verts.append(
                f'<body name="v{v}" pos="{x} {y} {z}"{extra}>{slides}'
                f'<inertial pos="0 0 0" {inertial}/></body>'
            )
        bodies = [f"v{v}" for v in range(len(mesh.verts))]
        elastic2d = "both" if sh.bending else "stretch"
        flex = (
            f'<flex name="sheet" dim="2" radius="{r}" body="{" ".join(bodies)}" '
            f'element="{" ".join(str(int(i)) for i in mesh.tris.ravel())}">'
            f'<contact contype="0" conaffinity="1" condim="1" friction="0 0 0" '
            f'selfcollide="none"/>'
            f'<elasticity young="{sh.young}" poisson="{sh.poisson}" thickness="{thick}" '
            f'damping="{sh.damping}" elastic2d="{elastic2d}"/></flex>'
        )
        assets, objects = [], []
        for kind in ObjectKind:
            a, b = _object_xml(kind, object_spec(kind), density)
            assets.append(a)
            objects.append(b)
        xml = (
            '<mujoco model="tilenet_surface">'
            f'<option timestep="{sh.timestep}" integrator="discrete" solver="Newton" '
            f'gravity="0 0 {-_GRAVITY}" cone="elliptic" impratio="10"/>'
            f"<asset>{''.join(assets)}</asset>"
            "<worldbody>"
            '<geom name="floor" type="plane" size="10 10 0.1" contype="0" conaffinity="1" '
            'condim="1" friction="0 0 0"/>'
            f"{''.join(plates)}{''.join(verts)}{''.join(objects)}"
            "</worldbody>"
            f"<deformable>{flex}</deformable>"
            "</mujoco>"
        )
        self._model = mujoco.MjModel.from_xml_string(xml)
        self._data = mujoco.MjData(self._model)
        m = self._model
        self._plate_qadr = np.array(
            [
                [m.jnt_qposadr[m.joint(f"p{k}_{n}").id] for n in ("x", "y", "z", "rx", "ry", "rz")]
                for k in range(self._n_tiles)
            ],
            dtype=np.intp,
        )
        self._plate_dadr = np.array(
            [
                [m.jnt_dofadr[m.joint(f"p{k}_{n}").id] for n in ("x", "y", "z", "rx", "ry", "rz")]
                for k in range(self._n_tiles)
            ],
            dtype=np.intp,
        )
        self._plate_body = np.array([m.body(f"plate{k}").id for k in range(self._n_tiles)])
        self._plate_geom = np.array([m.geom(f"plate{k}_geom").id for k in range(self._n_tiles)])
        self._floor = m.geom("floor").id
        self._obj_body = {k: m.body(f"obj_{k.value}").id for k in ObjectKind}
        self._obj_geom = {k: m.geom(f"obj_{k.value}_geom").id for k in ObjectKind}
        self._obj_qadr = {
            k: int(m.jnt_qposadr[m.body_jntadr[b]]) for k, b in self._obj_body.items()
        }
        self._obj_dadr = {k: int(m.jnt_dofadr[m.body_jntadr[b]]) for k, b in self._obj_body.items()}
        vq = np.array(
            [m.jnt_qposadr[m.body_jntadr[m.body(name).id]] for name in bodies], dtype=np.intp
        )
        vd = np.array(
            [m.jnt_dofadr[m.body_jntadr[m.body(name).id]] for name in bodies], dtype=np.intp
        )
        free = mesh.plate < 0
        self._free_verts = np.flatnonzero(free)
        self._free_qadr = vq[free]
        edge = np.flatnonzero(~free)
        self._edge_plate = mesh.plate[edge]
        self._edge_qadr = vq[edge][:, None] + np.arange(3)
        self._edge_dadr = vd[edge][:, None] + np.arange(3)
        # Edge vertices in their plate's frame (origin at the top-face centre), m.
        local = (mesh.verts[edge] - self._rest_centre[self._edge_plate]) * _MM
        local[:, 2] = -r
        self._edge_local = local
        self._edge_rest = mesh.verts[edge] * _MM - np.array([0.0, 0.0, r])
        self._tris = mesh.tris
        self._vert_dadr = vd[:, None] + np.arange(3)

    # -- plate driving ----------------------------------------------------------

    def _targets(self, poses: FloatArray) -> FloatArray:
        """Plate joint coordinates (tiles, 6): slides in m from the rest layout, hinges rad."""
        corners = plate_corners_array(poses, self.array).reshape(-1, 4, 3)
        centre, rot = _plate_frames(corners)
        out = np.empty((self._n_tiles, 6))
        out[:, :3] = (centre - self._rest_centre) * _MM
        out[:, 3:] = _rotation_xyz(rot)
        return out

    def _apply_plates(self) -> None:
        """Write the plates' and the sheet's edge vertices' commanded state for the
        current MuJoCo time."""
        d = self._data
        ts = self._model.opt.timestep
        q = self._q_at(d.time)
        q_next = self._q_at(d.time + ts)
        v = (q_next - q) / ts
        d.qpos[self._plate_qadr] = q
        d.qvel[self._plate_dadr] = v
        here = self._edge_positions(q)
        d.qpos[self._edge_qadr] = here - self._edge_rest
        d.qvel[self._edge_dadr] = (self._edge_positions(q_next) - here) / ts

    def _q_at(self, time: float) -> FloatArray:
        tau = time - self._ramp_t0
        if tau < self._ramp_len:
            out: FloatArray = self._ramp_q0 + self._ramp_v * max(tau, 0.0)
            return out
        return self._q_target

    def _edge_positions(self, q: FloatArray) -> FloatArray:
        """World positions (E, 3), m, of the sheet's edge vertices for plate joints ``q``."""
        rot = _rotation_from_xyz(q[:, 3:])[self._edge_plate]
        origin = self._rest_centre[self._edge_plate] * _MM + q[self._edge_plate, :3]
        out: FloatArray = origin + np.einsum("eij,ej->ei", rot, self._edge_local)
        return out

    def _current_q(self) -> FloatArray:
        return self._q_at(self._data.time).copy()

    def _command(self, q_new: FloatArray, duration: float) -> None:
        q0 = self._current_q()
        # Hinge angles: take the short way round.
        dq = q_new - q0
        dq[:, 3:] = np.remainder(dq[:, 3:] + math.pi, 2 * math.pi) - math.pi
        self._ramp_t0 = self._data.time
        self._q_target = q0 + dq
        if duration > 0:
            self._ramp_q0, self._ramp_v, self._ramp_len = q0, dq / duration, duration
        else:
            self._ramp_q0, self._ramp_v, self._ramp_len = q0, np.zeros_like(dq), 0.0
        self._apply_plates()

    def _settle(self, neutral: npt.ArrayLike, poses: npt.ArrayLike | None) -> None:
        m, d = self._model, self._data
        mujoco.mj_resetData(m, d)
        self._poses = self._check_poses(neutral)
        self._q_target = self._targets(self._poses)
        self._ramp_q0 = self._q_target.copy()
        self._ramp_v = np.zeros_like(self._q_target)
        self._ramp_t0, self._ramp_len = 0.0, 0.0
        self._apply_plates()
        self._initial_sag()
        mujoco.mj_forward(m, d)
        n = max(1, round(self.sheet.settle / m.opt.timestep))
        for _ in range(n):
            self._apply_plates()
            mujoco.mj_step(m, d)
        if poses is not None:
            target = self._check_poses(poses)
            if not np.array_equal(target, self._poses):
                self._command(self._targets(target), 0.3)
                self._poses = target
                for _ in range(max(1, round(0.6 / m.opt.timestep))):
                    self._apply_plates()
                    mujoco.mj_step(m, d)
        self._time0 = d.time
        self._t = 0.0

    def _initial_sag(self) -> None:
        """Move the free vertices from the rest layout into the real gaps, sagging,
        so the sheet starts near its equilibrium instead of buckling out of plane."""
        a = self.array
        width = a.tile.effector_width
        verts = self._mesh.verts[self._free_verts]
        out = verts.copy()
        sag = np.zeros(len(verts))
        for axis, n in ((0, a.cols), (1, a.rows)):
            rest_c = (np.arange(n) - (n - 1) / 2) * self._rest_spacing
            real_c = (np.arange(n) - (n - 1) / 2) * a.spacing
            coord = verts[:, axis]
            k = np.clip(np.floor((coord - rest_c[0] + width / 2) / self._rest_spacing), 0, n - 1)
            k = k.astype(np.intp)
            local = coord - rest_c[k]
            in_gap = local > width / 2
            u = np.where(in_gap, (local - width / 2) / (self._rest_spacing - width), 0.0)
            gap_real = a.spacing - width
            out[:, axis] = np.where(in_gap, real_c[k] + width / 2 + u * gap_real, real_c[k] + local)
            chord = max(gap_real, 1e-9)
            slack = max(a.material_length - chord, 0.0)
            depth = math.sqrt(3.0 * chord * slack / 8.0)
            sag = np.maximum(sag, np.where(in_gap, depth * np.sin(math.pi * u), 0.0))
        out[:, 2] -= sag
        disp = (out - verts) * _MM
        for j in range(3):
            self._data.qpos[self._free_qadr + j] = disp[:, j]

    # -- interface --------------------------------------------------------------

    @property
    def time(self) -> float:
        return self._t

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (read it; changing it voids the checks)."""
        return self._model

    def set_plate_poses(self, poses: npt.ArrayLike) -> None:
        new = self._check_poses(poses)
        if np.array_equal(new, self._poses):
            return
        elapsed = self._t - self._t_pose
        duration = elapsed if self._stepped_since_pose and elapsed > 0 else 0.0
        d = self._data
        carried = self._plate_under_object() if duration == 0.0 else None
        if carried is not None:
            old_pos, old_rot = d.xpos[carried].copy(), d.xmat[carried].reshape(3, 3).copy()
        self._command(self._targets(new), duration)
        if duration == 0.0:
            mujoco.mj_kinematics(self._model, d)
            if carried is not None:
                self._carry(old_pos, old_rot, carried)
            mujoco.mj_forward(self._model, d)
        self._poses = new
        self._t_pose = self._t
        self._stepped_since_pose = False

    def step(self, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise StepError(dt)
        self._t += dt
        m, d = self._model, self._data
        end = self._time0 + self._t
        half = 0.5 * m.opt.timestep
        while d.time + half <= end:
            self._apply_plates()
            self._update_friction()
            mujoco.mj_step(m, d)
        self._stepped_since_pose = True

    def place_object(
        self, kind: ObjectKind | str, x: float, y: float, *, spec: ObjectSpec | None = None
    ) -> ObjectState:
        spec = spec if spec is not None else object_spec(kind)
        x, y = placement_point(x, y, rng=self._rng, jitter=self._jitter)
        z = float(self.height_at(x, y))
        if math.isnan(z):
            raise PlacementError(x, y, "no surface there (outside the array outline)")
        if self._spec is not None:
            self._park(self._spec.kind)
        m, d = self._model, self._data
        kind = spec.kind
        body, geom = self._obj_body[kind], self._obj_geom[kind]
        m.body_gravcomp[body] = 0.0
        m.geom_contype[geom] = 1
        if spec.rolls and spec.rolling_resistance > 0:
            m.geom_condim[geom] = 6
        else:
            m.geom_condim[geom] = 3
        roll = spec.rolling_resistance * spec.contact_height * _MM if spec.rolls else 0.0
        m.geom_friction[geom] = (spec.mu_static, 0.0, roll)
        # Resting on the local surface: its base along the surface normal (from
        # the slope over its footprint), a hair above so the soft contacts
        # settle it within a few steps instead of pushing it out.
        n = self._normal_at(x, y, spec.footprint_radius)
        centre = np.array([x, y, z]) + n * (spec.contact_height + 0.05)
        quat = np.zeros(4)
        axis = np.cross([0.0, 0.0, 1.0], n)
        sin_a = float(np.linalg.norm(axis))
        if sin_a > 1e-12:
            angle = math.atan2(sin_a, float(n[2]))
            mujoco.mju_axisAngle2Quat(quat, axis / sin_a, angle)
        else:
            quat[0] = 1.0
        q, dv = self._obj_qadr[kind], self._obj_dadr[kind]
        d.qpos[q : q + 3] = centre * _MM
        d.qpos[q + 3 : q + 7] = quat
        d.qvel[dv : dv + 6] = 0.0
        mujoco.mj_forward(m, d)
        self._spec, self._body, self._geom = spec, body, geom
        self._on_array = True
        self._sticking = True
        self._slipping = False
        self._last_slip = math.inf
        return self.object_state()

    def object_state(self) -> ObjectState:
        spec = self._spec
        if spec is None:
            raise NoObjectError()
        d = self._data
        pos = d.xpos[self._body] / _MM
        vel6 = np.zeros(6)
        mujoco.mj_objectVelocity(self._model, d, mujoco.mjtObj.mjOBJ_BODY, self._body, vel6, 0)
        contacts = self._contacts()
        in_contact = bool(contacts)
        if self._on_array:
            touching_floor = any(other == self._floor for other, _ in contacts)
            over = not math.isnan(float(self.height_at(pos[0], pos[1])))
            if touching_floor or not over:
                self._on_array = False
        return ObjectState(
            kind=spec.kind,
            time=self._t,
            position=pos.copy(),
            velocity=vel6[3:] / _MM,
            in_contact=in_contact,
            on_array=self._on_array,
            sticking=in_contact and self._sticking,
        )

    def height_at(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        """Top of the plates and of the sheet (mm) under plan-view points; NaN off
        the array. The sheet's height is its mid-surface plus the collision radius."""
        xa, ya = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
        shape = xa.shape
        pts = np.stack([xa.ravel(), ya.ravel()], axis=-1)
        tri = self._surface_triangles()
        out = np.full(len(pts), np.nan)
        for lo in range(0, len(pts), 256):
            p = pts[lo : lo + 256]
            out[lo : lo + 256] = _top_of_triangles(tri, p)
        return out.reshape(shape)

    # -- internals --------------------------------------------------------------

    def _normal_at(self, x: float, y: float, rho: float) -> FloatArray:
        """Upward unit normal of the surface averaged over ±``rho`` mm around (x, y)."""
        h = self.height_at(np.array([x + rho, x - rho, x, x]), np.array([y, y, y + rho, y - rho]))
        hc = float(self.height_at(x, y))
        h = np.where(np.isnan(h), hc, h)
        gx = (h[0] - h[1]) / (2 * rho)
        gy = (h[2] - h[3]) / (2 * rho)
        n = np.array([-gx, -gy, 1.0])
        out: FloatArray = n / np.linalg.norm(n)
        return out

    def _surface_triangles(self) -> FloatArray:
        """(T, 3, 3) triangles of the plate tops and the sheet's top, mm."""
        d = self._data
        verts = d.flexvert_xpos.reshape(-1, 3) / _MM
        sheet = verts[self._tris].copy()
        sheet[..., 2] += self.sheet.radius
        corners = np.empty((self._n_tiles, 4, 3))
        w = self.array.tile.effector_width / 2.0
        local = np.array([[w, w, 0.0], [-w, w, 0.0], [-w, -w, 0.0], [w, -w, 0.0]])
        for k, b in enumerate(self._plate_body):
            rot = d.xmat[b].reshape(3, 3)
            corners[k] = d.xpos[b] / _MM + local @ rot.T
        plates = np.concatenate([corners[:, [0, 1, 2]], corners[:, [0, 2, 3]]], axis=0)
        out: FloatArray = np.concatenate([plates, sheet], axis=0)
        return out

    def _contacts(self) -> list[tuple[int, int]]:
        """(other geom or −1 for the sheet, contact index) of the object's contacts."""
        d = self._data
        out = []
        for i in range(d.ncon):
            c = d.contact[i]
            if c.dist > 0:
                continue
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if g1 == self._geom:
                out.append((g2, i))
            elif g2 == self._geom:
                out.append((g1, i))
        return out

    def _slip_speed(self) -> tuple[float, float]:
        """(slip, drift), mm/s: the largest tangential speed of the object's
        contact points, and of its centroid, over the surface it touches."""
        m, d = self._model, self._data
        worst = drift = 0.0
        obj = np.zeros(6)
        other = np.zeros(6)
        contacts = self._contacts()
        if contacts:
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, self._body, obj, 0)
        for g_other, i in contacts:
            c = d.contact[i]
            p = c.pos
            v_obj = obj[3:] + _cross3(obj[:3], p - d.xpos[self._body])
            if g_other >= 0:
                b = int(m.geom_bodyid[g_other])
                mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, other, 0)
                v_s = other[3:] + _cross3(other[:3], p - d.xpos[b])
            else:
                # Sheet vertices are bodies on three world-axis slides: their
                # velocity is their qvel.
                elem = int(c.elem[0] if c.elem[0] >= 0 else c.elem[1])
                v_s = d.qvel[self._vert_dadr[self._tris[elem]]].mean(axis=0)
            n = c.frame[:3]
            slip = v_obj - v_s
            centre = obj[3:] - v_s
            worst = max(worst, float(np.linalg.norm(slip - n * float(slip @ n))) / _MM)
            drift = max(drift, float(np.linalg.norm(centre - n * float(centre @ n))) / _MM)
        return worst, drift

    def _update_friction(self) -> None:
        spec = self._spec
        if spec is None or not self._on_array:
            return
        slip, drift = self._slip_speed()
        self._sticking = drift < STICK_SPEED
        # Hysteresis: soft contacts creep (~0.4 mm/s near the cone), which
        # must not count as breaking away.
        if slip > _BREAK_SPEED and slip > self._last_slip:
            self._slipping = True
        elif slip < STICK_SPEED:
            self._slipping = False
        # No contact: the next first touch is a landing, not a breakaway.
        self._last_slip = slip if self._contacts() else math.inf
        mu = spec.mu_kinetic if self._slipping else spec.mu_static
        self._model.geom_friction[self._geom, 0] = mu

    def _plate_under_object(self) -> int | None:
        """Body id of the plate the object touches, if any."""
        if self._spec is None or not self._on_array:
            return None
        plates = {int(g): int(b) for g, b in zip(self._plate_geom, self._plate_body, strict=True)}
        for other, _ in self._contacts():
            if other in plates:
                return plates[other]
        return None

    def _carry(self, old_pos: FloatArray, old_rot: FloatArray, plate: int) -> None:
        """Move the object rigidly with a teleported plate (old pose → its new one)."""
        d = self._data
        assert self._spec is not None
        q = self._obj_qadr[self._spec.kind]
        turn = d.xmat[plate].reshape(3, 3) @ old_rot.T
        d.qpos[q : q + 3] = d.xpos[plate] + turn @ (d.qpos[q : q + 3] - old_pos)
        turn_q = np.zeros(4)
        mujoco.mju_mat2Quat(turn_q, turn.ravel())
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, turn_q, d.qpos[q + 3 : q + 7].copy())
        d.qpos[q + 3 : q + 7] = out

    def _park(self, kind: ObjectKind) -> None:
        m, d = self._model, self._data
        body, geom = self._obj_body[kind], self._obj_geom[kind]
        m.body_gravcomp[body] = 1.0
        m.geom_contype[geom] = 0
        q, dv = self._obj_qadr[kind], self._obj_dadr[kind]
        px, py, pz = _PARK
        px += 0.3 * list(ObjectKind).index(kind)
        d.qpos[q : q + 7] = (px, py, pz, 1, 0, 0, 0)
        d.qvel[dv : dv + 6] = 0.0


def _cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    # np.cross costs ~20 µs on 3-vectors; this path runs for every contact, every step.
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _top_of_triangles(tri: FloatArray, p: FloatArray) -> FloatArray:
    """Highest z (mm) of triangles ``tri`` (T, 3, 3) over plan points ``p`` (N, 2); NaN if none."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0 = (b - a)[None, :, :2]
    v1 = (c - a)[None, :, :2]
    v2 = p[:, None, :] - a[None, :, :2]
    den = v0[..., 0] * v1[..., 1] - v1[..., 0] * v0[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        l1 = (v2[..., 0] * v1[..., 1] - v1[..., 0] * v2[..., 1]) / den
        l2 = (v0[..., 0] * v2[..., 1] - v2[..., 0] * v0[..., 1]) / den
    l0 = 1.0 - l1 - l2
    eps = 1e-9
    inside = (l0 >= -eps) & (l1 >= -eps) & (l2 >= -eps) & (np.abs(den) > 1e-12)
    z = l0 * a[None, :, 2] + l1 * b[None, :, 2] + l2 * c[None, :, 2]
    z = np.where(inside, z, -np.inf)
    top = z.max(axis=1)
    out: FloatArray = np.where(np.isfinite(top), top, np.nan)
    return out
