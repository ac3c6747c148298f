"""Several objects on the MuJoCo surface: slots, contact, sheet mesh (skips without mujoco)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from sim.physics import PieceKind, PlacementError, object_spec
from sim.physics.mujoco_backend import MuJoCoSurface
from tilenet.geometry import ArrayGeometry

ARRAY = ArrayGeometry()  # 2×2
SW = (-130.5, -130.5)


def test_two_pucks_collide_and_do_not_pass_through() -> None:
    sim = MuJoCoSurface(ARRAY, object_slots=2)
    slick = replace(object_spec("puck"), mu_static=0.0, mu_kinetic=0.0)
    sim.place_object("puck", SW[0] + 20.0, SW[1], spec=slick, object_id=1)
    sim.place_object(
        "puck", SW[0] - 60.0, SW[1], spec=slick, object_id=2, velocity=(100.0, 0.0, 0.0)
    )
    assert sim.object_ids() == (1, 2)
    closest = np.inf
    for _ in range(300):
        sim.step(1e-3)
        a, b = sim.object_state(1), sim.object_state(2)
        closest = min(closest, float(np.linalg.norm(a.position[:2] - b.position[:2])))
    assert sim.contacts.count >= 1
    assert sim.contacts.events[0].a == 1
    assert closest > 70.0 - 1.0  # two Ø70 pucks: at most 1 mm of soft-contact overlap
    a, b = sim.object_state(1), sim.object_state(2)
    assert a.velocity[0] > 30.0  # the struck puck moves off east
    momentum = a.velocity[0] + b.velocity[0]  # equal masses
    assert momentum == pytest.approx(100.0, rel=0.05)


def test_slots_limit_the_objects_of_a_kind() -> None:
    sim = MuJoCoSurface(ARRAY)  # one slot per kind
    sim.place_object("cube", *SW)
    sim.place_object("puck", SW[0], SW[1] + 200.0, object_id=3)
    with pytest.raises(PlacementError, match="object_slots"):
        sim.place_object("cube", SW[0] + 200.0, SW[1], object_id=4)
    sim.remove_object(0)
    sim.place_object("cube", SW[0] + 200.0, SW[1], object_id=4)  # the slot is free again
    assert sim.object_ids() == (3, 4)
    mesh = sim.sheet_mesh()
    assert np.all(np.isfinite(mesh.vertices))
    assert mesh.faces.max() < len(mesh.vertices)
    plates = mesh.kind == PieceKind.PLATE
    assert plates.sum() == 8
    # Level plates at the neutral pose: plate tops at 100 mm.
    np.testing.assert_allclose(mesh.vertices[mesh.faces[plates]][..., 2], 100.0, atol=0.05)
    assert {PieceKind.STRIP, PieceKind.CENTRE} <= set(np.unique(mesh.kind[~plates]))
