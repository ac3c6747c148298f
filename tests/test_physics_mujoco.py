"""The MuJoCo backend checks the same physics facts as the 2.5D model (skips without mujoco)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from sim.physics import (
    GRAVITY,
    NoObjectError,
    PlacementError,
    PoseArrayError,
    Surface25D,
    object_spec,
)
from sim.physics.backends import make_physics
from sim.physics.mujoco_backend import MuJoCoSheet, MuJoCoSurface
from tilenet.geometry import ArrayGeometry

ARRAY = ArrayGeometry()  # 2×2
SW = (-130.5, -130.5)  # plan-view centre of tile (1, 0)
#: Spread: every plate tilted 0.22 (mirror: 0.44 rad) away from the array centre.
SPREAD = np.array(
    [
        [[3 * math.pi / 4, 0.22, 90.0], [math.pi / 4, 0.22, 90.0]],
        [[5 * math.pi / 4, 0.22, 90.0], [7 * math.pi / 4, 0.22, 90.0]],
    ]
)


def _poses(tile_pose: tuple[float, float, float]) -> np.ndarray:
    poses = np.zeros((ARRAY.rows, ARRAY.cols, 3))
    poses[..., 2] = 90.0
    poses[1, 0] = tile_pose
    return poses


def _accel(sim: MuJoCoSurface, t1: float, t2: float) -> tuple[float, np.ndarray]:
    """Mean acceleration (mm/s²) between t1 and t2 after now, and the displacement."""
    start = sim.object_state().position
    v1 = sim.run(t1, 1e-3).velocity
    state = sim.run(t2 - t1, 1e-3)
    return float(np.linalg.norm(state.velocity - v1)) / (t2 - t1), state.position - start


@pytest.fixture(scope="module")
def level() -> MuJoCoSurface:
    sim = make_physics("mujoco", ARRAY)
    assert isinstance(sim, MuJoCoSurface)
    return sim


def test_sphere_rolls_at_five_sevenths_g_sin_theta() -> None:
    delta, phi = 2.0, 0.15  # mirror model: plate tilt 0.3 rad toward δ
    sim = MuJoCoSurface(ARRAY, poses=_poses((delta, phi, 90.0)))
    ideal = replace(object_spec("sphere"), rolling_resistance=0.0)
    sim.place_object("sphere", *SW, spec=ideal)
    accel, moved = _accel(sim, 0.02, 0.15)
    assert accel == pytest.approx(5 / 7 * GRAVITY * math.sin(2 * phi), rel=0.03)
    heading = math.atan2(moved[1], moved[0])
    assert abs(math.remainder(heading - delta, 2 * math.pi)) < math.radians(1.0)
    state = sim.object_state()
    assert state.in_contact
    assert state.on_array
    assert not state.sticking  # rolling is not resting
    # Rolling resistance c (MuJoCo rolling friction c·r) takes 5/7·c·g·cos φ off.
    spec = object_spec("sphere")
    sim.place_object("sphere", *SW, spec=spec)
    resisted, _ = _accel(sim, 0.02, 0.15)
    theta = 2 * phi
    expected = 5 / 7 * GRAVITY * (math.sin(theta) - spec.rolling_resistance * math.cos(theta))
    assert resisted == pytest.approx(expected, rel=0.03)
    assert resisted < accel - 0.5 * (accel - expected)


@pytest.mark.parametrize("kind", ["puck", "cube"])
def test_slider_accelerates_with_kinetic_friction(kind: str) -> None:
    spec = object_spec(kind)
    theta = math.atan(spec.mu_static) + 0.05
    delta = 2.5
    sim = MuJoCoSurface(ARRAY, poses=_poses((delta, theta / 2, 90.0)))
    sim.place_object(kind, *SW)
    accel, moved = _accel(sim, 0.04, 0.14)
    expected = GRAVITY * (math.sin(theta) - spec.mu_kinetic * math.cos(theta))
    assert accel == pytest.approx(expected, rel=0.04)
    direction = np.array([math.cos(delta), math.sin(delta)])
    assert float(moved[:2] @ direction) / float(np.linalg.norm(moved[:2])) > math.cos(0.02)
    assert not sim.object_state().sticking


def test_slider_holds_below_the_friction_angle() -> None:
    spec = object_spec("cube")
    theta = math.atan(spec.mu_static) - 0.02  # steeper than atan(mu_kinetic)
    sim = MuJoCoSurface(ARRAY, poses=_poses((1.0, theta / 2, 90.0)))
    start = sim.place_object("cube", *SW)
    state = sim.run(0.5)
    assert state.sticking
    assert state.in_contact
    # Soft contacts settle and creep a little; sliding would cover ~20 mm.
    assert float(np.linalg.norm(state.position - start.position)) < 1.0


def test_level_strip_sags_like_the_material_length(level: MuJoCoSurface) -> None:
    top = 100.0  # plate top at the neutral pose: r + E_H
    strip = top - float(level.height_at(0.0, 130.5))
    reference = top - float(Surface25D(ARRAY).height_at(0.0, 130.5))  # inextensible: ~46 mm
    # The shell's bending stiffness (D ≈ 7e-4 N·m) holds it a little higher
    # than a chain of the same length.
    assert 35.0 < strip < reference + 2.0
    assert abs(strip - reference) < 7.0
    centre = top - float(level.height_at(0.0, 0.0))
    assert centre > strip + 15.0  # the centre square hangs deeper than the strips
    assert float(level.height_at(-130.5, 130.5)) == pytest.approx(top, abs=1e-6)
    assert math.isnan(float(level.height_at(400.0, 0.0)))


def test_taut_sheet_agrees_with_the_25d_model() -> None:
    sim = MuJoCoSurface(ARRAY, poses=SPREAD)
    ref = Surface25D(ARRAY, poses=SPREAD)
    pts_x = np.array([0.0, 0.0, 130.5, -130.5, 0.0, 30.0])
    pts_y = np.array([130.5, -130.5, 0.0, 0.0, 0.0, 100.0])
    mj, s25 = sim.height_at(pts_x, pts_y), ref.height_at(pts_x, pts_y)
    np.testing.assert_allclose(mj, s25, atol=4.0)


@pytest.mark.slow
def test_sphere_in_the_centre_is_lifted_when_plates_spread() -> None:
    sim = MuJoCoSurface(ARRAY)
    low = sim.place_object("sphere", 0.0, 0.0).position[2]
    for k in range(1, 31):
        sim.set_plate_poses(SPREAD * np.array([1.0, k / 30, 1.0]))
        sim.run(0.01)
    sim.run(0.1)
    state = sim.object_state()
    assert state.on_array
    assert state.position[2] - low > 60.0


def test_errors_are_typed(level: MuJoCoSurface) -> None:
    with pytest.raises(NoObjectError):
        level.object_state()  # nothing was ever placed on this one
    with pytest.raises(PoseArrayError) as bad:
        level.set_plate_poses(np.zeros((2, 3, 3)))
    assert bad.value.expected == (2, 2, 3)
    with pytest.raises(PoseArrayError):
        level.set_plate_poses(np.full((2, 2, 3), np.nan))
    with pytest.raises(PlacementError):
        level.place_object("cube", 500.0, 0.0)


def test_same_inputs_same_trajectory() -> None:
    def trajectory() -> np.ndarray:
        sim = MuJoCoSurface(ARRAY, sheet=MuJoCoSheet(settle=0.1))
        sim.place_object("puck", *SW)
        out = []
        for k in range(100):
            if k % 10 == 0:
                sim.set_plate_poses(_poses((0.3 + k / 100, 0.2 * k / 100, 90.0)))
            sim.step(1e-3)
            out.append(sim.object_state().position)
        return np.array(out)

    a, b = trajectory(), trajectory()
    assert np.array_equal(a, b)
    assert np.ptp(a[:, 0]) > 0.5  # it did move


@pytest.mark.slow
def test_sticking_object_is_carried_by_the_plate() -> None:
    """A puck on a plate that tilts (below the friction angle) and rises rides with it,
    ending where the 2.5D model puts it (which offsets the centroid vertically,
    not along the normal: ~2.5 mm apart at 0.2 rad)."""
    sims = [MuJoCoSurface(ARRAY), Surface25D(ARRAY)]
    ends = []
    for sim in sims:
        start = sim.place_object("puck", SW[0] + 20.0, SW[1] - 10.0)
        for k in range(1, 41):
            sim.set_plate_poses(_poses((0.5, 0.1 * k / 40, 90.0 + 15.0 * k / 40)))
            sim.run(0.01)
        state = sim.run(0.1)
        assert state.sticking
        assert np.linalg.norm(state.position[:2] - start.position[:2]) > 10.0
        ends.append(state.position)
    np.testing.assert_allclose(ends[0], ends[1], atol=4.0)


@pytest.mark.slow
def test_sphere_rolls_off_the_edge_onto_the_floor() -> None:
    sim = MuJoCoSurface(ARRAY, poses=_poses((math.pi, 0.15, 90.0)))
    sim.place_object("sphere", SW[0] - 40.0, SW[1])
    state = sim.run(2.0)
    assert not state.on_array
    assert state.position[0] < -130.5 - 75.0
    assert state.position[2] == pytest.approx(object_spec("sphere").contact_height, abs=1.0)
