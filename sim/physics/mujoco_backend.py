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
  the sheet, a floor at z = 0 and the other objects (their true shapes, with
  MuJoCo's contact; each pair touching is counted in :attr:`contacts`); the
  plates and sheet do not touch each other. The model holds
  ``object_slots`` bodies of each kind (:mod:`sim.physics.mujoco_objects`).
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
Rayleigh damping is used for stability), and the legs and linkages.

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

import mujoco  # type: ignore[import-untyped,import-not-found,unused-ignore]  # no stubs
import numpy as np
import numpy.typing as npt

from sim.physics.base import (
    DEFAULT_OBJECT,
    NoObjectError,
    ObjectId,
    ObjectState,
    PlacementError,
    StepError,
    SurfacePhysics,
    initial_motion,
    placement_point,
)
from sim.physics.contacts import ContactCounter
from sim.physics.layout import PieceKind
from sim.physics.meshes import SheetMesh, top_of_triangles
from sim.physics.mujoco_model import (
    MM,
    FlexGrid,
    MuJoCoSheet,
    compile_surface,
    plate_frames,
    rotation_from_xyz,
    rotation_xyz,
)
from sim.physics.mujoco_objects import STICK_SPEED, MjObject, MjObjects, NoFreeSlotError
from sim.physics.objects import OBJECT_DENSITY, ObjectKind, ObjectSpec, object_spec
from tilenet.aliases import NEUTRAL_POSE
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


class MuJoCoSurface(SurfacePhysics):
    """MuJoCo model of the array's surface with its objects (see the module docstring).

    ``poses`` (default: every tile at the neutral (0, 0, 90)) as for
    :meth:`set_plate_poses`; ``seed`` and ``jitter`` (mm, standard deviation of
    the placement noise) as in :class:`~sim.physics.Surface25D`; ``sheet`` the
    sheet and solver parameters; ``density`` of the objects, kg/m³;
    ``object_slots``: how many objects of each kind can be on the surface at
    once (each slot is a parked body in the model).
    """

    def __init__(
        self,
        array: ArrayGeometry,
        *,
        poses: npt.ArrayLike | None = None,
        seed: int = 0,
        jitter: float = 0.0,
        sheet: MuJoCoSheet | None = None,
        density: float = OBJECT_DENSITY,
        object_slots: int = 1,
    ) -> None:
        if not (isinstance(object_slots, int) and object_slots >= 1):
            raise ValueError(f"object_slots must be an integer >= 1, got {object_slots!r}")
        self.array = array
        self.sheet = sheet if sheet is not None else MuJoCoSheet()
        self._rng = np.random.default_rng(seed)
        self._jitter = float(jitter)
        self._n_tiles = array.rows * array.cols
        width = array.tile.effector_width
        self._rest_spacing = width + array.material_length
        neutral = np.broadcast_to(np.asarray(NEUTRAL_POSE), (array.rows, array.cols, 3))
        rest_array = array.model_copy(update={"spacing": self._rest_spacing})
        rest_corners = plate_corners_array(neutral, rest_array).reshape(-1, 4, 3)
        self._rest_centre, _ = plate_frames(rest_corners)
        self._mesh = FlexGrid(array, self.sheet, self._rest_spacing, float(self._rest_centre[0, 2]))
        self.contacts = ContactCounter()
        self._build(density, object_slots)
        self._face_kind = _rest_face_kind(
            self._mesh, self._rest_spacing, width, (array.rows, array.cols)
        )
        self._t = 0.0
        self._t_pose = 0.0
        self._stepped_since_pose = False
        self._settle(neutral, poses)

    # -- model ------------------------------------------------------------------

    def _build(self, density: float, slots: int) -> None:
        model, data, ix = compile_surface(
            self.array, self.sheet, self._mesh, self._rest_centre, density, slots
        )
        self._model, self._data = model, data
        self._plate_qadr, self._plate_dadr = ix.plate_qadr, ix.plate_dadr
        self._plate_body, self._plate_geom = ix.plate_body, ix.plate_geom
        self._floor = ix.floor
        self._objects = MjObjects(model, data, ix, slots)
        self._free_verts, self._free_qadr = ix.free_verts, ix.free_qadr
        self._edge_plate, self._edge_qadr, self._edge_dadr = (
            ix.edge_plate,
            ix.edge_qadr,
            ix.edge_dadr,
        )
        self._edge_local, self._edge_rest = ix.edge_local, ix.edge_rest
        self._tris, self._vert_dadr = ix.tris, ix.vert_dadr

    # -- plate driving ----------------------------------------------------------

    def _targets(self, poses: FloatArray) -> FloatArray:
        """Plate joint coordinates (tiles, 6): slides in m from the rest layout, hinges rad."""
        corners = plate_corners_array(poses, self.array).reshape(-1, 4, 3)
        centre, rot = plate_frames(corners)
        out = np.empty((self._n_tiles, 6))
        out[:, :3] = (centre - self._rest_centre) * MM
        out[:, 3:] = rotation_xyz(rot)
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
        rot = rotation_from_xyz(q[:, 3:])[self._edge_plate]
        origin = self._rest_centre[self._edge_plate] * MM + q[self._edge_plate, :3]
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
        disp = (out - verts) * MM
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
        carried: list[tuple[MjObject, int, FloatArray, FloatArray]] = []
        if duration == 0.0:
            for obj in self._objects.ordered():
                plate = self._objects.plate_under(obj)
                if plate is not None:
                    rot = d.xmat[plate].reshape(3, 3).copy()
                    carried.append((obj, plate, d.xpos[plate].copy(), rot))
        self._command(self._targets(new), duration)
        if duration == 0.0:
            mujoco.mj_kinematics(self._model, d)
            for obj, plate, old_pos, old_rot in carried:
                self._objects.carry(obj, old_pos, old_rot, plate)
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
        several = len(self._objects.placed) > 1
        while d.time + half <= end:
            self._apply_plates()
            self._objects.update_friction()
            mujoco.mj_step(m, d)
            if several:
                self.contacts.update(d.time - self._time0, self._objects.touching_pairs())
        self._stepped_since_pose = True

    def place_object(
        self,
        kind: ObjectKind | str,
        x: float,
        y: float,
        *,
        spec: ObjectSpec | None = None,
        object_id: ObjectId = DEFAULT_OBJECT,
        height: float = 0.0,
        velocity: npt.ArrayLike | None = None,
    ) -> ObjectState:
        spec = spec if spec is not None else object_spec(kind)
        x, y = placement_point(x, y, rng=self._rng, jitter=self._jitter)
        v0 = initial_motion(x, y, height, velocity)
        z = float(self.height_at(x, y))
        if math.isnan(z):
            raise PlacementError(x, y, "no surface there (outside the array outline)")
        # Resting on the local surface: its base along the surface normal (from
        # the slope over its footprint), a hair above so the soft contacts
        # settle it within a few steps instead of pushing it out.
        n = self._normal_at(x, y, spec.footprint_radius)
        centre = np.array([x, y, z]) + n * (spec.contact_height + 0.05)
        centre[2] += height
        quat = np.zeros(4)
        axis = np.cross([0.0, 0.0, 1.0], n)
        sin_a = float(np.linalg.norm(axis))
        if sin_a > 1e-12:
            angle = math.atan2(sin_a, float(n[2]))
            mujoco.mju_axisAngle2Quat(quat, axis / sin_a, angle)
        else:
            quat[0] = 1.0
        try:
            self._objects.place(int(object_id), spec, centre, quat, v0)
        except NoFreeSlotError as exc:
            raise PlacementError(x, y, str(exc)) from None
        self.contacts.forget(int(object_id))
        mujoco.mj_forward(self._model, self._data)
        return self._state(self._placed(object_id))

    def object_state(self, object_id: ObjectId = DEFAULT_OBJECT) -> ObjectState:
        return self._state(self._placed(object_id))

    def _state(self, obj: MjObject) -> ObjectState:
        d = self._data
        pos = d.xpos[obj.body] / MM
        vel6 = np.zeros(6)
        mujoco.mj_objectVelocity(self._model, d, mujoco.mjtObj.mjOBJ_BODY, obj.body, vel6, 0)
        contacts = self._objects.contacts(obj)
        in_contact = bool(contacts)
        if obj.on_array:
            touching_floor = any(other == self._floor for other, _ in contacts)
            over = not math.isnan(float(self.height_at(pos[0], pos[1])))
            if touching_floor or not over:
                obj.on_array = False
        return ObjectState(
            kind=obj.spec.kind,
            time=self._t,
            position=pos.copy(),
            velocity=vel6[3:] / MM,
            in_contact=in_contact,
            on_array=obj.on_array,
            sticking=in_contact and obj.sticking,
            object_id=obj.object_id,
        )

    def remove_object(self, object_id: ObjectId = DEFAULT_OBJECT) -> ObjectState:
        last = self._state(self._placed(object_id))
        self._objects.remove(object_id)
        self.contacts.forget(object_id)
        mujoco.mj_forward(self._model, self._data)
        return last

    def object_ids(self) -> tuple[ObjectId, ...]:
        return tuple(sorted(self._objects.placed))

    def _placed(self, object_id: ObjectId) -> MjObject:
        obj = self._objects.placed.get(object_id)
        if obj is None:
            raise NoObjectError(object_id, self.object_ids())
        return obj

    def sheet_mesh(self) -> SheetMesh:
        """The plate tops (two triangles each) and the flex's top surface; faces
        labelled by where they lie in the rest layout (plate, strip, centre) and
        PVC on plates and strips (the default region layout of
        :mod:`sim.physics.sheet_params`; this model does not simulate it)."""
        tri = self._surface_triangles()
        n_plate = 2 * self._n_tiles
        kind = np.concatenate([np.zeros(n_plate, dtype=np.int8), self._face_kind])
        return SheetMesh(
            time=self._t,
            vertices=tri.reshape(-1, 3),
            faces=np.arange(3 * len(tri), dtype=np.intp).reshape(-1, 3),
            kind=kind,
            pvc=kind != PieceKind.CENTRE,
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
            out[lo : lo + 256] = top_of_triangles(tri, p)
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
        verts = d.flexvert_xpos.reshape(-1, 3) / MM
        sheet = verts[self._tris].copy()
        sheet[..., 2] += self.sheet.radius
        corners = np.empty((self._n_tiles, 4, 3))
        w = self.array.tile.effector_width / 2.0
        local = np.array([[w, w, 0.0], [-w, w, 0.0], [-w, -w, 0.0], [w, -w, 0.0]])
        for k, b in enumerate(self._plate_body):
            rot = d.xmat[b].reshape(3, 3)
            corners[k] = d.xpos[b] / MM + local @ rot.T
        plates = np.concatenate([corners[:, [0, 1, 2]], corners[:, [0, 2, 3]]], axis=0)
        out: FloatArray = np.concatenate([plates, sheet], axis=0)
        return out


def _rest_face_kind(
    grid: FlexGrid, rest_spacing: float, width: float, shape: tuple[int, int]
) -> npt.NDArray[np.int8]:
    """Per sheet triangle, the :class:`PieceKind` of where its centroid lies in
    the rest layout: strip (in one gap) or centre (in a gap both ways)."""
    centroid = grid.verts[grid.tris].mean(axis=1)
    gaps = np.zeros(len(centroid), dtype=np.int8)
    for axis, n in ((0, shape[1]), (1, shape[0])):
        start = -(n - 1) / 2 * rest_spacing - width / 2
        local = np.remainder(centroid[:, axis] - start, rest_spacing)
        gaps += (local > width).astype(np.int8)
    out: npt.NDArray[np.int8] = np.where(gaps >= 2, PieceKind.CENTRE, PieceKind.STRIP).astype(
        np.int8
    )
    return out
