"""The row layout of the compiled object path (:mod:`sim.physics.sheet_bodies`), and packing.

One row per object: float state (``F_*``), integer state (``I_*``) and the
object's constants (``S_*``); :func:`pack` turns
:class:`~sim.physics.point_mass.Body` objects into rows and :func:`unpack`
writes rows back. Units: mm, mm/s, mm/s², kg.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sim.physics.objects import ObjectSpec
from sim.physics.point_mass import Body

__all__ = ["N_FLOAT", "N_INT", "N_SPEC", "Packed", "pack", "unpack"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
#: The rows the compiled path works on: float state, integer state, constants, anchors.
Packed = tuple[FloatArray, IntArray, FloatArray, FloatArray]

# Float state columns: position, velocity (relative to the surface in contact),
# the surface velocity and acceleration under the object, the slopes of the
# support last sampled and whether they are set (the landing normal).
F_POS, F_VEL, F_VS, F_AS, F_GX, F_GY, F_PATCH = 0, 3, 6, 9, 12, 13, 14
N_FLOAT = 15
# Integer state columns.
I_CONTACT, I_ON_ARRAY, I_STICKING, I_HINT, I_RUBBER = 0, 1, 2, 3, 4
N_INT = 5
# Constants: contact height, footprint radius, rolls (0/1), μ on PVC and on
# bare rubber (static, kinetic), rolling resistance, mass.
S_CH, S_RHO, S_ROLLS, S_MU_S, S_MU_K, S_MU_S_R, S_MU_K_R, S_RR, S_MASS = range(9)
N_SPEC = 9


def pack(bodies: list[Body], specs: dict[int, tuple[ObjectSpec, ObjectSpec]]) -> Packed:
    """The objects' state as rows (``specs``: per object id, its spec on the
    film and on bare rubber)."""
    n = len(bodies)
    fs = np.zeros((n, N_FLOAT))
    ints = np.zeros((n, N_INT), dtype=np.int64)
    sp = np.empty((n, N_SPEC))
    for r, body in enumerate(bodies):
        on_pvc, on_rubber = specs[body.object_id]
        fs[r, F_POS : F_POS + 3], fs[r, F_VEL : F_VEL + 3] = body.pos, body.vel
        fs[r, F_VS : F_VS + 3], fs[r, F_AS : F_AS + 3] = body.v_s, body.a_s
        if body.patch is not None:
            fs[r, F_GX], fs[r, F_GY], fs[r, F_PATCH] = body.patch[3], body.patch[4], 1.0
        ints[r] = (
            body.contact,
            body.on_array,
            body.sticking,
            body.hints[0],
            body.spec is on_rubber,
        )
        sp[r] = (
            on_pvc.contact_height,
            on_pvc.footprint_radius,
            float(on_pvc.rolls),
            on_pvc.mu_static,
            on_pvc.mu_kinetic,
            on_rubber.mu_static,
            on_rubber.mu_kinetic,
            on_pvc.rolling_resistance,
            on_pvc.mass,
        )
    return fs, ints, sp, np.zeros((n, 6))


def unpack(
    bodies: list[Body],
    specs: dict[int, tuple[ObjectSpec, ObjectSpec]],
    fs: FloatArray,
    ints: IntArray,
) -> None:
    """The rows back into the :class:`Body` objects."""
    for r, body in enumerate(bodies):
        on_pvc, on_rubber = specs[body.object_id]
        body.pos = (float(fs[r, 0]), float(fs[r, 1]), float(fs[r, 2]))
        body.vel = (float(fs[r, 3]), float(fs[r, 4]), float(fs[r, 5]))
        body.v_s = (float(fs[r, 6]), float(fs[r, 7]), float(fs[r, 8]))
        body.a_s = (float(fs[r, 9]), float(fs[r, 10]), float(fs[r, 11]))
        contact, on_array, sticking, hint, rubber = (int(k) for k in ints[r])
        body.contact, body.on_array, body.sticking = bool(contact), bool(on_array), bool(sticking)
        body.hints[0] = hint
        body.spec = on_rubber if rubber else on_pvc
        body.patch = (
            (body.pos[0], body.pos[1], body.pos[2], float(fs[r, F_GX]), float(fs[r, F_GY]))
            if fs[r, F_PATCH] > 0.5
            else None
        )
