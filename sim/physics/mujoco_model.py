"""The MuJoCo model of the surface: sheet grid, plate and object bodies, compiled once.

:func:`compile_surface` writes the MJCF of :mod:`sim.physics.mujoco_backend`'s
model (plates on six joints, a 2D flex sheet over the gaps whose vertices are
bodies on three world-axis slides, the objects parked out of the way) and
returns the compiled model with the indices the backend drives it by. SI
inside MuJoCo (m, kg, s); mm at the edges, as marked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco  # type: ignore[import-untyped,import-not-found,unused-ignore]  # no stubs
import numpy as np
import numpy.typing as npt

from sim.physics.objects import ObjectKind, ObjectSpec, object_spec
from tilenet.geometry import ArrayGeometry

__all__ = [
    "MM",
    "PARK",
    "FlexGrid",
    "ModelIndex",
    "MuJoCoSheet",
    "Slot",
    "compile_surface",
    "park_position",
    "plate_frames",
    "rotation_from_xyz",
    "rotation_xyz",
    "slot_name",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

MM = 1e-3  # m per mm
_GRAVITY = 9.81  # m/s²
_PLATE_THICKNESS = 10.0  # mm
_PLATE_MASS = 5.0  # kg: heavy, so a step's reaction forces barely move it
_RUBBER_DENSITY = 1100.0  # kg/m³
#: m: where the unused objects wait, out of everything's way.
PARK = (5.0, 5.0, 1.0)
_JOINTS = ("x", "y", "z", "rx", "ry", "rz")


#: An object body of the model: its kind and slot (0, 1, … per kind).
Slot = tuple[ObjectKind, int]


def slot_name(slot: Slot) -> str:
    """The MJCF body name of an object slot (slot 0 keeps the plain kind name)."""
    kind, k = slot
    return f"obj_{kind.value}" if k == 0 else f"obj_{kind.value}_{k}"


def park_position(slot: Slot) -> tuple[float, float, float]:
    """Where an unused object body waits, m (0.3 m apart)."""
    kind, k = slot
    px, py, pz = PARK
    return px + 0.3 * list(ObjectKind).index(kind), py + 0.3 * k, pz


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


def rotation_xyz(rot: FloatArray) -> FloatArray:
    """Angles (a, b, c) with rot = Rx(a)·Ry(b)·Rz(c) (intrinsic x-y-z), rad; (..., 3)."""
    b = np.arcsin(np.clip(rot[..., 0, 2], -1.0, 1.0))
    a = np.arctan2(-rot[..., 1, 2], rot[..., 2, 2])
    c = np.arctan2(-rot[..., 0, 1], rot[..., 0, 0])
    out: FloatArray = np.stack([a, b, c], axis=-1)
    return out


def rotation_from_xyz(angles: FloatArray) -> FloatArray:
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


def plate_frames(corners: FloatArray) -> tuple[FloatArray, FloatArray]:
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


class FlexGrid:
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


def _object_xml(slot: Slot, spec: ObjectSpec, density: float) -> tuple[str, str]:
    """(asset XML, body XML) of one object body, parked out of the way; the
    asset (the tetrahedron's mesh) only for slot 0."""
    kind, k = slot
    name = slot_name(slot)
    px, py, pz = park_position(slot)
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
        asset = f'<mesh name="tetra_mesh" vertex="{flat}"/>' if k == 0 else ""
        geom = f'<geom type="mesh" mesh="tetra_mesh" {common}/>'
    body = (
        f'<body name="{name}" pos="{px} {py} {pz}" gravcomp="1">'
        f'<freejoint name="{name}_free"/>{geom}</body>'
    )
    return asset, body


@dataclass(frozen=True)
class ModelIndex:
    """Where the backend's state lives in the compiled model (MuJoCo ids and
    qpos/qvel addresses). Plates: ``plate_qadr``/``plate_dadr`` (tiles, 6) in
    joint order x, y, z, rx, ry, rz; ``plate_body``/``plate_geom`` (tiles,).
    Objects by slot (kind, k): body, geom, qpos and qvel address of the free joint.
    Sheet: ``free_verts``/``free_qadr`` the free vertices and their first slide;
    ``edge_plate`` (E,) the plate each edge vertex rides on, ``edge_qadr``/``edge_dadr``
    (E, 3), ``edge_local`` (E, 3) its position in the plate frame (origin at the
    top-face centre, m), ``edge_rest`` (E, 3) its compile position, m;
    ``vert_dadr`` (V, 3) every vertex's velocity address; ``tris`` (T, 3)."""

    plate_qadr: IntArray
    plate_dadr: IntArray
    plate_body: IntArray
    plate_geom: IntArray
    floor: int
    obj_body: dict[Slot, int]
    obj_geom: dict[Slot, int]
    obj_qadr: dict[Slot, int]
    obj_dadr: dict[Slot, int]
    free_verts: IntArray
    free_qadr: IntArray
    edge_plate: IntArray
    edge_qadr: IntArray
    edge_dadr: IntArray
    edge_local: FloatArray
    edge_rest: FloatArray
    vert_dadr: IntArray
    tris: IntArray


def _plates_xml(n_tiles: int, rest_centre: FloatArray, width: float) -> str:
    """The plate bodies: a box each, on three slides and three hinges (m)."""
    w = width * MM / 2.0
    ht = _PLATE_THICKNESS * MM / 2.0
    plates = []
    for k in range(n_tiles):
        x, y, z = rest_centre[k] * MM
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
    return "".join(plates)


def _sheet_xml(grid: FlexGrid, sheet: MuJoCoSheet) -> tuple[str, str]:
    """(vertex bodies, flex) of the sheet: every vertex a body on three slides."""
    verts = []
    thick = sheet.thickness * MM
    r = sheet.radius * MM
    slides = "".join(f'<joint type="slide" axis="{ax}"/>' for ax in ("1 0 0", "0 1 0", "0 0 1"))
    for v, (pos, k) in enumerate(zip(grid.verts, grid.plate, strict=True)):
        x, y, z = pos * MM
        z -= r  # the flex's top flush with the plate top
        if k >= 0:
            # Driven with its plate: heavy and weightless, so a step's
            # elastic and contact forces barely move it before it is rewritten.
            inertial = f'mass="{_PLATE_MASS}" diaginertia="1e-3 1e-3 1e-3"'
            extra = ' gravcomp="1"'
        else:
            mass = _RUBBER_DENSITY * thick * grid.area[v] * MM * MM
            inertial = f'mass="{mass}" diaginertia="1e-9 1e-9 1e-9"'
            extra = ""
        verts.append(
            f'<body name="v{v}" pos="{x} {y} {z}"{extra}>{slides}'
            f'<inertial pos="0 0 0" {inertial}/></body>'
        )
    bodies = [f"v{v}" for v in range(len(grid.verts))]
    elastic2d = "both" if sheet.bending else "stretch"
    flex = (
        f'<flex name="sheet" dim="2" radius="{r}" body="{" ".join(bodies)}" '
        f'element="{" ".join(str(int(i)) for i in grid.tris.ravel())}">'
        f'<contact contype="0" conaffinity="1" condim="1" friction="0 0 0" '
        f'selfcollide="none"/>'
        f'<elasticity young="{sheet.young}" poisson="{sheet.poisson}" thickness="{thick}" '
        f'damping="{sheet.damping}" elastic2d="{elastic2d}"/></flex>'
    )
    return "".join(verts), flex


def _surface_xml(
    array: ArrayGeometry,
    sheet: MuJoCoSheet,
    grid: FlexGrid,
    rest_centre: FloatArray,
    density: float,
    slots: int,
) -> str:
    """The whole MJCF document of the surface model."""
    plates = _plates_xml(array.rows * array.cols, rest_centre, array.tile.effector_width)
    verts, flex = _sheet_xml(grid, sheet)
    assets, objects = [], []
    for kind in ObjectKind:
        for k in range(slots):
            a, b = _object_xml((kind, k), object_spec(kind), density)
            assets.append(a)
            objects.append(b)
    return (
        '<mujoco model="tilenet_surface">'
        f'<option timestep="{sheet.timestep}" integrator="discrete" solver="Newton" '
        f'gravity="0 0 {-_GRAVITY}" cone="elliptic" impratio="10"/>'
        f"<asset>{''.join(assets)}</asset>"
        "<worldbody>"
        '<geom name="floor" type="plane" size="10 10 0.1" contype="0" conaffinity="1" '
        'condim="1" friction="0 0 0"/>'
        f"{plates}{verts}{''.join(objects)}"
        "</worldbody>"
        f"<deformable>{flex}</deformable>"
        "</mujoco>"
    )


def _model_index(
    m: mujoco.MjModel,
    n_tiles: int,
    grid: FlexGrid,
    rest_centre: FloatArray,
    radius: float,
    slots: int,
) -> ModelIndex:
    """Look up every id and address the backend needs (``radius`` m)."""
    plate_qadr = np.array(
        [[m.jnt_qposadr[m.joint(f"p{k}_{n}").id] for n in _JOINTS] for k in range(n_tiles)],
        dtype=np.intp,
    )
    plate_dadr = np.array(
        [[m.jnt_dofadr[m.joint(f"p{k}_{n}").id] for n in _JOINTS] for k in range(n_tiles)],
        dtype=np.intp,
    )
    all_slots = [(kind, k) for kind in ObjectKind for k in range(slots)]
    obj_body = {s: m.body(slot_name(s)).id for s in all_slots}
    bodies = [m.body(f"v{v}").id for v in range(len(grid.verts))]
    vq = np.array([m.jnt_qposadr[m.body_jntadr[b]] for b in bodies], dtype=np.intp)
    vd = np.array([m.jnt_dofadr[m.body_jntadr[b]] for b in bodies], dtype=np.intp)
    free = grid.plate < 0
    edge = np.flatnonzero(~free)
    edge_plate = grid.plate[edge]
    local = (grid.verts[edge] - rest_centre[edge_plate]) * MM
    local[:, 2] = -radius
    return ModelIndex(
        plate_qadr=plate_qadr,
        plate_dadr=plate_dadr,
        plate_body=np.array([m.body(f"plate{k}").id for k in range(n_tiles)]),
        plate_geom=np.array([m.geom(f"plate{k}_geom").id for k in range(n_tiles)]),
        floor=m.geom("floor").id,
        obj_body=obj_body,
        obj_geom={s: m.geom(f"{slot_name(s)}_geom").id for s in all_slots},
        obj_qadr={k: int(m.jnt_qposadr[m.body_jntadr[b]]) for k, b in obj_body.items()},
        obj_dadr={k: int(m.jnt_dofadr[m.body_jntadr[b]]) for k, b in obj_body.items()},
        free_verts=np.flatnonzero(free),
        free_qadr=vq[free],
        edge_plate=edge_plate,
        edge_qadr=vq[edge][:, None] + np.arange(3),
        edge_dadr=vd[edge][:, None] + np.arange(3),
        edge_local=local,
        edge_rest=grid.verts[edge] * MM - np.array([0.0, 0.0, radius]),
        vert_dadr=vd[:, None] + np.arange(3),
        tris=grid.tris,
    )


def compile_surface(
    array: ArrayGeometry,
    sheet: MuJoCoSheet,
    grid: FlexGrid,
    rest_centre: FloatArray,
    density: float,
    slots: int = 1,
) -> tuple[mujoco.MjModel, mujoco.MjData, ModelIndex]:
    """Compile the surface model: plates at ``rest_centre`` (tiles, 3) mm, the
    sheet ``grid``, ``slots`` bodies of every object kind parked; objects of
    ``density`` kg/m³."""
    xml = _surface_xml(array, sheet, grid, rest_centre, density, slots)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    index = _model_index(
        model, array.rows * array.cols, grid, rest_centre, sheet.radius * MM, slots
    )
    return model, data, index
