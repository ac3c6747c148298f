"""Mocap → array calibration on synthetic markers with a known transform and noise."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.motive import BodyPose, SimulatedMotive
from tilenet.motor_driver import CalibrationError as MotorCalibrationError
from tilenet.tracking import (
    CalibrationError,
    MocapCalibrationError,
    NatNetClient,
    NatNetConfig,
    RigidTransform,
    average_position,
    calibrate,
    load_transform,
)


def rotation_from_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    r: np.ndarray = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx
    return r


def tile_centres(n: int = 3, pitch: float = 160.0, height: float = 120.0) -> np.ndarray:
    """Array-frame centres of an n×n array at neutral height, plus raised points."""
    c = (np.arange(n) - (n - 1) / 2) * pitch
    xs, ys = np.meshgrid(c, c)
    flat = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, height)])
    raised = flat[:3] + np.array([0.0, 0.0, 60.0])  # markers on a post: gives 3D spread
    return np.vstack([flat, raised])


def test_recovers_known_3d_transform_with_noise() -> None:
    rng = np.random.default_rng(7)
    truth = RigidTransform(
        rotation_from_axis_angle(np.array([0.2, -0.1, 1.0]), 2.1), np.array([350.0, -80.0, 900.0])
    )
    array_pts = tile_centres(4)
    mocap_pts = truth.inverse().apply(array_pts)
    noise = 0.5  # mm per axis
    noisy = mocap_pts + rng.normal(0.0, noise, mocap_pts.shape)
    result = calibrate(noisy, array_pts)
    assert np.allclose(result.array_from_mocap.rotation, truth.rotation, atol=5e-3)
    assert np.allclose(result.array_from_mocap.translation, truth.translation, atol=2.0)
    # The residual of a least-squares fit with 6 dof over n points is ≈ σ√3·√((n−2)/n).
    expected = noise * math.sqrt(3 * (len(array_pts) - 2) / len(array_pts))
    assert 0.6 * expected < result.rms_mm < 1.4 * expected
    assert result.max_mm >= result.rms_mm
    assert result.n_points == len(array_pts)
    # The fit maps points it never saw.
    probe = np.array([[10.0, 20.0, 130.0], [-200.0, 150.0, 90.0]])
    err = result.array_from_mocap.apply(truth.inverse().apply(probe)) - probe
    assert np.abs(err).max() < 3.0


def test_exact_points_give_zero_residual() -> None:
    truth = RigidTransform.from_yaw(0.7, (1.0, 2.0, 3.0))
    pts = tile_centres(2)
    result = calibrate(truth.inverse().apply(pts), pts)
    assert result.rms_mm < 1e-9
    assert result.max_mm < 1e-9


def test_2d_mode_with_height_offset_and_coplanar_points() -> None:
    rng = np.random.default_rng(3)
    truth = RigidTransform.from_yaw(-1.2, (40.0, -700.0, 15.0))
    array_pts = tile_centres(3)[:9]  # all at one height: coplanar
    noisy = truth.inverse().apply(array_pts) + rng.normal(0.0, 0.3, (9, 3))
    result = calibrate(noisy, array_pts, mode="2d")
    assert result.mode == "2d"
    assert result.array_from_mocap.yaw == pytest.approx(-1.2, abs=3e-3)
    assert result.array_from_mocap.rotation[2, 2] == 1.0
    assert np.allclose(result.array_from_mocap.translation, truth.translation, atol=1.5)
    assert result.rms_mm < 1.0


def test_reflection_is_never_returned() -> None:
    # A mirrored point set has no proper-rotation fit: we get a rotation, and a large residual.
    pts = tile_centres(3)
    mirrored = pts * np.array([1.0, -1.0, 1.0])
    result = calibrate(mirrored, pts)
    assert np.linalg.det(result.array_from_mocap.rotation) == pytest.approx(1.0)
    assert result.max_mm > 50.0


@pytest.mark.parametrize(
    ("mocap", "array", "mode", "match"),
    [
        ([[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [1, 0, 0]], "3d", "≥ 3 points"),
        ([[0, 0, 0]], [[0, 0, 0]], "2d", "≥ 2 points"),
        ([[0, 0, 0], [1, 1, 1], [2, 2, 2]], [[0, 0, 0], [1, 1, 1], [2, 2, 2]], "3d", "one line"),
        ([[5, 5, 0], [5, 5, 9]], [[0, 0, 0], [1, 0, 0]], "2d", "distinct xy"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 0], [1, 0, 0]], "3d", "as many"),
        ([[0, 0], [1, 0], [0, 1]], [[0, 0], [1, 0], [0, 1]], "3d", r"shape \(n, 3\)"),
        ([[0, 0, 0], [1, 0, 0], [0, np.nan, 0]], [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "3d", "finite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "4d", "mode"),
    ],
)
def test_refuses_too_few_or_degenerate_points(
    mocap: list[list[float]], array: list[list[float]], mode: str, match: str
) -> None:
    with pytest.raises(MocapCalibrationError, match=match):
        calibrate(mocap, array, mode=mode)  # type: ignore[arg-type]


def test_mocap_calibration_error_keeps_its_old_name_and_is_not_the_motors() -> None:
    assert CalibrationError is MocapCalibrationError
    assert not issubclass(MocapCalibrationError, MotorCalibrationError)
    assert not issubclass(MotorCalibrationError, MocapCalibrationError)
    with pytest.raises(CalibrationError, match="mocap calibration"):
        calibrate([[0, 0, 0]], [[0, 0, 0]])


def test_save_and_load(tmp_path: Path) -> None:
    truth = RigidTransform.from_yaw(0.3, (1.0, -2.0, 3.0))
    pts = tile_centres(2)
    result = calibrate(truth.inverse().apply(pts), pts)
    path = tmp_path / "calibration.json"
    result.save(path)
    loaded = load_transform(path)
    assert np.allclose(loaded.rotation, truth.rotation)
    assert np.allclose(loaded.translation, truth.translation)
    (tmp_path / "bad.json").write_text(
        '{"rotation": [[2, 0, 0], [0, 1, 0], [0, 0, 1]], "translation_mm": [0, 0, 0]}'
    )
    with pytest.raises(MocapCalibrationError, match="proper rotation"):
        load_transform(tmp_path / "bad.json")
    with pytest.raises(MocapCalibrationError, match="readable JSON"):
        load_transform(tmp_path / "missing.json")


@given(
    axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda a: sum(v * v for v in a) > 0.01),
    angle=st.floats(-math.pi, math.pi),
    shift=st.tuples(*[st.floats(-2000, 2000)] * 3),
)
@settings(max_examples=100)
def test_round_trip_any_transform(
    axis: tuple[float, float, float], angle: float, shift: tuple[float, float, float]
) -> None:
    truth = RigidTransform(rotation_from_axis_angle(np.array(axis), angle), np.array(shift))
    pts = tile_centres(3)
    result = calibrate(truth.inverse().apply(pts), pts)
    assert np.allclose(result.array_from_mocap.rotation, truth.rotation, atol=1e-6)
    assert np.allclose(result.array_from_mocap.translation, truth.translation, atol=1e-5)
    assert result.max_mm < 1e-6


@pytest.mark.asyncio
async def test_procedure_over_natnet_loopback() -> None:
    """Markers at tile centres streamed by a simulated Motive (Y-up, metres, unknown pose);
    averaged through the real client; fitted; then the calibrated client reports
    array coordinates."""
    rng = np.random.default_rng(11)
    # Where the mocap origin sits relative to the array, as a Z-up transform.
    mocap_from_array = RigidTransform.from_yaw(0.4, (-1200.0, 300.0, -50.0))
    array_pts = tile_centres(3)
    mocap_pts = mocap_from_array.apply(array_pts)
    position = [mocap_pts[0]]

    def pose() -> list[BodyPose]:
        p = position[0] + rng.normal(0.0, 0.2, 3)
        return [BodyPose(1, (float(p[0]), float(p[1]), float(p[2])))]

    motive = SimulatedMotive(pose, version=(4, 1), rate_hz=500, mode="unicast")
    async with motive as server:
        cfg = NatNetConfig(
            host="127.0.0.1",
            command_port=server.command_port,
            mode="unicast",
            local="127.0.0.1",
            keepalive_s=0.02,
        )
        async with asyncio.timeout(20):
            measured = []
            async with NatNetClient(cfg, object_id=1) as raw:
                for p in mocap_pts:
                    position[0] = p
                    await asyncio.sleep(0.01)  # let frames of the old point drain
                    await raw.sample()
                    measured.append(await average_position(raw, 20))
            result = calibrate(np.array(measured), array_pts)
            assert result.rms_mm < 0.5
            assert np.allclose(
                result.array_from_mocap.rotation, mocap_from_array.inverse().rotation, atol=1e-3
            )
            position[0] = mocap_from_array.apply([[55.0, -66.0, 120.0]])[0]
            async with NatNetClient(cfg, 1, array_from_mocap=result.array_from_mocap) as calibrated:
                await asyncio.sleep(0.02)
                await calibrated.sample()
                sample = await calibrated.sample()
            assert sample.position == pytest.approx((55.0, -66.0, 120.0), abs=1.5)
