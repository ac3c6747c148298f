"""The default physics backend: a numpy-only 2.5D surface with one point-mass object.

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

Determinism: the only randomness is the optional placement ``jitter``, drawn
from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math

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
from sim.physics.surface import SurfaceGeometry, SurfacePoint
from tilenet.geometry import ArrayGeometry

__all__ = ["GRAVITY", "NEUTRAL_POSE", "Surface25D"]

FloatArray = npt.NDArray[np.float64]

#: Standard gravity, mm/s².
GRAVITY = 9810.0
#: The neutral tile pose (δ, φ, r) = (0, 0, 90 mm).
NEUTRAL_POSE = (0.0, 0.0, 90.0)


class Surface25D(SurfacePhysics):
    """2.5D height-field surface with one rolling or sliding object.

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
        # Plain floats on the per-step path: numpy calls on 3-vectors cost
        # more than the arithmetic.
        self._v_s: Vec = (0.0, 0.0, 0.0)
        self._a_s: Vec = (0.0, 0.0, 0.0)
        self._spec: ObjectSpec | None = None
        self._pos: Vec = (0.0, 0.0, 0.0)
        self._vel: Vec = (0.0, 0.0, 0.0)  # relative to the surface in contact, else absolute
        self._contact = False
        self._on_array = False
        self._sticking = False
        self._patch: tuple[float, float, float, float, float] | None = None  # x, y, z, gx, gy
        self._hints = [-1] * 5  # last piece under each footprint sample

    # -- interface --------------------------------------------------------------

    @property
    def time(self) -> float:
        return self._t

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
        if self._spec is not None and self._on_array:
            where = self._geom.locate_point(self._pos[0], self._pos[1])
            if where is not None:
                old = self._geom.material_point_at(*where)
                new = new_geom.material_point_at(*where)
                move = _sub(new, old)
                elapsed = self._t - self._t_pose
                if elapsed > 0:
                    v_s = _scale(move, 1.0 / elapsed)
                    a_raw = _scale(_sub(v_s, self._v_s), 1.0 / elapsed)
                    # First-order low-pass: a second difference of poses
                    # amplifies any jitter in them by 1/elapsed².
                    k = 1.0 - math.exp(-elapsed / self._accel_tau) if self._accel_tau > 0 else 1.0
                    self._a_s = _add(self._a_s, _scale(_sub(a_raw, self._a_s), k))
                    self._v_s = v_s
                else:
                    self._v_s = self._a_s = (0.0, 0.0, 0.0)
                if self._contact:
                    self._pos = _add(self._pos, move)
        if new_geom is not self._geom:
            self._patch = None
        self._poses, self._geom = new_poses, new_geom
        self._t_pose = self._t

    def place_object(
        self, kind: ObjectKind | str, x: float, y: float, *, spec: ObjectSpec | None = None
    ) -> ObjectState:
        spec = spec if spec is not None else object_spec(kind)
        x, y = placement_point(x, y, rng=self._rng, jitter=self._jitter)
        if self._geom.locate_point(x, y) is None:
            raise PlacementError(x, y, "no surface there (outside the array outline)")
        self._spec = spec
        self._vel = (0.0, 0.0, 0.0)
        self._contact, self._on_array, self._sticking = True, True, True
        self._patch = None
        z, _ = self._support(x, y)
        self._pos = (x, y, z + spec.contact_height)
        return self.object_state()

    def object_state(self) -> ObjectState:
        if self._spec is None:
            raise NoObjectError()
        vel = _add(self._vel, self._v_s) if self._contact else self._vel
        return ObjectState(
            kind=self._spec.kind,
            time=self._t,
            position=np.array(self._pos),
            velocity=np.array(vel),
            in_contact=self._contact,
            on_array=self._on_array,
            sticking=self._sticking,
        )

    def height_at(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        return self._geom.heights(x, y)

    def locate(self, x: npt.ArrayLike, y: npt.ArrayLike) -> SurfacePoint:
        """The surface piece under plan-view points (see :class:`SurfaceGeometry`)."""
        return self._geom.locate(x, y)

    def step(self, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise StepError(dt)
        spec = self._spec
        if spec is not None:
            if not self._on_array:
                self._step_fallen(dt, spec)
            elif self._contact:
                self._step_contact(dt, spec)
            else:
                self._step_airborne(dt, spec)
        self._t += dt

    # -- dynamics ---------------------------------------------------------------

    def _step_contact(self, dt: float, spec: ObjectSpec) -> None:
        x, y = self._pos[0], self._pos[1]
        sup = self._support_or_none(x, y)
        if sup is None:
            self._leave_array()
            return
        _, n = sup
        pull = (-self._a_s[0], -self._a_s[1], -self._g - self._a_s[2])
        pull_n = _dot(pull, n)
        g_n = -pull_n
        if g_n < 0.0:
            self._launch()
            return
        f = _sub(pull, _scale(n, pull_n))
        v = _redirect(self._vel, n)
        f_mag = math.sqrt(_dot(f, f))
        speed = math.sqrt(_dot(v, v))
        mu_s, mu_k = spec.mu_static * g_n, spec.mu_kinetic * g_n
        sticking = False
        if spec.rolls and speed == 0.0 and f_mag <= spec.rolling_resistance * g_n:
            v_new = (0.0, 0.0, 0.0)  # resting: the pull does not overcome rolling resistance
            sticking = True
        elif spec.rolls and 2.0 / 7.0 * f_mag <= mu_s:
            v_new = _add(v, _scale(f, 5.0 / 7.0 * dt))
            if spec.rolling_resistance > 0 and speed > 0:
                # Rolling resistance as a torque c·N·r: 5/7 of c·g_n comes off.
                v_new = _decelerate(v_new, v, speed, 5.0 / 7.0 * spec.rolling_resistance * g_n * dt)
        elif speed == 0.0:
            if f_mag <= mu_s:
                v_new = (0.0, 0.0, 0.0)
                sticking = True
            else:
                v_new = _scale(f, (1.0 - mu_k / f_mag) * dt)
        else:
            v_new = _decelerate(_add(v, _scale(f, dt)), v, speed, mu_k * dt)
        self._sticking = sticking
        nx, ny = x + v_new[0] * dt, y + v_new[1] * dt
        sup = self._support_or_none(nx, ny)
        if sup is None:
            self._pos = (nx, ny, self._pos[2])
            self._vel = v_new
            self._leave_array()
            return
        z, n2 = sup
        new_pos = (nx, ny, z + spec.contact_height)
        self._pos = new_pos
        self._vel = _redirect(v_new, n2)

    def _step_airborne(self, dt: float, spec: ObjectSpec) -> None:
        vx, vy, vz = self._vel
        vz -= self._g * dt
        self._vel = (vx, vy, vz)
        self._pos = (self._pos[0] + vx * dt, self._pos[1] + vy * dt, self._pos[2] + vz * dt)
        sup = self._support_or_none(self._pos[0], self._pos[1])
        if sup is None:
            self._leave_array()
            return
        z, n = sup
        rest = z + spec.contact_height
        if self._pos[2] <= rest:
            self._pos = (self._pos[0], self._pos[1], rest)
            v_rel = _sub(self._vel, self._v_s)
            self._vel = _sub(v_rel, _scale(n, _dot(v_rel, n)))
            self._contact = True

    def _step_fallen(self, dt: float, spec: ObjectSpec) -> None:
        floor = spec.contact_height
        if self._pos[2] <= floor:
            self._vel = (0.0, 0.0, 0.0)
            return
        vx, vy, vz = self._vel
        vz -= self._g * dt
        x, y, z = self._pos[0] + vx * dt, self._pos[1] + vy * dt, self._pos[2] + vz * dt
        if z <= floor:
            z, vx, vy, vz = floor, 0.0, 0.0, 0.0
        self._pos, self._vel = (x, y, z), (vx, vy, vz)

    def _launch(self) -> None:
        self._vel = _add(self._vel, self._v_s)
        self._contact = False
        self._sticking = False

    def _leave_array(self) -> None:
        if self._contact:
            self._vel = _add(self._vel, self._v_s)
        self._contact = False
        self._on_array = False
        self._sticking = False

    # -- surface sampling -------------------------------------------------------

    def _support(self, x: float, y: float) -> tuple[float, Vec]:
        sup = self._support_or_none(x, y)
        if sup is None:
            raise PlacementError(x, y, "no surface there (outside the array outline)")
        return sup

    def _support_or_none(self, x: float, y: float) -> tuple[float, Vec] | None:
        """Support height (mm) and upward unit normal under the centroid, or
        None if the centroid is off the array."""
        patch = self._patch
        if patch is not None:
            px, py, pz, gx, gy = patch
            dx, dy = x - px, y - py
            if dx * dx + dy * dy <= self._patch_radius**2:
                return pz + gx * dx + gy * dy, _normal(gx, gy)
        assert self._spec is not None
        rho = self._spec.footprint_radius
        height = self._geom.height_point
        hints = self._hints
        hc, hints[0] = height(x, y, hints[0])
        if math.isnan(hc):
            return None
        he, hints[1] = height(x + rho, y, hints[1])
        hw, hints[2] = height(x - rho, y, hints[2])
        hn, hints[3] = height(x, y + rho, hints[3])
        hs, hints[4] = height(x, y - rho, hints[4])
        gx = _slope(hc, he, hw, rho)
        gy = _slope(hc, hn, hs, rho)
        ring = [h for h in (he, hw, hn, hs) if not math.isnan(h)]
        z = sum(ring) / len(ring) if ring else hc
        self._patch = (x, y, z, gx, gy)
        return z, _normal(gx, gy)


Vec = tuple[float, float, float]


def _add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scale(a: Vec, k: float) -> Vec:
    return (a[0] * k, a[1] * k, a[2] * k)


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _redirect(v: Vec, n: Vec) -> Vec:
    """``v`` turned into the tangent plane of unit normal ``n``, keeping its speed.

    The normal force of a curved surface does no work: it turns the velocity
    but does not shorten it, as a bare projection would (losing ~20 % of a
    rolling sphere's energy per few seconds in a strip's sag)."""
    vn = _dot(v, n)
    t = _sub(v, _scale(n, vn))
    tt = _dot(t, t)
    if tt == 0.0:
        return t
    return _scale(t, math.sqrt((tt + vn * vn) / tt))


def _decelerate(v_new: Vec, v_old: Vec, speed_old: float, dv: float) -> Vec:
    """Take ``dv`` (mm/s) off ``v_new`` opposite the old motion; stop rather than reverse."""
    out = _sub(v_new, _scale(v_old, dv / speed_old))
    if _dot(out, v_old) <= 0.0:
        return (0.0, 0.0, 0.0)
    return out


def _slope(hc: float, hp: float, hm: float, rho: float) -> float:
    """dz/dx from samples at +ρ and −ρ, one-sided where one is off the array."""
    plus, minus = not math.isnan(hp), not math.isnan(hm)
    if plus and minus:
        return (hp - hm) / (2.0 * rho)
    if plus:
        return (hp - hc) / rho
    if minus:
        return (hc - hm) / rho
    return 0.0


def _normal(gx: float, gy: float) -> Vec:
    k = 1.0 / math.sqrt(gx * gx + gy * gy + 1.0)
    return (-gx * k, -gy * k, k)
