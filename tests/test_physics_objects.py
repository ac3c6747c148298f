"""Several objects on one surface: ids, states, removal, object–object contact, the sheet mesh."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim.physics import (
    GRAVITY,
    NoObjectError,
    ObjectSpec,
    PieceKind,
    PlacementError,
    Surface25D,
    object_spec,
)
from tilenet.geometry import ArrayGeometry

ARRAY = ArrayGeometry()  # 2×2
SW = (-130.5, -130.5)  # plan-view centre of tile (1, 0)


def _poses(tile_pose: tuple[float, float, float]) -> np.ndarray:
    poses = np.zeros((2, 2, 3))
    poses[..., 2] = 90.0
    poses[1, 0] = tile_pose
    return poses


def _frictionless(kind: str, restitution: float | None = None) -> ObjectSpec:
    spec = replace(object_spec(kind), mu_static=0.0, mu_kinetic=0.0)
    return spec if restitution is None else replace(spec, restitution=restitution)


def test_single_object_calls_address_the_default_object() -> None:
    sim = Surface25D(ARRAY)
    sim.place_object("puck", *SW)
    sim.place_object("cube", SW[0] + 50.0, SW[1], object_id=7)
    assert sim.object_ids() == (0, 7)
    assert sim.object_state().kind == "puck"
    assert sim.object_state().object_id == 0
    assert sim.object_state(7).kind == "cube"
    states = sim.objects()
    assert list(states) == [0, 7]
    assert states[7].position[0] == pytest.approx(SW[0] + 50.0)
    # Placing with an id in use replaces that object only.
    sim.place_object("sphere", *SW)
    assert sim.object_ids() == (0, 7)
    assert sim.object_state().kind == "sphere"
    last = sim.remove_object(7)
    assert last.kind == "cube"
    assert sim.object_ids() == (0,)
    with pytest.raises(NoObjectError) as gone:
        sim.object_state(7)
    assert gone.value.object_id == 7
    assert gone.value.present == (0,)
    assert "ids present: 0" in str(gone.value)
    sim.remove_object()
    with pytest.raises(NoObjectError, match="call place_object"):
        sim.object_state()


def test_placement_checks_height_and_velocity() -> None:
    sim = Surface25D(ARRAY)
    with pytest.raises(PlacementError, match="height"):
        sim.place_object("cube", *SW, height=-1.0)
    with pytest.raises(PlacementError, match="velocity"):
        sim.place_object("cube", *SW, velocity=(1.0, 2.0))
    with pytest.raises(PlacementError, match="velocity"):
        sim.place_object("cube", *SW, velocity=(1.0, math.nan, 0.0))
    assert sim.object_ids() == ()


def test_dropped_object_falls_and_lands() -> None:
    sim = Surface25D(ARRAY)
    start = sim.place_object("cube", *SW, height=30.0)
    assert not start.in_contact
    assert start.position[2] == pytest.approx(100.0 + 20.0 + 30.0)
    fall_time = math.sqrt(2 * 30.0 / GRAVITY)
    state = sim.run(fall_time - 0.01)
    assert not state.in_contact
    state = sim.run(0.03)
    assert state.in_contact
    assert state.position[2] == pytest.approx(120.0)


def _head_on(kind_a: str, kind_b: str, restitution: float) -> tuple[Surface25D, list[float]]:
    """b slides at 100 mm/s east into a resting a, both frictionless, on a level plate."""
    sim = Surface25D(ARRAY)
    spec_a = _frictionless(kind_a, restitution)
    spec_b = _frictionless(kind_b, restitution)
    sim.place_object(kind_a, SW[0] + 20.0, SW[1], spec=spec_a, object_id=1)
    sim.place_object(
        kind_b,
        SW[0] - 45.0,
        SW[1],
        spec=spec_b,
        object_id=2,
        velocity=(100.0, 0.0, 0.0),
    )
    gaps = []
    for _ in range(150):
        sim.step(1e-3)
        a, b = sim.object_state(1), sim.object_state(2)
        gaps.append(float(np.linalg.norm(a.position[:2] - b.position[:2])))
    return sim, gaps


@pytest.mark.parametrize("restitution", [0.0, 0.5, 1.0])
def test_impact_conserves_momentum_with_the_restitution(restitution: float) -> None:
    sim, gaps = _head_on("puck", "cube", restitution)
    a, b = sim.object_state(1), sim.object_state(2)
    m_a, m_b = object_spec("puck").mass, object_spec("cube").mass
    momentum = m_a * a.velocity[0] + m_b * b.velocity[0]
    assert momentum == pytest.approx(m_b * 100.0, rel=1e-9)
    # Relative velocity after = −e × before (b approached a at 100 mm/s).
    assert a.velocity[0] - b.velocity[0] == pytest.approx(restitution * 100.0, abs=1e-6)
    assert sim.contacts.count == 1
    event = sim.contacts.events[0]
    assert (event.a, event.b) == (1, 2)
    assert event.closing_speed == pytest.approx(100.0)
    # They never passed through each other: the centres never came closer than
    # the sum of the bounding radii, less one step of approach.
    reach = object_spec("puck").contact_radius + object_spec("cube").contact_radius
    assert min(gaps) >= reach - 100.0 * 1e-3 - 1e-9


def test_objects_pushed_together_stop_and_stay_apart() -> None:
    """On a plate tilted 0.36 rad a puck slides into a cube that friction holds
    (μ = 1): the puck stops against it, and neither passes through the other."""
    sim = Surface25D(ARRAY, poses=_poses((0.0, 0.18, 90.0)))  # downhill +x
    grippy = replace(object_spec("cube"), mu_static=1.0, mu_kinetic=0.9)
    sim.place_object("cube", SW[0] + 25.0, SW[1], spec=grippy, object_id=1)
    sim.place_object("puck", SW[0] - 40.0, SW[1], object_id=2)
    reach = grippy.contact_radius + object_spec("puck").contact_radius
    closest = math.inf
    for _ in range(800):
        sim.step(1e-3)
        a, b = sim.object_state(1), sim.object_state(2)
        assert b.position[0] < a.position[0]  # order kept: never passed through
        closest = min(closest, float(np.linalg.norm(a.position[:2] - b.position[:2])))
    assert closest >= reach - 0.5
    assert sim.contacts.count >= 1
    assert sim.contacts.touching == {(1, 2)}  # resting against each other
    assert np.linalg.norm(sim.object_state(2).velocity) < 5.0
    assert sim.object_state(1).position[0] - (SW[0] + 25.0) < 2.0  # the cube held


def test_objects_apart_never_touch() -> None:
    sim = Surface25D(ARRAY, poses=_poses((math.pi / 2, 0.2, 90.0)))  # downhill +y
    sim.place_object("cube", SW[0] - 40.0, SW[1] - 40.0, object_id=1)
    sim.place_object("puck", SW[0] + 40.0, SW[1] - 40.0, object_id=2)
    sim.run(0.3, object_id=1)
    assert sim.object_state(1).position[1] > SW[1] - 30.0  # both moved
    assert sim.contacts.count == 0
    assert sim.contacts.touching == frozenset()


def test_struck_rolling_sphere_keeps_five_sevenths_of_the_kick() -> None:
    sim = Surface25D(ARRAY)
    ball = replace(object_spec("sphere"), rolling_resistance=0.0, restitution=1.0)
    puck = replace(_frictionless("puck"), restitution=1.0)
    sim.place_object("sphere", SW[0] + 30.0, SW[1], spec=ball, object_id=1)
    sim.place_object("puck", SW[0] - 50.0, SW[1], spec=puck, object_id=2, velocity=(80.0, 0, 0))
    sim.run(0.5, object_id=1)
    m_s, m_p = ball.mass, puck.mass
    # Elastic impulse on the ball: Δu = 2·m_p/(m_s + m_p)·80 mm/s; it keeps 5/7.
    kick = 2.0 * m_p / (m_s + m_p) * 80.0
    assert sim.object_state(1).velocity[0] == pytest.approx(5.0 / 7.0 * kick, rel=1e-6)
    assert sim.contacts.count == 1


def _run(seed: int) -> np.ndarray:
    sim = Surface25D(ARRAY, poses=_poses((0.4, 0.12, 90.0)), seed=seed, jitter=3.0)
    sim.place_object("puck", SW[0] - 30.0, SW[1] + 20.0, object_id=1)
    sim.place_object("cube", SW[0] + 30.0, SW[1] + 30.0, object_id=2)
    sim.place_object("sphere", SW[0], SW[1] - 40.0, object_id=3)
    out = []
    for k in range(400):
        if k % 10 == 0:
            sim.set_plate_poses(_poses((0.4 + k / 400, 0.12, 90.0 + 5 * math.sin(k / 40))))
        sim.step(1e-3)
        out.append(np.concatenate([s.position for s in sim.objects().values()]))
    return np.array(out)


def test_several_objects_are_deterministic_for_a_seed() -> None:
    a, b = _run(11), _run(11)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _run(12))
    assert np.ptp(a[:, 0]) > 1.0


def test_sheet_mesh_lies_on_the_surface() -> None:
    poses = _poses((0.5, 0.1, 100.0))
    sim = Surface25D(ARRAY, poses=poses)
    for _ in range(10):
        sim.step(1e-3)
    mesh = sim.sheet_mesh()
    assert mesh.time == pytest.approx(0.01)
    assert mesh.vertices.shape[1] == 3
    assert np.all(np.isfinite(mesh.vertices))
    assert mesh.faces.min() >= 0
    assert mesh.faces.max() < len(mesh.vertices)
    # 4 plates × 2, 4 strips and 1 centre × 2·8² faces.
    assert len(mesh.faces) == 4 * 2 + 5 * 2 * 64
    assert set(np.unique(mesh.kind)) == {PieceKind.PLATE, PieceKind.STRIP, PieceKind.CENTRE}
    assert np.array_equal(mesh.pvc, mesh.kind != PieceKind.CENTRE)
    # Every vertex is on the height field (away from the outline, where a
    # point may fall a hair outside).
    v = mesh.vertices
    inner = (np.abs(v[:, 0]) < 200.0) & (np.abs(v[:, 1]) < 200.0)
    z = sim.height_at(v[inner, 0], v[inner, 1])
    np.testing.assert_allclose(z, v[inner, 2], atol=1e-6)
    # Faces wind counter-clockwise seen from above (no fold in this pose).
    p = v[mesh.faces]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(cross[:, 2] > 0)
