"""The default physics backend: a numpy-only 2.5D surface with point-mass objects.

Theory of operation
-------------------
The surface (:mod:`sim.physics.surface`) is rebuilt on every
:meth:`Surface25D.set_plate_poses`. The object is a point mass at its centroid,
``contact_height`` above the (footprint-averaged) surface. Each step it is
in one of three conditions:

* **in contact** — the relative velocity ``v_rel`` (object minus the surface
  material under it) lies in the tangent plane. Working in the frame of the
  contact point, which accelerates with ``a_s``, the tangential pull per unit
  mass is ``f = P_t(g − a_s)`` and the normal load is ``g_n = g·n_z + n·a_s``
  (g = (0, 0, −9810) mm/s²). A sphere rolls: ``a_rel = 5/7·f`` (while the
  needed friction 2/7·|f| stays below μ_s·g_n, else it skids). A slider
  sticks while |f| ≤ μ_s·g_n and otherwise slides with ``a_rel = f − μ_k·g_n·v̂``;
  friction that would reverse the sliding within a step stops it instead.
  ``g_n < 0`` (surface dropping faster than free fall) launches the object.
* **airborne** — ballistic; it lands (inelastically in the normal direction)
  when it reaches the surface.
* **off the array** — its centroid has left the outline of the surface; it
  falls to the floor (z = contact height) and stays there, ``on_array`` False.

Plate motion: each pose update moves the material point under the object from
its old to its new position (same piece and piece parameters); an object in
contact is carried by that displacement, so a sticking object rides exactly
with the plate. The surface velocity ``v_s`` is that displacement over the
time since the previous update, and ``a_s`` the change of ``v_s`` over the same
time, low-passed (``accel_tau``, default 5 ms: a 10 Hz vibration keeps 95 % of
its amplitude) and held until the next update. Two updates with no step between them are a
teleport (no velocity). The rotation of the contact frame (Coriolis and
centrifugal terms) is neglected.

Slope and support: the surface is sampled at the centroid's plan position and
at ±``footprint_radius`` along x and y; the slope is the central difference
over the footprint (one-sided at the array's edge) and the support height the
mean of the four footprint samples, so a crease is felt as a rounded ridge.
The centroid sits ``contact_height`` above the support, measured vertically:
the offset along the normal would raise a sphere's centre by r·(1/cos θ − 1)
(1.2 mm at 0.3 rad), but with a footprint-averaged slope it also made the
centroid climb while rolling down into a crease. Where the surface curves, the
velocity is turned into the new tangent plane keeping its speed (the normal
force does no work); together these keep an ideal sphere's energy within ~6 %
over seconds of swinging through a sag (a bare projection lost ~20 %). That
local patch is reused as a plane while the object stays within
``patch_radius`` of where it was sampled and the poses are unchanged.

Cost: a step that reuses the patch is a few dozen float operations; a patch
refresh is five point queries; a pose update rebuilds the surface lazily (one
kinematics call and one warm-started catenary solve for the block of cells
around the object, see :class:`SurfaceGeometry`) and is the expensive part —
feed poses at 100–200 Hz under a 1 kHz step (``bench/physics.py`` measures it).
Poses should be the motor model's true state: the acceleration estimate is a
second difference, so measurement-sized jitter at 1 kHz needs the low-pass.

Several objects: each is a :class:`~sim.physics.point_mass.Body` with its own
surface velocity estimate and support patch; a step moves every object (in
ascending id order), then resolves object–object contacts
(:mod:`sim.physics.contacts`). One object costs what it did before.

Determinism: the only randomness is the optional placement ``jitter``, drawn
from ``numpy.random.default_rng(seed)`` in placement order.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from sim.physics.base import (
    StepError,
)
from sim.physics.contacts import ContactCounter, resolve_contacts
from sim.physics.layout import PieceKind
from sim.physics.meshes import SheetMesh, grid_faces
from sim.physics.point_mass import (
    Body,
    Vec,
    add,
    footprint_slope,
    normal_from_slope,
    scale,
    step_airborne,
    step_contact,
    step_fallen,
    sub,
)
from sim.physics.point_mass_surface import PointMassSurface
from sim.physics.surface import SurfaceGeometry, SurfacePoint
from tilenet.aliases import NEUTRAL_POSE
from tilenet.geometry import ArrayGeometry

__all__ = ["GRAVITY", "NEUTRAL_POSE", "Surface25D"]

FloatArray = npt.NDArray[np.float64]

#: Standard gravity, mm/s².
GRAVITY = 9810.0
#: Faces per side of each strip and centre piece in :meth:`Surface25D.sheet_mesh`.
MESH_CELLS = 8


class Surface25D(PointMassSurface):
    """2.5D height-field surface with rolling or sliding point-mass objects.

    ``poses`` (default: every tile at :data:`NEUTRAL_POSE`) as for
    :meth:`set_plate_poses`; ``seed`` feeds the placement jitter (``jitter``,
    standard deviation in mm, default 0: exact placement); ``gravity`` mm/s²;
    ``patch_radius`` mm (see module docstring); ``accel_tau`` s, the time
    constant of the low-pass on the surface acceleration estimate (0: none).
    """

    def __init__(
        self,
        array: ArrayGeometry,
        *,
        poses: npt.ArrayLike | None = None,
        seed: int = 0,
        jitter: float = 0.0,
        gravity: float = GRAVITY,
        patch_radius: float = 0.5,
        accel_tau: float = 0.005,
    ) -> None:
        self.array = array
        self.contacts = ContactCounter()
        self._accel_tau = float(accel_tau)
        self._rng = np.random.default_rng(seed)
        self._jitter = float(jitter)
        self._g = float(gravity)
        self._patch_radius = float(patch_radius)
        self._t = 0.0
        if poses is None:
            poses = np.broadcast_to(np.asarray(NEUTRAL_POSE), (array.rows, array.cols, 3))
        self._poses = self._check_poses(poses)
        self._geom = SurfaceGeometry(array, self._poses)
        self._t_pose = 0.0
        self._init_objects()

    # -- interface --------------------------------------------------------------

    @property
    def surface(self) -> SurfaceGeometry:
        """The surface for the current poses."""
        return self._geom

    def set_plate_poses(self, poses: npt.ArrayLike) -> None:
        new_poses = self._check_poses(poses)
        if np.array_equal(new_poses, self._poses):
            new_geom = self._geom
        else:
            new_geom = SurfaceGeometry(self.array, new_poses, previous=self._geom)
        elapsed = self._t - self._t_pose
        for body in self._order:
            if body.on_array:
                self._carry(body, new_geom, elapsed)
            if new_geom is not self._geom:
                body.patch = None
        self._poses, self._geom = new_poses, new_geom
        self._t_pose = self._t

    def _carry(self, body: Body, new_geom: SurfaceGeometry, elapsed: float) -> None:
        """Move ``body``'s surface estimates (and the body, if in contact) with
        the material point under it from the current surface to ``new_geom``."""
        where = self._geom.locate_point(body.pos[0], body.pos[1])
        if where is None:
            return
        old = self._geom.material_point_at(*where)
        new = new_geom.material_point_at(*where)
        move = sub(new, old)
        if elapsed > 0:
            v_s = scale(move, 1.0 / elapsed)
            a_raw = scale(sub(v_s, body.v_s), 1.0 / elapsed)
            # First-order low-pass: a second difference of poses
            # amplifies any jitter in them by 1/elapsed².
            k = 1.0 - math.exp(-elapsed / self._accel_tau) if self._accel_tau > 0 else 1.0
            body.a_s = add(body.a_s, scale(sub(a_raw, body.a_s), k))
            body.v_s = v_s
        else:
            body.v_s = body.a_s = (0.0, 0.0, 0.0)
        if body.contact:
            body.pos = add(body.pos, move)

    def height_at(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        return self._geom.heights(x, y)

    def locate(self, x: npt.ArrayLike, y: npt.ArrayLike) -> SurfacePoint:
        """The surface piece under plan-view points (see :class:`SurfaceGeometry`)."""
        return self._geom.locate(x, y)

    def sheet_mesh(self) -> SheetMesh:
        """Every piece as a grid of (s, t) samples: plates 1×1 cells (they are
        planar), strips and centres :data:`MESH_CELLS` × :data:`MESH_CELLS`.
        Faces are labelled PVC on plates and strips (the default region layout of
        :mod:`sim.physics.sheet_params`); this model ignores the difference."""
        lay = self._geom.layout
        pieces, ss, tt, faces, kinds = [], [], [], [], []
        offset = 0
        for pid in range(lay.n_piece):
            kind = lay.kind_list[pid]
            n = 1 if kind == PieceKind.PLATE else MESH_CELLS
            s, t = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
            pieces.append(np.full(s.size, pid, dtype=np.intp))
            ss.append(s.ravel())
            tt.append(t.ravel())
            f = grid_faces(n + 1, n + 1, offset)
            q = self._geom.quads[pid]
            e, g = q[1] - q[0], q[2] - q[0]
            if e[0] * g[1] - e[1] * g[0] < 0:  # (s, t) runs clockwise here
                f = f[:, ::-1]
            faces.append(f)
            kinds.append(np.full(len(f), kind, dtype=np.int8))
            offset += s.size
        where = SurfacePoint(np.concatenate(pieces), np.concatenate(ss), np.concatenate(tt))
        kind_arr = np.concatenate(kinds)
        return SheetMesh(
            time=self._t,
            vertices=self._geom.material_point(where),
            faces=np.concatenate(faces),
            kind=kind_arr,
            pvc=kind_arr != PieceKind.CENTRE,
        )

    def step(self, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise StepError(dt)
        support, g = self._support_or_none, self._g
        for body in self._order:
            if not body.on_array:
                step_fallen(body, dt, g)
            elif body.contact:
                step_contact(body, dt, g, support)
            else:
                step_airborne(body, dt, g, support)
        self._t += dt
        if len(self._order) > 1:
            resolve_contacts(self._order, self.contacts, self._t)

    # -- surface sampling -------------------------------------------------------

    def _placement_support(self, body: Body, x: float, y: float) -> tuple[float, Vec] | None:
        if self._geom.locate_point(x, y) is None:
            return None
        return self._support_or_none(body, x, y)

    def _support_or_none(self, body: Body, x: float, y: float) -> tuple[float, Vec] | None:
        """Support height (mm) and upward unit normal under ``body``'s centroid
        at (x, y), or None if that point is off the array."""
        patch = body.patch
        if patch is not None:
            px, py, pz, gx, gy = patch
            dx, dy = x - px, y - py
            if dx * dx + dy * dy <= self._patch_radius**2:
                return pz + gx * dx + gy * dy, normal_from_slope(gx, gy)
        rho = body.spec.footprint_radius
        height = self._geom.height_point
        hints = body.hints
        hc, hints[0] = height(x, y, hints[0])
        if math.isnan(hc):
            return None
        he, hints[1] = height(x + rho, y, hints[1])
        hw, hints[2] = height(x - rho, y, hints[2])
        hn, hints[3] = height(x, y + rho, hints[3])
        hs, hints[4] = height(x, y - rho, hints[4])
        gx = footprint_slope(hc, he, hw, rho)
        gy = footprint_slope(hc, hn, hs, rho)
        ring = [h for h in (he, hw, hn, hs) if not math.isnan(h)]
        z = sum(ring) / len(ring) if ring else hc
        body.patch = (x, y, z, gx, gy)
        return z, normal_from_slope(gx, gy)
