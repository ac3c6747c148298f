"""Tile kinematics: check values, round trips, limits, symmetry, saturation, frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tilenet.frames import (
    delta_array_to_tile,
    delta_tile_to_array,
    plate_corners_array,
    tile_to_array,
)
from tilenet.geometry import ArrayGeometry, TileGeometry
from tilenet.kinematics import (
    IKFailure,
    effector_centre,
    joint_angles_from_pose,
    phi_max,
    phi_radially_symmetric,
    plate_corners,
    plate_rotation,
    pose_from_joint_angles,
    saturate_pose,
)

TILE = TileGeometry()
INWARD = TileGeometry(fold="inward")
DEG = math.pi / 180


# --- check values from the notes ---------------------------------------------------------


def test_flat_check_values() -> None:
    sol = joint_angles_from_pose([0.0, 0.0], [0.0, 0.0], [90.0, 10.0])
    assert sol.ok.all()
    np.testing.assert_allclose(np.degrees(sol.theta[0]), 40.005, atol=5e-4)
    np.testing.assert_allclose(np.degrees(sol.theta[1]), 4.096, atol=5e-4)


def test_flat_r_range_ends_at_140_sin_70() -> None:
    r_top = 140 * math.sin(70 * DEG)
    assert r_top == pytest.approx(131.557, abs=1e-3)
    sol = joint_angles_from_pose(0.0, 0.0, [0.0, r_top - 1e-9, r_top + 1e-6, -1.0])
    assert sol.ok.tolist() == [True, True, False, False]
    assert sol.reason.tolist() == [0, 0, IKFailure.ABOVE_MAX, IKFailure.UNREACHABLE]


def test_table_25_degree_pose_is_out_of_reach() -> None:
    sol = joint_angles_from_pose(0.0, 25 * DEG, 90.0)
    assert not sol.ok
    assert sol.reason == IKFailure.ABOVE_MAX
    assert np.isnan(sol.theta).all()
    assert math.degrees(sol.theta_raw[1]) == pytest.approx(90.3, abs=0.05)
    assert sol.leg_reason.tolist() == [0, IKFailure.ABOVE_MAX, 0]


def test_phi_max_at_r90_along_delta0() -> None:
    assert math.degrees(float(phi_max(90.0, 0.0))) == pytest.approx(15.7, abs=0.05)
    # Toward a leg (Φ₁ = 60°) the tilt reaches further.
    assert float(phi_max(90.0, 60 * DEG)) > float(phi_max(90.0, 0.0)) + 5 * DEG


def test_unreachable_and_below_min_reasons() -> None:
    # At small r a tilt drives the leg on the tilt side below 0.
    low = joint_angles_from_pose(0.0, 10 * DEG, 10.0)
    assert low.reason == IKFailure.BELOW_MIN
    # A huge r has no real solution on any leg.
    far = joint_angles_from_pose(0.0, 0.0, 200.0)
    assert far.reason == IKFailure.UNREACHABLE
    nan = joint_angles_from_pose(np.nan, 0.0, 90.0)
    assert nan.reason == IKFailure.UNREACHABLE


def test_broadcasting_shapes() -> None:
    sol = joint_angles_from_pose(np.zeros((5, 1)), 0.1, np.linspace(20, 120, 4))
    assert sol.theta.shape == (5, 4, 3)
    assert sol.ok.shape == sol.reason.shape == (5, 4)
    assert sol.theta.dtype == np.float64
    d, p, r = pose_from_joint_angles(np.full((2, 7, 3), 0.5))
    assert d.shape == p.shape == r.shape == (2, 7)


def test_pose_from_joint_angles_rejects_bad_shape() -> None:
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        pose_from_joint_angles(np.zeros((4, 2)))


# --- round trips (hypothesis) ------------------------------------------------------------

# Away from the limits by 1e-3 rad so both directions are well conditioned.
theta_st = st.floats(1e-3, 7 * math.pi / 18 - 1e-3)


@given(st.tuples(theta_st, theta_st, theta_st))
@settings(max_examples=300)
def test_theta_pose_theta_round_trip(theta: tuple[float, float, float]) -> None:
    d, p, r = pose_from_joint_angles(np.array(theta))
    sol = joint_angles_from_pose(d, p, r)
    assert sol.ok
    np.testing.assert_allclose(sol.theta, theta, atol=1e-9)


@given(
    st.floats(0, 2 * math.pi, exclude_max=True),
    st.floats(0.0, 1.0),
    st.floats(5.0, 125.0),
)
@settings(max_examples=300)
def test_pose_theta_pose_round_trip(delta: float, frac: float, r: float) -> None:
    top = float(phi_max(r, delta))
    phi = frac * max(top - 1e-3, 0.0)
    sol = joint_angles_from_pose(delta, phi, r)
    assert sol.ok
    back = pose_from_joint_angles(sol.theta)
    # δ is undefined at φ = 0: compare O_E positions.
    np.testing.assert_allclose(effector_centre(*back), effector_centre(delta, phi, r), atol=1e-9)
    assert 0.0 <= float(back[0]) < 2 * math.pi


# Inward knees stay on their own side of the axis only for θ > acos(R/a) ≈ 51°.
inward_st = st.floats(0.9, 7 * math.pi / 18 - 1e-3)


@given(st.tuples(inward_st, inward_st, inward_st))
@settings(max_examples=100)
def test_inward_fold_solution_reproduces_the_pose(theta: tuple[float, float, float]) -> None:
    """Inward folding has the knee on the other side; IK picks one branch, whose
    forward kinematics must give back the same pose."""
    pose = pose_from_joint_angles(np.array(theta), INWARD)
    sol = joint_angles_from_pose(*pose, INWARD)
    assert np.isfinite(sol.theta_raw).all()
    again = pose_from_joint_angles(sol.theta_raw, INWARD)
    np.testing.assert_allclose(effector_centre(*again), effector_centre(*pose), atol=1e-9)


def test_every_ik_result_is_within_limits() -> None:
    rng = np.random.default_rng(1)
    n = 200_000
    sol = joint_angles_from_pose(
        rng.uniform(0, 2 * math.pi, n), rng.uniform(0, 0.6, n), rng.uniform(-5, 150, n)
    )
    ok = sol.ok
    assert 0.1 < ok.mean() < 0.9  # the sample really straddles the boundary
    assert np.all(sol.theta[ok] >= TILE.theta_min)
    assert np.all(sol.theta[ok] <= TILE.theta_max)
    assert np.isnan(sol.theta[~ok]).all()
    raw = sol.theta_raw[~ok]
    outside = np.isnan(raw) | (raw < TILE.theta_min) | (raw > TILE.theta_max)
    assert outside.any(axis=-1).all()


def test_knees_satisfy_both_leg_halves() -> None:
    """The mechanism closes: each knee is a = l/2 from its base and from the mirrored
    attachment on the plate (O_E + R·Bᵢ under the mirror model)."""
    rng = np.random.default_rng(2)
    theta = rng.uniform(0.05, 1.15, (50, 3))
    d, p, r = pose_from_joint_angles(theta)
    az = np.asarray(TILE.leg_azimuths)
    u = np.stack([np.cos(az), np.sin(az), np.zeros(3)], axis=-1)
    base = TILE.base_radius * u
    a = TILE.half_leg
    knee = (TILE.base_radius + a * np.cos(theta))[..., None] * u
    knee[..., 2] = a * np.sin(theta)
    top = effector_centre(d, p, r)[:, None, :] + np.einsum(
        "nij,kj->nki", plate_rotation(d, p, "mirror"), base
    )
    np.testing.assert_allclose(np.linalg.norm(knee - base, axis=-1), a, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(knee - top, axis=-1), a, atol=1e-9)


# --- symmetry ------------------------------------------------------------------------------


def test_workspace_has_three_fold_symmetry() -> None:
    rng = np.random.default_rng(3)
    r = rng.uniform(5, 128, 200)
    d = rng.uniform(0, 2 * math.pi, 200)
    base = phi_max(r, d)
    for k in (1, 2):
        np.testing.assert_allclose(phi_max(r, d + k * 2 * math.pi / 3), base, atol=1e-12)
    np.testing.assert_allclose(phi_max(r, -d), base, atol=1e-12)
    # Not symmetric under a quarter turn: the 3-fold symmetry is real, not a 4-fold one.
    assert np.max(np.abs(phi_max(r, d + math.pi / 2) - base)) > 1 * DEG


def test_ik_legs_permute_under_a_third_turn() -> None:
    sol = joint_angles_from_pose(0.3, 0.15, 80.0)
    turned = joint_angles_from_pose(0.3 + 2 * math.pi / 3, 0.15, 80.0)
    np.testing.assert_allclose(turned.theta, np.roll(sol.theta, 1), atol=1e-12)


def test_phi_radially_symmetric_is_the_minimum_over_delta() -> None:
    r = np.array([10.0, 50.0, 90.0, 120.0])
    dense = phi_max(r[:, None], np.linspace(0, 2 * math.pi, 2001))
    rs = phi_radially_symmetric(r)
    np.testing.assert_allclose(rs, dense.min(axis=1), atol=1e-9)
    assert np.isnan(phi_radially_symmetric(140.0))


# --- saturation ----------------------------------------------------------------------------


def test_saturation_keeps_reachable_poses() -> None:
    s = saturate_pose([0.0, 1.0], [0.1, 0.0], [90.0, 60.0])
    assert not s.saturated.any()
    assert s.ok.all()
    np.testing.assert_allclose(s.phi, [0.1, 0.0])
    np.testing.assert_allclose(s.theta, joint_angles_from_pose([0, 1], [0.1, 0], [90, 60]).theta)


def test_saturation_reduces_phi_to_the_boundary() -> None:
    s = saturate_pose(0.0, 25 * DEG, 90.0)
    assert s.saturated
    assert s.ok
    assert float(s.r) == 90.0
    assert float(s.delta) == 0.0
    assert math.degrees(float(s.phi)) == pytest.approx(15.656, abs=1e-3)
    assert np.nanmax(s.theta) == pytest.approx(TILE.theta_max, abs=1e-9)
    assert not joint_angles_from_pose(0.0, float(s.phi) + 1e-9, 90.0).ok


def test_saturation_refuses_when_flat_is_unreachable() -> None:
    s = saturate_pose(0.0, 0.2, 135.0)
    assert not s.ok
    assert np.isnan(s.phi)
    assert np.isnan(s.theta).all()


def test_saturation_of_negative_tilt_turns_delta() -> None:
    s = saturate_pose(0.0, -0.1, 90.0)
    assert s.ok
    assert not s.saturated
    assert float(s.delta) == pytest.approx(math.pi)
    assert float(s.phi) == pytest.approx(0.1)


# --- plate orientation and corners ------------------------------------------------------


def test_plate_rotations_are_proper() -> None:
    rng = np.random.default_rng(4)
    d, p = rng.uniform(0, 6.3, 20), rng.uniform(0, 0.5, 20)
    for model in ("mirror", "paper"):
        rot = plate_rotation(d, p, model)  # type: ignore[arg-type]
        np.testing.assert_allclose(
            rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-12
        )
        np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    with pytest.raises(ValueError, match="plate model"):
        plate_rotation(0, 0, "tilted")  # type: ignore[arg-type]


def test_delta_zero_lowers_the_east_edge_and_mirror_never_yaws() -> None:
    c = plate_corners(0.0, 10 * DEG, 90.0)  # NE, NW, SW, SE
    assert c[0, 2] < c[1, 2]
    assert c[3, 2] < c[2, 2]
    # Mirror: tilted by 2φ, no yaw — the plate's x axis stays in the xz plane.
    rot = plate_rotation(0.7, 0.2)
    axis = np.array([math.cos(0.7), math.sin(0.7), 0.0])
    normal = rot[:, 2]
    assert math.acos(normal[2]) == pytest.approx(0.4)
    assert np.dot(np.cross([0, 0, 1], normal), axis) == pytest.approx(0.0, abs=1e-12)
    flat = plate_corners(1.3, 0.0, 50.0)
    np.testing.assert_allclose(
        flat[:, :2], [[75, 75], [-75, 75], [-75, -75], [75, -75]], atol=1e-12
    )
    np.testing.assert_allclose(flat[:, 2], 60.0)


def test_paper_model_yaws_the_plate_by_delta() -> None:
    paper = TileGeometry(plate_model="paper")
    c = plate_corners(math.pi / 2, 0.0, 50.0, paper)
    # The plate's NE corner has turned to the NW position.
    np.testing.assert_allclose(c[0, :2], [-75, 75], atol=1e-12)


# --- frames --------------------------------------------------------------------------------


def test_delta_frame_round_trip() -> None:
    d = np.linspace(-7, 7, 29)
    for turns in range(4):
        yaw = turns * math.pi / 2
        back = delta_tile_to_array(delta_array_to_tile(d, yaw), yaw)
        np.testing.assert_allclose(np.cos(back), np.cos(d), atol=1e-12)
        np.testing.assert_allclose(np.sin(back), np.sin(d), atol=1e-12)
        assert np.all((back >= 0) & (back < 2 * math.pi))


def test_tile_to_array_places_and_turns() -> None:
    arr = ArrayGeometry().with_yaws({(1, 1): 1})
    # The SE tile's centre is (130.5, −130.5); its tile +x points north.
    out = tile_to_array([[10.0, 0.0, 5.0]], 1, 1, arr)
    np.testing.assert_allclose(out, [[130.5, -120.5, 5.0]], atol=1e-12)
    np.testing.assert_allclose(tile_to_array([0, 0, 0], 0, 0, arr), [-130.5, 130.5, 0])


def test_corners_in_array_frame_do_not_depend_on_mount_under_mirror_model() -> None:
    rng = np.random.default_rng(5)
    poses = np.stack(
        [rng.uniform(0, 6.28, (2, 2)), rng.uniform(0, 0.2, (2, 2)), rng.uniform(60, 100, (2, 2))],
        axis=-1,
    )
    plain = plate_corners_array(poses, ArrayGeometry())
    turned = plate_corners_array(
        poses, ArrayGeometry().with_yaws({(0, 0): 1, (0, 1): 2, (1, 1): 3})
    )
    np.testing.assert_allclose(turned, plain, atol=1e-9)
    # Labels are array directions: NE has the largest x + y.
    assert np.all(np.argmax(plain[..., 0] + plain[..., 1], axis=-1) == 0)
    with pytest.raises(ValueError, match=r"\(2, 2, 3\)"):
        plate_corners_array(np.zeros((3, 3)), ArrayGeometry())
