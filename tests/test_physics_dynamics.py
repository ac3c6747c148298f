"""The 2.5D object model: rolling, Coulomb sliding, carrying, falling off, determinism."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim.physics import (
    GRAVITY,
    NoObjectError,
    ObjectKind,
    PlacementError,
    PoseArrayError,
    StepError,
    Surface25D,
    object_spec,
)
from sim.physics.surface import SurfacePoint
from tilenet.geometry import ArrayGeometry, TileGeometry

ARRAY = ArrayGeometry()  # 2×2
SW = (-130.5, -130.5)  # plan-view centre of tile (1, 0)


def _poses(tile_pose: tuple[float, float, float], array: ArrayGeometry = ARRAY) -> np.ndarray:
    poses = np.zeros((array.rows, array.cols, 3))
    poses[..., 2] = 90.0
    poses[1, 0] = tile_pose
    return poses


def _speed_along(sim: Surface25D, direction: np.ndarray) -> float:
    return float(sim.object_state().velocity[:2] @ direction)


@pytest.mark.parametrize("delta", [0.0, math.pi / 4, 2.0, 4.0])
@pytest.mark.parametrize("model", ["mirror", "paper"])
def test_sphere_rolls_at_five_sevenths_g_sin_theta(delta: float, model: str) -> None:
    array = ArrayGeometry(tile=TileGeometry(plate_model=model))
    phi = 0.12
    theta = 2 * phi if model == "mirror" else phi  # plate tilt
    sim = Surface25D(array, poses=_poses((delta, phi, 90.0), array))
    ideal = replace(object_spec("sphere"), rolling_resistance=0.0)
    sim.place_object("sphere", *SW, spec=ideal)
    duration = 0.15
    state = sim.run(duration)
    assert state.in_contact
    assert state.on_array
    accel = float(np.linalg.norm(state.velocity)) / duration
    assert accel == pytest.approx(5 / 7 * GRAVITY * math.sin(theta), rel=0.02)
    # Downhill is the tilt direction δ (the plate's edge on the δ side goes down).
    moved = state.position[:2] - np.array(SW)
    heading = math.atan2(moved[1], moved[0])
    assert abs(math.remainder(heading - delta, 2 * math.pi)) < math.radians(1.0)
    assert state.velocity[2] < 0  # rolling down


@pytest.mark.parametrize("kind", ["puck", "cube", "tetrahedron"])
def test_slider_holds_below_the_friction_angle(kind: str) -> None:
    spec = object_spec(kind)
    theta = math.atan(spec.mu_static) - 0.02
    sim = Surface25D(ARRAY, poses=_poses((1.0, theta / 2, 90.0)))
    start = sim.place_object(kind, *SW)
    state = sim.run(0.5)
    assert state.sticking
    np.testing.assert_allclose(state.position, start.position, atol=1e-9)


@pytest.mark.parametrize("kind", ["puck", "cube", "tetrahedron"])
def test_slider_accelerates_with_kinetic_friction_above_it(kind: str) -> None:
    spec = object_spec(kind)
    theta = math.atan(spec.mu_static) + 0.05
    delta = 2.5
    sim = Surface25D(ARRAY, poses=_poses((delta, theta / 2, 90.0)))
    sim.place_object(kind, *SW)
    duration = 0.12
    state = sim.run(duration)
    assert not state.sticking
    expected = GRAVITY * (math.sin(theta) - spec.mu_kinetic * math.cos(theta))
    accel = float(np.linalg.norm(state.velocity)) / duration
    assert accel == pytest.approx(expected, rel=0.02)
    direction = np.array([math.cos(delta), math.sin(delta)])
    moved = state.position[:2] - np.array(SW)
    assert float(moved @ direction) / float(np.linalg.norm(moved)) > math.cos(math.radians(1.0))


def test_level_plate_keeps_objects_still() -> None:
    sim = Surface25D(ARRAY)
    for kind in ObjectKind:
        start = sim.place_object(kind, *SW)
        state = sim.run(0.2)
        np.testing.assert_allclose(state.position, start.position, atol=1e-9)
        assert state.position[2] == pytest.approx(100.0 + object_spec(kind).contact_height)


def test_sticking_object_is_carried_by_the_plate() -> None:
    """A puck on a plate that tilts (below the friction angle) and rises moves with it."""
    sim = Surface25D(ARRAY)
    start = sim.place_object("puck", SW[0] + 20.0, SW[1] - 10.0)
    where = sim.locate(start.position[0], start.position[1])
    steps = 400
    for k in range(1, steps + 1):
        f = k / steps
        sim.set_plate_poses(_poses((0.5, 0.1 * f, 90.0 + 15.0 * f)))
        sim.step(1e-3)
    state = sim.object_state()
    assert state.sticking
    assert state.in_contact
    # The same material point under the new pose:
    point = sim.surface.material_point(SurfacePoint(where.piece, where.s, where.t))[0]
    np.testing.assert_allclose(state.position[:2], point[:2], atol=0.05)
    assert state.position[2] == pytest.approx(point[2] + 12.5, abs=0.2)
    moved = np.linalg.norm(state.position[:2] - start.position[:2])
    assert moved > 10.0  # the plate really carried it sideways
    # Its velocity is the plate's: nonzero while the plate was moving.
    assert np.linalg.norm(state.velocity) > 10.0


def test_vibration_throws_the_object() -> None:
    """r oscillating 10 mm at 10 Hz accelerates the plate at ~4 g: the object hops."""
    sim = Surface25D(ARRAY)
    sim.place_object("cube", *SW)
    airborne = 0
    for k in range(1, 501):
        t = k * 1e-3
        sim.set_plate_poses(_poses((0.0, 0.0, 90.0 + 10.0 * math.sin(2 * math.pi * 10 * t))))
        sim.step(1e-3)
        airborne += not sim.object_state().in_contact
    assert airborne > 20
    assert sim.object_state().on_array


def test_gentle_lift_never_throws() -> None:
    sim = Surface25D(ARRAY)
    sim.place_object("cube", *SW)
    for k in range(1, 501):
        t = k * 1e-3
        sim.set_plate_poses(_poses((0.0, 0.0, 90.0 + 2.0 * math.sin(2 * math.pi * 2 * t))))
        sim.step(1e-3)
        assert sim.object_state().in_contact


def test_sphere_rolls_off_the_edge() -> None:
    # South-west tile tilted toward the west (δ = π): downhill leaves the array.
    sim = Surface25D(ARRAY, poses=_poses((math.pi, 0.15, 90.0)))
    sim.place_object("sphere", SW[0] - 40.0, SW[1])
    left_at = None
    for _ in range(2000):
        sim.step(1e-3)
        if left_at is None and not sim.object_state().on_array:
            left_at = sim.object_state()
    assert left_at is not None
    assert left_at.position[0] < -130.5 - 60.0
    final = sim.object_state()
    assert not final.on_array
    assert not final.in_contact
    assert final.position[2] == pytest.approx(object_spec("sphere").contact_height)  # on the floor
    # Once off, it stays off even if the plates come back level.
    sim.set_plate_poses(_poses((0.0, 0.0, 90.0)))
    sim.run(0.1)
    assert not sim.object_state().on_array


def test_sphere_in_the_centre_sag_is_lifted_when_plates_spread() -> None:
    sim = Surface25D(ARRAY)
    low = sim.place_object("sphere", 0.0, 0.0).position[2]
    spread = np.array(
        [
            [[3 * math.pi / 4, 0.22, 90.0], [math.pi / 4, 0.22, 90.0]],
            [[5 * math.pi / 4, 0.22, 90.0], [7 * math.pi / 4, 0.22, 90.0]],
        ]
    )
    for k in range(1, 301):
        sim.set_plate_poses(spread * np.array([1.0, k / 300, 1.0]))
        sim.step(1e-3)
    state = sim.object_state()
    assert state.on_array
    assert state.position[2] - low > 60.0


def _trajectory(seed: int, jitter: float) -> np.ndarray:
    sim = Surface25D(ARRAY, poses=_poses((0.3, 0.1, 90.0)), seed=seed, jitter=jitter)
    sim.place_object("puck", *SW)
    out = []
    for k in range(300):
        if k % 10 == 0:
            sim.set_plate_poses(_poses((0.3 + k / 300, 0.1 + 0.05 * k / 300, 90.0)))
        sim.step(1e-3)
        out.append(sim.object_state().position)
    return np.array(out)


def test_same_seed_same_trajectory() -> None:
    a, b = _trajectory(7, 2.0), _trajectory(7, 2.0)
    assert np.array_equal(a, b)
    c = _trajectory(8, 2.0)
    assert not np.array_equal(a, c)
    assert np.ptp(a[:, 0]) > 1.0  # it did move


def test_errors_are_typed() -> None:
    sim = Surface25D(ARRAY)
    with pytest.raises(NoObjectError):
        sim.object_state()
    with pytest.raises(PoseArrayError) as bad_shape:
        sim.set_plate_poses(np.zeros((2, 3, 3)))
    assert bad_shape.value.expected == (2, 2, 3)
    assert bad_shape.value.got == (2, 3, 3)
    with pytest.raises(PoseArrayError):
        sim.set_plate_poses(np.full((2, 2, 3), np.nan))
    with pytest.raises(PlacementError) as off:
        sim.place_object("cube", 500.0, 0.0)
    assert off.value.x == 500.0
    with pytest.raises(StepError):
        sim.step(0.0)
    with pytest.raises(ValueError, match="one of cube"):
        sim.place_object("banana", 0.0, 0.0)


def test_rolling_resistance_stops_a_sphere_without_reversing() -> None:
    spec = object_spec("sphere")
    assert spec.rolling_resistance == 0.02
    sim = Surface25D(ARRAY, poses=_poses((0.0, 0.05, 90.0)))  # 0.1 rad tilt toward +x
    sim.place_object("sphere", SW[0] - 50.0, SW[1], spec=spec)
    duration = 0.15
    state = sim.run(duration)
    theta = 0.1
    expected = 5 / 7 * GRAVITY * (math.sin(theta) - 0.02 * math.cos(theta))
    assert float(np.linalg.norm(state.velocity)) / duration == pytest.approx(expected, rel=0.02)
    # Launched along a level plate it decelerates and then stays stopped.
    level = Surface25D(ARRAY)
    # A push: 50 mm/s east.
    level.place_object("sphere", SW[0] - 50.0, SW[1], spec=spec, velocity=(50.0, 0.0, 0.0))
    level.set_plate_poses(_poses((0.0, 0.0, 90.0)))
    level.run(0.5)
    stopped = level.object_state()
    assert np.linalg.norm(stopped.velocity) == 0.0
    travelled = stopped.position[0] - (SW[0] - 50.0)
    assert travelled == pytest.approx(50.0**2 / (2 * 5 / 7 * 0.02 * GRAVITY), rel=0.02)


def test_landing_is_inelastic() -> None:
    """After the vibration stops the cube comes to rest on the plate (no bouncing)."""
    sim = Surface25D(ARRAY)
    sim.place_object("cube", *SW)
    for k in range(1, 201):
        r = 90.0 + 10.0 * math.sin(2 * math.pi * 10 * k * 1e-3)
        sim.set_plate_poses(_poses((0.0, 0.0, r)))
        sim.step(1e-3)
    sim.set_plate_poses(_poses((0.0, 0.0, 90.0)))
    sim.run(0.5)
    state = sim.object_state()
    assert state.in_contact
    assert state.position[2] == pytest.approx(100.0 + 20.0)
    assert abs(state.velocity[2]) < 1e-9


@pytest.mark.parametrize(("tau", "launches"), [(0.005, False), (0.0, True)])
def test_encoder_sized_pose_jitter_does_not_throw_objects(tau: float, launches: bool) -> None:
    """r jittering by ±0.02 mm (a 14-bit encoder step) at 1 kHz is not a vibration.

    Without the low-pass on the surface acceleration (tau = 0) the second
    difference of such poses reads as several g and the cube hops."""
    rng = np.random.default_rng(3)
    sim = Surface25D(ARRAY, accel_tau=tau)
    sim.place_object("cube", *SW)
    hopped = False
    for _ in range(500):
        sim.set_plate_poses(_poses((0.0, 0.0, 90.0 + rng.uniform(-0.02, 0.02))))
        sim.step(1e-3)
        hopped |= not sim.object_state().in_contact
    assert hopped is launches


def test_ideal_sphere_in_the_sag_keeps_its_energy() -> None:
    """No losses (c = 0, μ high enough not to skid): g·z + 7/10·v² stays put
    while the sphere swings through a strip's sag and over the plate creases."""
    spec = replace(object_spec("sphere"), rolling_resistance=0.0, mu_static=1.0, mu_kinetic=0.9)
    sim = Surface25D(ARRAY)
    sim.place_object("sphere", -130.5, 60.0, spec=spec)  # plate edge above the western strip
    energies, heights = [], []
    for _ in range(4000):
        sim.step(1e-3)
        state = sim.object_state()
        assert state.in_contact
        v = state.velocity
        energies.append(GRAVITY * state.position[2] + 0.7 * float(v @ v))
        heights.append(state.position[2])
    swing = energies[0] - GRAVITY * min(heights)  # the largest kinetic energy
    assert min(heights) < 100.0 - 15.0  # it did go down into the sag
    # 5.5 % here; turning the velocity by bare projection loses 24 %.
    assert (max(energies) - min(energies)) / swing < 0.10
