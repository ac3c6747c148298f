"""The object bodies of the MuJoCo surface model: slots, placing, friction switching, contacts.

The model holds ``slots`` free bodies of every object kind
(:func:`sim.physics.mujoco_model.compile_surface`); an unused body is parked
far away, weightless and without contacts. Placing an object takes the
lowest free slot of its kind. Placed objects touch the plates, the sheet, the
floor and each other (contype 3 / conaffinity 2 against the surface's
conaffinity 1), never a parked body (contype and conaffinity 0).

Friction: MuJoCo has one Coulomb coefficient per contact. To keep the 2.5D
model's static/kinetic pair, each object's coefficient is switched every
step (see :mod:`sim.physics.mujoco_backend`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco  # type: ignore[import-untyped,import-not-found,unused-ignore]  # no stubs
import numpy as np
import numpy.typing as npt

from sim.physics.mujoco_model import MM, ModelIndex, Slot, park_position
from sim.physics.objects import ObjectKind, ObjectSpec

__all__ = ["STICK_SPEED", "MjObject", "MjObjects", "NoFreeSlotError"]

FloatArray = npt.NDArray[np.float64]

#: Slip speed (mm/s) below which the object is held by static friction.
STICK_SPEED = 2.0
# Contact-point slip (mm/s) above which friction drops to the kinetic value.
_BREAK_SPEED = 3.0
_PLACED_CONTYPE, _PLACED_CONAFFINITY = 3, 2


class NoFreeSlotError(Exception):
    """Every body of a kind is in use (the model was built with too few slots)."""

    def __init__(self, kind: ObjectKind, slots: int) -> None:
        self.kind, self.slots = kind, slots
        super().__init__(
            f"the MuJoCo model holds {slots} {kind.value}(s) and all are on the surface: "
            f"build it with object_slots > {slots}"
        )


@dataclass
class MjObject:
    """One placed object: its slot and MuJoCo ids, and the friction state."""

    object_id: int
    spec: ObjectSpec
    slot: Slot
    body: int
    geom: int
    qadr: int
    dadr: int
    on_array: bool = True
    sticking: bool = True
    slipping: bool = False
    last_slip: float = math.inf


class MjObjects:
    """The placed objects of one model, by id (see the module docstring)."""

    def __init__(
        self, model: mujoco.MjModel, data: mujoco.MjData, index: ModelIndex, slots: int
    ) -> None:
        self._m, self._d, self._ix, self.slots = model, data, index, slots
        self.placed: dict[int, MjObject] = {}
        self._plates = {
            int(g): int(b) for g, b in zip(index.plate_geom, index.plate_body, strict=True)
        }
        self._object_geoms: dict[int, int] = {}  # geom → object id, placed only

    def ordered(self) -> list[MjObject]:
        """Placed objects in ascending id order."""
        return [self.placed[i] for i in sorted(self.placed)]

    def place(
        self,
        object_id: int,
        spec: ObjectSpec,
        centre: FloatArray,
        quat: FloatArray,
        velocity: tuple[float, float, float],
    ) -> MjObject:
        """Put ``object_id`` (replacing any with that id) at ``centre`` (3,) mm with
        orientation ``quat`` and linear ``velocity`` mm/s; :class:`NoFreeSlotError`."""
        if object_id in self.placed:
            self.remove(object_id)
        slot = self._free_slot(spec.kind)
        ix, m, d = self._ix, self._m, self._d
        body, geom = ix.obj_body[slot], ix.obj_geom[slot]
        m.body_gravcomp[body] = 0.0
        # The broadphase filters on the body's (compile-time OR of its geoms)
        # bits too: both must change.
        m.geom_contype[geom] = m.body_contype[body] = _PLACED_CONTYPE
        m.geom_conaffinity[geom] = m.body_conaffinity[body] = _PLACED_CONAFFINITY
        m.geom_condim[geom] = 6 if spec.rolls and spec.rolling_resistance > 0 else 3
        roll = spec.rolling_resistance * spec.contact_height * MM if spec.rolls else 0.0
        m.geom_friction[geom] = (spec.mu_static, 0.0, roll)
        q, dv = ix.obj_qadr[slot], ix.obj_dadr[slot]
        d.qpos[q : q + 3] = centre * MM
        d.qpos[q + 3 : q + 7] = quat
        d.qvel[dv : dv + 6] = 0.0
        d.qvel[dv : dv + 3] = np.asarray(velocity) * MM
        obj = MjObject(object_id, spec, slot, body, geom, q, dv)
        self.placed[object_id] = obj
        self._object_geoms[geom] = object_id
        return obj

    def remove(self, object_id: int) -> None:
        """Park ``object_id``'s body (weightless, no contacts, far away)."""
        obj = self.placed.pop(object_id)
        del self._object_geoms[obj.geom]
        m, d = self._m, self._d
        m.body_gravcomp[obj.body] = 1.0
        m.geom_contype[obj.geom] = m.body_contype[obj.body] = 0
        m.geom_conaffinity[obj.geom] = m.body_conaffinity[obj.body] = 0
        px, py, pz = park_position(obj.slot)
        d.qpos[obj.qadr : obj.qadr + 7] = (px, py, pz, 1, 0, 0, 0)
        d.qvel[obj.dadr : obj.dadr + 6] = 0.0

    def _free_slot(self, kind: ObjectKind) -> Slot:
        used = {o.slot for o in self.placed.values()}
        for k in range(self.slots):
            if (kind, k) not in used:
                return (kind, k)
        raise NoFreeSlotError(kind, self.slots)

    # -- contacts ---------------------------------------------------------------

    def contacts(self, obj: MjObject) -> list[tuple[int, int]]:
        """(other geom or −1 for the sheet, contact index) of ``obj``'s contacts."""
        d = self._d
        out = []
        for i in range(d.ncon):
            c = d.contact[i]
            if c.dist > 0:
                continue
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if g1 == obj.geom:
                out.append((g2, i))
            elif g2 == obj.geom:
                out.append((g1, i))
        return out

    def touching_pairs(self) -> dict[tuple[int, int], tuple[tuple[float, float, float], float]]:
        """Object pairs in contact now: (a, b) → (contact point mm, 0.0 closing speed)."""
        d, geoms = self._d, self._object_geoms
        out: dict[tuple[int, int], tuple[tuple[float, float, float], float]] = {}
        for i in range(d.ncon):
            c = d.contact[i]
            a, b = geoms.get(int(c.geom[0])), geoms.get(int(c.geom[1]))
            if c.dist > 0 or a is None or b is None:
                continue
            p = c.pos / MM
            out[(min(a, b), max(a, b))] = ((float(p[0]), float(p[1]), float(p[2])), 0.0)
        return out

    def plate_under(self, obj: MjObject) -> int | None:
        """Body id of the plate ``obj`` touches, if any."""
        if not obj.on_array:
            return None
        for other, _ in self.contacts(obj):
            if other in self._plates:
                return self._plates[other]
        return None

    # -- friction ---------------------------------------------------------------

    def update_friction(self) -> None:
        """Switch each placed object's friction between static and kinetic."""
        for obj in self.ordered():
            if obj.on_array:
                self._update_friction(obj)

    def _update_friction(self, obj: MjObject) -> None:
        spec = obj.spec
        slip, drift = self._slip_speed(obj)
        obj.sticking = drift < STICK_SPEED
        # Hysteresis: soft contacts creep (~0.4 mm/s near the cone), which
        # must not count as breaking away.
        if slip > _BREAK_SPEED and slip > obj.last_slip:
            obj.slipping = True
        elif slip < STICK_SPEED:
            obj.slipping = False
        # No contact: the next first touch is a landing, not a breakaway.
        obj.last_slip = slip if self.contacts(obj) else math.inf
        mu = spec.mu_kinetic if obj.slipping else spec.mu_static
        self._m.geom_friction[obj.geom, 0] = mu

    def _slip_speed(self, obj: MjObject) -> tuple[float, float]:
        """(slip, drift), mm/s: the largest tangential speed of the object's
        contact points, and of its centroid, over the surface it touches."""
        m, d = self._m, self._d
        worst = drift = 0.0
        vel = np.zeros(6)
        other = np.zeros(6)
        contacts = self.contacts(obj)
        if contacts:
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, obj.body, vel, 0)
        for g_other, i in contacts:
            c = d.contact[i]
            p = c.pos
            v_obj = vel[3:] + _cross3(vel[:3], p - d.xpos[obj.body])
            if g_other >= 0:
                b = int(m.geom_bodyid[g_other])
                mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, other, 0)
                v_s = other[3:] + _cross3(other[:3], p - d.xpos[b])
            else:
                # Sheet vertices are bodies on three world-axis slides: their
                # velocity is their qvel.
                elem = int(c.elem[0] if c.elem[0] >= 0 else c.elem[1])
                v_s = d.qvel[self._ix.vert_dadr[self._ix.tris[elem]]].mean(axis=0)
            n = c.frame[:3]
            slip = v_obj - v_s
            centre = vel[3:] - v_s
            worst = max(worst, float(np.linalg.norm(slip - n * float(slip @ n))) / MM)
            drift = max(drift, float(np.linalg.norm(centre - n * float(centre @ n))) / MM)
        return worst, drift

    def carry(self, obj: MjObject, old_pos: FloatArray, old_rot: FloatArray, plate: int) -> None:
        """Move ``obj`` rigidly with a teleported plate (old pose → its new one)."""
        d = self._d
        q = obj.qadr
        turn = d.xmat[plate].reshape(3, 3) @ old_rot.T
        d.qpos[q : q + 3] = d.xpos[plate] + turn @ (d.qpos[q : q + 3] - old_pos)
        turn_q = np.zeros(4)
        mujoco.mju_mat2Quat(turn_q, turn.ravel())
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, turn_q, d.qpos[q + 3 : q + 7].copy())
        d.qpos[q + 3 : q + 7] = out


def _cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    # np.cross costs ~20 µs on 3-vectors; this path runs for every contact, every step.
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )
