"""The deformable-sheet backend: rubber and PVC that sag, dimple and ring under point masses.

Theory of operation
-------------------
The sheet (:mod:`sim.physics.sheet_grid`, stepped by
:mod:`sim.physics.sheet_solver`) is one grid of material over the whole
array, bonded to the plates and free in the gaps, with the physical
parameters of :mod:`sim.physics.sheet_params`. It starts from the 2.5D
model's inextensible shape for the initial poses and is relaxed (velocities
damped) for ``settle`` s before time 0 to its static equilibrium.

Plates: :meth:`DeformableSurface.set_plate_poses` gives every plate a new
target; the bonded nodes move there at constant speed over the time since
the previous update (a 100 Hz pose stream is followed with a 10 ms lag),
or at once if no time passed (a teleport).

Objects are the point masses of :mod:`sim.physics.point_mass` (the 2.5D
model's rolling and stick/slip dynamics) on the sheet's surface, coupled both
ways, in this order each step:

1. every object moves over the surface as it is at the start of the step
   (support height and normal from five footprint samples, as in 2.5D);
   friction is the object's own μ on PVC and the sheet's rubber μ on bare
   rubber, by the cell under its centroid;
2. while in contact an object's mass is lumped onto the nodes under its
   footprint (bilinear weights of its four ring samples), so the sheet
   carries its weight and inertia — the dimple — and gets the force
   −m·a_rel of its sliding relative to the sheet (Newton's third law for
   the friction). A rolling ball resists the sheet's tangential motion with
   only 2/7 of its mass (the rest goes into spinning it), so 2/7·m is lumped
   and the rest of its force, m·(g − a_s) − m·a_rel − 2/7·m·(g − a_s), is
   applied as a load: lumping all of m and correcting with +5/7·m·a_s (the
   surface acceleration the ball felt, low-passed and a step old) fed the
   sheet's motion back with a delay and pumped energy into it (a resting
   ball on a η = 0.02 strip shook itself off within a second); the delayed
   part left now adds inertia, which damps. A landing object hands its
   normal momentum to those nodes (a perfectly inelastic impact; bounces
   come back from the sheet's elasticity); an object the sheet accelerates
   away from faster than gravity launches;
3. the sheet steps in XPBD substeps;
4. objects in contact are carried by the displacement of the material point
   under them; the surface velocity and (low-passed) acceleration they feel
   come from that displacement, as in 2.5D;
5. object–object contacts (:mod:`sim.physics.contacts`).

Locating a plan point on the sheet: inverse bilinear over the cells near
the object's last cell, or over all cells (the highest sheet point wins where
the sheet folds over itself).

Not modelled: the sheet's thickness in the surface height (the mid-surface
is the surface, as in 2.5D), in-plane friction of the sheet on the floor
(floor contact sticks), tearing, the adhesive's own compliance, and
objects' rotation (the point-mass model).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from sim.physics import sheet_bodies, sheet_rows
from sim.physics.base import (
    ObjectId,
    StepError,
)
from sim.physics.contacts import ContactCounter, resolve_contacts
from sim.physics.meshes import SheetMesh, grid_faces
from sim.physics.model25d import GRAVITY, NEUTRAL_POSE
from sim.physics.objects import ObjectSpec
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
from sim.physics.sheet_grid import SheetGrid
from sim.physics.sheet_kernels import AVAILABLE as COMPILED_AVAILABLE
from sim.physics.sheet_locate import SheetLocator
from sim.physics.sheet_params import SheetMaterial, SheetNumerics
from sim.physics.sheet_solver import SheetState, advance
from sim.physics.surface import SurfaceGeometry
from tilenet.geometry import ArrayGeometry

__all__ = ["DeformableSurface"]

FloatArray = npt.NDArray[np.float64]
#: Time constant of the velocity damping while the sheet settles before time 0, s,
#: applied every ``_SETTLE_CHUNK`` s (dynamic relaxation: finds the static shape).
_SETTLE_TAU = 0.02
_SETTLE_CHUNK = 0.002
_SW, _SE, _NW, _NE = 2, 3, 1, 0  # tilenet.kinematics.CORNER_NAMES order


class DeformableSurface(PointMassSurface):
    """Deformable rubber-and-PVC sheet with point-mass objects (see the module docstring).

    ``poses`` (default neutral), ``seed``, ``jitter`` (mm) as for
    :class:`~sim.physics.Surface25D`; ``material`` and ``numerics`` the
    sheet's physical and numerical parameters; ``gravity`` mm/s²;
    ``compiled``: step the sheet with the numba kernel (default: when the
    ``[fast]`` extra is installed) or with numpy (same arithmetic, ~30× slower).
    """

    def __init__(
        self,
        array: ArrayGeometry,
        *,
        poses: npt.ArrayLike | None = None,
        seed: int = 0,
        jitter: float = 0.0,
        material: SheetMaterial | None = None,
        numerics: SheetNumerics | None = None,
        gravity: float = GRAVITY,
        compiled: bool | None = None,
    ) -> None:
        if compiled and not COMPILED_AVAILABLE:
            raise ValueError("compiled=True needs numba: pip install 'tilenet[fast]'")
        self._compiled = COMPILED_AVAILABLE if compiled is None else compiled
        self.array = array
        self.contacts = ContactCounter()
        self.material = material if material is not None else SheetMaterial()
        self.numerics = numerics if numerics is not None else SheetNumerics()
        self._rng = np.random.default_rng(seed)
        self._jitter = float(jitter)
        self._g = float(gravity)
        self.grid = SheetGrid(array, self.material, self.numerics)
        self._cell_pvc_flat = np.ascontiguousarray(self.grid.cell_pvc.ravel())
        self._node_mass_flat = np.ascontiguousarray(self.grid.mass.ravel())
        #: The substep used, s: the numerics' or the bending's stability limit.
        self.substep = min(self.numerics.substep, self.grid.stable_substep())
        if poses is None:
            poses = np.broadcast_to(np.asarray(NEUTRAL_POSE), (array.rows, array.cols, 3))
        self._poses = self._check_poses(poses)
        bonded = self._bonded_positions(self._poses)
        x0 = self._initial_shape(bonded)
        self.state = SheetState(self.grid, x0, self._g, self.numerics.floor)
        self._where = SheetLocator(self.grid, self.state, self._compiled)
        self._bonded_from = self._bonded_to = bonded
        self._ramp_t0, self._ramp_len = 0.0, 0.0
        self._t = 0.0
        self._t_pose = 0.0
        self._stepped = False
        self._init_objects()
        self._specs: dict[ObjectId, tuple[ObjectSpec, ObjectSpec]] = {}  # on PVC, on rubber
        # Per body, the sheet cells and (s, t) of its last support samples.
        self._samples: dict[ObjectId, tuple[npt.NDArray[np.intp], FloatArray, FloatArray]] = {}
        self.relax(self.numerics.settle)

    # -- sheet set-up -------------------------------------------------------------

    def _bonded_positions(self, poses: FloatArray) -> FloatArray:
        """Where the plates put the bonded nodes, (N_bonded, 3) mm (flat order)."""
        corners = SurfaceGeometry(self.array, poses).corners.reshape(-1, 4, 3)
        tile = self.grid.tile.ravel()
        on = tile >= 0
        w = self.array.tile.effector_width
        local = self.grid.local.reshape(-1, 2)[on]
        s = (local[:, 0] + w / 2) / w
        t = (local[:, 1] + w / 2) / w
        q = corners[tile[on]]
        out: FloatArray = (1 - t)[:, None] * (
            (1 - s)[:, None] * q[:, _SW] + s[:, None] * q[:, _SE]
        ) + t[:, None] * ((1 - s)[:, None] * q[:, _NW] + s[:, None] * q[:, _NE])
        return out

    def _initial_shape(self, bonded: FloatArray) -> FloatArray:
        """First guess of every node's position: bonded nodes on their plates,
        free ones on the straight line/patch between the plate edges, lowered to
        the 2.5D model's inextensible sag (the settle removes the rest)."""
        g = self.grid
        x = np.zeros((g.nv * g.nu, 3))
        x[~g.free] = bonded
        grid = x.reshape(g.nv, g.nu, 3)
        on = (~g.free).reshape(g.nv, g.nu)
        # Interpolate free nodes between known ones, along u then v, twice.
        for _ in range(2):
            for axis in (1, 0):
                grid[:], on = _fill_between(grid, on, axis)
        geom25 = SurfaceGeometry(self.array, self._poses)
        z = geom25.heights(grid[..., 0], grid[..., 1])
        free = g.free.reshape(g.nv, g.nu)
        grid[..., 2] = np.where(free & np.isfinite(z), np.minimum(grid[..., 2], z), grid[..., 2])
        return x

    def relax(self, duration: float) -> None:
        """Let the sheet come to rest (velocities damped every 2 ms with a 20 ms
        time constant: dynamic relaxation) for ``duration`` s of sheet time,
        poses and external loads held; simulated time does not advance. The
        constructor relaxes for ``numerics.settle`` s; call it again after
        changing :attr:`SheetState.external` to find the new static shape."""
        h = self.substep
        keep = math.exp(-_SETTLE_CHUNK / _SETTLE_TAU)
        n = max(1, round(_SETTLE_CHUNK / h))
        ones = np.ones(n)
        for _ in range(round(duration / (n * h))):
            advance(self.state, h, self._bonded_to, self._bonded_to, ones, compiled=self._compiled)
            self.state.v *= keep
        self.state.v[:] = 0.0

    # -- interface ----------------------------------------------------------------

    def set_plate_poses(self, poses: npt.ArrayLike) -> None:
        new = self._check_poses(poses)
        if np.array_equal(new, self._poses):
            return
        elapsed = self._t - self._t_pose
        self._bonded_from = self._bonded_at(self._t)
        self._bonded_to = self._bonded_positions(new)
        self._ramp_t0 = self._t
        self._ramp_len = elapsed if self._stepped and elapsed > 0 else 0.0
        if self._ramp_len == 0.0:
            self.state.x[~self.grid.free] = self._bonded_to
        self._poses = new
        self._t_pose = self._t
        self._stepped = False

    def _bonded_at(self, t: float) -> FloatArray:
        if self._ramp_len <= 0.0:
            return self._bonded_to
        f = min(max((t - self._ramp_t0) / self._ramp_len, 0.0), 1.0)
        out: FloatArray = self._bonded_from + f * (self._bonded_to - self._bonded_from)
        return out

    def _placement_support(self, body: Body, x: float, y: float) -> tuple[float, Vec] | None:
        return self._support(body, x, y)

    def _admit(self, body: Body) -> None:
        rubber = replace(
            body.spec,
            mu_static=self.material.mu_rubber_static,
            mu_kinetic=self.material.mu_rubber_kinetic,
        )
        self._specs[body.object_id] = (body.spec, rubber)

    def _discard(self, object_id: ObjectId) -> None:
        del self._specs[object_id]
        self._samples.pop(object_id, None)

    def height_at(self, x: npt.ArrayLike, y: npt.ArrayLike) -> FloatArray:
        xa, ya = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
        pts = np.stack([xa.ravel(), ya.ravel()], -1)
        out = np.full(len(pts), np.nan)
        for lo in range(0, len(pts), 64):
            cell, s, t = self._where.locate_all(pts[lo : lo + 64])
            ok = cell >= 0
            out[lo : lo + 64][ok] = self._where.material_points(cell[ok], s[ok], t[ok])[:, 2]
        return out.reshape(xa.shape)

    def plate_loads(self) -> FloatArray:
        """What the sheet did to each plate over the last step (the mean over its
        substeps), (rows, cols, 6): the force (N, array frame) the sheet, the
        objects on it and its bonded weight put on the plate, then the moment
        (N·m) of those forces about the plate's top-face centre. Exact to the
        constraint forces of the projection: at rest the forces sum to the
        sheet's and the objects' weight."""
        g, st = self.grid, self.state
        rows, cols = self.array.rows, self.array.cols
        out = np.zeros((rows, cols, 6))
        tile = g.tile.ravel()
        for t in range(rows * cols):
            on = tile == t
            f = st.reaction[on]  # kg·mm/s² = mN
            x = st.x[on]
            arm = x - x.mean(axis=0)
            out[t // cols, t % cols, :3] = f.sum(axis=0) * 1e-3
            out[t // cols, t % cols, 3:] = np.cross(arm, f).sum(axis=0) * 1e-6  # mN·mm → N·m
        return out

    def sheet_mesh(self) -> SheetMesh:
        """The sheet's own grid: its nodes and two triangles per cell, labelled
        by the cell's region and film."""
        g = self.grid
        return SheetMesh(
            time=self._t,
            vertices=self.state.x.copy(),
            faces=grid_faces(g.nv, g.nu),
            kind=np.tile(g.cell_kind.ravel(), 2),
            pvc=np.tile(g.cell_pvc.ravel(), 2),
        )

    def step(self, dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise StepError(dt)
        fast = self._compiled and sheet_bodies.AVAILABLE and bool(self._order)
        if fast:
            packed = sheet_rows.pack(self._order, self._specs)
            self._step_bodies_compiled(packed, dt)
        else:
            anchors = self._step_bodies(dt)
        n = max(1, math.ceil(dt / self.substep - 1e-9))
        h = dt / n
        ends = self._t + h * np.arange(1, n + 1)
        if self._ramp_len > 0:
            fractions = np.clip((ends - self._ramp_t0) / self._ramp_len, 0.0, 1.0)
        else:
            fractions = np.ones(n)
        advance(
            self.state, h, self._bonded_from, self._bonded_to, fractions, compiled=self._compiled
        )
        self.state.extra_mass[:] = 0.0
        self.state.load[:] = 0.0
        self._t += dt
        self._stepped = True
        if fast:
            fs, ints, _, anchor_rows = packed
            sheet_bodies.carry_bodies(
                self.state.x, self.grid.nu, fs, ints, anchor_rows, dt, self.numerics.accel_tau
            )
            sheet_rows.unpack(self._order, self._specs, fs, ints)
        else:
            self._carry_bodies(anchors, dt)
        if len(self._order) > 1:
            resolve_contacts(self._order, self.contacts, self._t)

    # -- objects on the sheet: the compiled path (sim.physics.sheet_bodies) -------

    def _step_bodies_compiled(self, packed: sheet_rows.Packed, dt: float) -> None:
        g, st = self.grid, self.state
        fs, ints, sp, anchors = packed
        sheet_bodies.step_bodies(
            st.x,
            st.v,
            g.nv,
            g.nu,
            self._cell_pvc_flat,
            self._node_mass_flat,
            g.free,
            st.extra_mass,
            st.load,
            fs,
            ints,
            sp,
            dt,
            self._g,
            anchors,
        )

    # -- objects on the sheet -----------------------------------------------------

    def _step_bodies(self, dt: float) -> dict[int, tuple[int, float, float, FloatArray]]:
        """Move every object over the sheet as it is now; lump the ones in
        contact onto it. Returns, per body in contact, the material point under
        it (cell, s, t, position) to carry it by after the sheet has moved."""
        anchors: dict[int, tuple[int, float, float, FloatArray]] = {}
        support, g = self._support, self._g
        for body in self._order:
            if not body.on_array:
                step_fallen(body, dt, g)
                continue
            self._choose_friction(body)
            was_contact, vel_before = body.contact, body.vel
            v_abs_before = body.absolute_velocity()
            if body.contact:
                step_contact(body, dt, g, support)
            else:
                step_airborne(body, dt, g, support)
            if not (body.on_array and body.contact):
                continue
            # The support's samples at the body's new place (centre, then ring).
            cells, ss, ts = self._samples[body.object_id]
            if cells[0] < 0:
                continue
            cell, s, t = int(cells[0]), float(ss[0]), float(ts[0])
            anchors[body.object_id] = (cell, s, t, self._where.point(cell, s, t))
            if was_contact:
                a_rel = scale(sub(body.vel, vel_before), 1.0 / dt)
                self._lump(body, a_rel, None)
            else:
                self._lump(body, (0.0, 0.0, 0.0), sub(v_abs_before, body.v_s))
        return anchors

    def _choose_friction(self, body: Body) -> None:
        """The object's μ on the region under its centroid (PVC or bare rubber)."""
        on_pvc, on_rubber = self._specs[body.object_id]
        cell = body.hints[0]
        if cell >= 0:
            pvc = bool(self.grid.cell_pvc.ravel()[cell])
            body.spec = on_pvc if pvc else on_rubber

    def _lump(self, body: Body, a_rel: Vec, landing: Vec | None) -> None:
        """Put ``body``'s mass (and the reaction of its relative motion) on the
        nodes under its footprint; a ``landing`` velocity (mm/s, relative to the
        sheet) hands its normal momentum to them."""
        cells, ss, ts = self._samples[body.object_id]
        cell, s, t = cells[1:], ss[1:], ts[1:]
        ok = cell >= 0
        if not ok.any():
            cell, s, t = cells[:1], ss[:1], ts[:1]
            ok = cell >= 0
        nodes, weights = self._where.node_weights(cell[ok], s[ok], t[ok])
        weights = weights / weights.sum()
        m = body.spec.mass
        st = self.state
        if landing is None and body.spec.rolls and not body.sticking:
            # Rolling: the sheet carries 2/7 of the ball's mass as inertia (what a
            # rolling ball resists tangentially) and the rest of its force
            # explicitly (module docstring, step 2).
            a_s = body.a_s
            k = 5.0 / 7.0
            force = (
                k * -a_s[0] - a_rel[0],
                k * -a_s[1] - a_rel[1],
                k * (-self._g - a_s[2]) - a_rel[2],
            )
            np.add.at(st.extra_mass, nodes, 2.0 / 7.0 * m * weights)
            np.add.at(st.load, nodes, m * weights[:, None] * np.asarray(force)[None, :])
            return
        np.add.at(st.extra_mass, nodes, m * weights)
        np.add.at(st.load, nodes, -m * weights[:, None] * np.asarray(a_rel)[None, :])
        if landing is not None:
            nz = body.patch
            n = normal_from_slope(nz[3], nz[4]) if nz is not None else (0.0, 0.0, 1.0)
            vn = landing[0] * n[0] + landing[1] * n[1] + landing[2] * n[2]
            share = m * weights / (self.grid.mass.ravel()[nodes] + m * weights)
            free = self.grid.free[nodes]
            st.v[nodes[free]] += (share[free] * vn)[:, None] * np.asarray(n)[None, :]

    def _carry_bodies(
        self, anchors: dict[int, tuple[int, float, float, FloatArray]], dt: float
    ) -> None:
        tau = self.numerics.accel_tau
        for body in self._order:
            anchor = anchors.get(body.object_id)
            if anchor is None or not (body.on_array and body.contact):
                continue
            cell, s, t, before = anchor
            after = self._where.point(cell, s, t)
            move = (
                float(after[0] - before[0]),
                float(after[1] - before[1]),
                float(after[2] - before[2]),
            )
            v_s = scale(move, 1.0 / dt)
            a_raw = scale(sub(v_s, body.v_s), 1.0 / dt)
            k = 1.0 - math.exp(-dt / tau) if tau > 0 else 1.0
            body.a_s = add(body.a_s, scale(sub(a_raw, body.a_s), k))
            body.v_s = v_s
            body.pos = add(body.pos, move)
            body.patch = None

    def _support(self, body: Body, x: float, y: float) -> tuple[float, Vec] | None:
        """Support height (mm) and upward normal under ``body`` at (x, y) from
        five footprint samples (as :class:`~sim.physics.Surface25D`), None off
        the sheet."""
        rho = body.spec.footprint_radius
        pts = np.array([[x, y], [x + rho, y], [x - rho, y], [x, y + rho], [x, y - rho]])
        cell, s, t, heights = self._where.locate_near(body.hints[0], pts)
        self._samples[body.object_id] = (cell, s, t)
        if cell[0] < 0:
            return None
        hc, he, hw, hn, hs = (float(h) for h in heights)
        gx = footprint_slope(hc, he, hw, rho)
        gy = footprint_slope(hc, hn, hs, rho)
        ring = [v for v in (he, hw, hn, hs) if not math.isnan(v)]
        z = sum(ring) / len(ring) if ring else hc
        body.hints[0] = int(cell[0])
        body.patch = (x, y, z, gx, gy)
        return z, normal_from_slope(gx, gy)


def _fill_between(
    grid: FloatArray, known: npt.NDArray[np.bool_], axis: int
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Linear interpolation of the unknown nodes between known ones along
    ``axis`` (index-linear); returns the grid and the new known mask."""
    out = grid.copy()
    now = known.copy()
    lines = np.moveaxis(out, axis, 1)
    mask = np.moveaxis(known, axis, 1)
    done = np.moveaxis(now, axis, 1)
    idx = np.arange(lines.shape[1])
    for r in range(lines.shape[0]):
        k = np.flatnonzero(mask[r])
        if k.size < 2:
            continue
        inner = ~mask[r]
        for c in range(3):
            line = lines[r, :, c]
            # Between known nodes: linear; beyond them (an overhang): straight
            # on, with the slope of the last two known nodes.
            lo_slope = line[k[1]] - line[k[0]]
            hi_slope = line[k[-1]] - line[k[-2]]
            vals = np.interp(idx, k, line[k])
            vals = np.where(idx < k[0], line[k[0]] + (idx - k[0]) * lo_slope, vals)
            vals = np.where(idx > k[-1], line[k[-1]] + (idx - k[-1]) * hi_slope, vals)
            line[inner] = vals[inner]
        done[r, inner] = True
    return out, now
