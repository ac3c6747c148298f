"""Simulated motors (sim.motors): response, limits, encoder, calibration, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.motors import MotorParams, SimMotorDriver, SimMotors
from tilenet.aliases import NEUTRAL_POSE
from tilenet.motor_driver import (
    ENCODER_COUNTS_PER_REV,
    ENCODER_LSB,
    Calibration,
    CalibrationError,
    MotorDriver,
    MotorDriverError,
    joint_from_raw,
    raw_from_joint,
)

ZERO = np.zeros(3)


def energised_driver(**kwargs: object) -> SimMotorDriver:
    drv = SimMotorDriver(SimMotors(3, **kwargs))  # type: ignore[arg-type]
    drv.energise(True, 0.0)
    return drv


def test_sim_driver_implements_protocol() -> None:
    assert isinstance(SimMotorDriver(), MotorDriver)


def test_step_settles_within_two_counts() -> None:
    drv = energised_driver()
    target = np.array([0.5, 1.2, 0.05])
    drv.command(target, ZERO, 0.0)
    errors = []
    for t in np.arange(0.01, 2.0, 0.01):
        errors.append(np.abs(drv.true_angles(float(t)) - target) / ENCODER_LSB)
    err = np.array(errors)
    settled = np.all(err <= 2.0, axis=1)
    first = int(np.argmax(settled))
    assert settled[first]
    assert np.all(settled[first:]), "stays settled"
    # from the angle P of 20 1/s: about 0.4 s to come within two counts of 1.2 rad
    assert 0.2 <= (first + 1) * 0.01 <= 0.8
    assert np.all(np.abs(drv.read_angles(2.0) - target) <= 2 * ENCODER_LSB)


def test_velocity_limit_holds() -> None:
    params = MotorParams(velocity_limit=3.0)
    drv = energised_driver(params=params)
    drv.command(np.array([2.0, -2.0, 0.5]), ZERO, 0.0)
    speeds = []
    for t in np.arange(0.001, 1.5, 0.001):
        drv.true_angles(float(t))
        speeds.append(np.abs(drv.bank.w).copy())
    peak = np.max(speeds, axis=0)
    assert peak[0] == pytest.approx(3.0, rel=0.02)
    assert np.all(peak <= 3.0 * 1.02)


def test_torque_limit_holds_and_overload_backdrives() -> None:
    params = MotorParams(torque_limit=0.2)
    load = np.array([0.1, 0.19, 0.3])  # N·m; the last exceeds the limit

    def external(now: float, q: np.ndarray, w: np.ndarray) -> np.ndarray:
        return -load

    drv = energised_driver(params=params, external_torque=external, start_angles=[0.5] * 3)
    drv.command(np.full(3, 0.5), ZERO, 0.0)
    torques = []
    for t in np.arange(0.001, 2.0, 0.001):
        drv.true_angles(float(t))
        torques.append(drv.bank.last_torque.copy())
    tau = np.array(torques)
    assert np.abs(tau).max() <= 0.2 + 1e-12
    q = drv.true_angles(2.0)
    assert np.all(np.abs(q[:2] - 0.5) <= 2 * ENCODER_LSB)  # held (integrator)
    np.testing.assert_allclose(tau[-1, :2], load[:2], rtol=0.02)
    # the overloaded leg is pushed back at (0.3 − 0.2)/J: far from its target
    assert q[2] < 0.5 - 10.0


def test_external_torque_steady_state_error_matches_gains() -> None:
    params = MotorParams(vel_i=0.0)
    tau_ext = 0.05
    drv = energised_driver(params=params, external_torque=lambda now, q, w: np.full(3, -tau_ext))
    drv.command(np.full(3, 0.3), ZERO, 0.0)
    err = 0.3 - drv.true_angles(3.0)
    expected = tau_ext / (params.setpoint_weight * params.vel_p * params.angle_p)  # 0.125 rad
    np.testing.assert_allclose(err, expected, atol=2 * ENCODER_LSB)
    assert expected > 100 * ENCODER_LSB  # the check is not lost in quantisation


def test_encoder_quantisation_and_counts() -> None:
    drv = energised_driver()
    drv.command(np.array([0.123456, 0.654321, 1.0]), ZERO, 0.0)
    for t in (0.05, 0.1, 0.37, 1.0):
        raw = drv.read_raw_angles(t)
        counts = drv.read_counts(t)
        assert counts.dtype.kind == "i"
        assert np.all((counts >= 0) & (counts < ENCODER_COUNTS_PER_REV))
        np.testing.assert_array_equal(raw, counts * ENCODER_LSB)
        true = drv.true_angles(t)
        # floor quantisation: reading at most one count below the truth
        assert np.all((true - raw >= 0) & (true - raw < ENCODER_LSB))


def test_deterministic_in_virtual_time() -> None:
    def run(step: float, vector: bool) -> np.ndarray:
        n = 15 if vector else 3
        bank = SimMotors(n, external_torque=lambda now, q, w: -0.02 * np.sin(5 * now) * np.ones(n))
        drv = SimMotorDriver(bank)
        drv.energise(True, 0.0)
        drv.command(np.array([0.4, 0.8, 0.2]), np.array([0.1, 0.0, -0.1]), 0.0)
        for t in np.arange(step, 1.0 + 1e-9, step):
            drv.read_angles(float(t))
        drv.command(np.array([0.1, 0.1, 0.1]), ZERO, 1.0)
        drv.read_angles(1.5)
        return np.concatenate([bank.q[:3], bank.w[:3]])

    a = run(0.004, vector=False)
    np.testing.assert_array_equal(a, run(0.004, vector=False))
    # same result however the caller slices time, and from the vectorised path
    np.testing.assert_array_equal(a, run(0.1, vector=False))
    np.testing.assert_array_equal(a, run(0.004, vector=True))


def test_calibration_maps_hidden_mounting() -> None:
    offset = np.array([5.0, 2 * math.pi - 1e-4, 1.0])  # the second sits on the 0/2π seam
    direction = np.array([-1.0, 1.0, -1.0])
    bank = SimMotors(3, encoder_offset=offset, encoder_direction=direction)
    drv = SimMotorDriver(bank)  # raw mode
    assert drv.calibration == Calibration.identity()
    raw = drv.read_raw_angles(0.0)
    np.testing.assert_allclose(raw, np.mod(offset, 2 * math.pi), atol=ENCODER_LSB)
    # at a known pose (θ = 0 here) the reading gives the calibration
    cal = Calibration.from_reference(raw, ZERO, direction=(-1, 1, -1))
    drv.set_calibration(cal)
    drv.energise(True, 0.0)
    target = np.array([0.4, 0.9, 1.1])
    drv.command(target, ZERO, 0.0)
    np.testing.assert_allclose(drv.true_angles(2.0), target, atol=2 * ENCODER_LSB)
    np.testing.assert_allclose(drv.read_angles(2.0), target, atol=3 * ENCODER_LSB)
    np.testing.assert_allclose(
        drv.read_angles(2.0), joint_from_raw(drv.read_raw_angles(2.0), cal), atol=1e-12
    )
    np.testing.assert_allclose(
        drv.read_raw_angles(2.0), raw_from_joint(drv.true_angles(2.0), cal), atol=ENCODER_LSB
    )


def test_raw_mode_commands_shaft_angles() -> None:
    bank = SimMotors(3, encoder_offset=[1.0, 1.0, 1.0], encoder_direction=[-1.0, -1.0, -1.0])
    drv = SimMotorDriver(bank)
    drv.energise(True, 0.0)
    drv.command(np.array([0.8, 0.9, 1.0]), ZERO, 0.0)
    # shaft = 1 − q  ⇒  q = 1 − shaft
    np.testing.assert_allclose(drv.true_angles(2.0), [0.2, 0.1, 0.0], atol=2 * ENCODER_LSB)


def test_de_energised_ignores_commands_and_coasts() -> None:
    drv = SimMotorDriver(SimMotors(3, start_angles=[0.3, 0.3, 0.3]))
    assert not drv.energised
    drv.command(np.array([1.0, 1.0, 1.0]), ZERO, 0.0)
    np.testing.assert_array_equal(drv.true_angles(1.0), [0.3, 0.3, 0.3])
    drv.energise(True, 1.0)
    # energising holds where the legs are, not the stale command
    np.testing.assert_allclose(drv.true_angles(2.0), [0.3, 0.3, 0.3], atol=2 * ENCODER_LSB)


def test_shared_bank_drives_tiles_independently() -> None:
    bank = SimMotors(6)
    a, b = SimMotorDriver(bank, 0), SimMotorDriver(bank, 3)
    a.energise(True, 0.0)
    b.energise(True, 0.0)
    a.command(np.array([0.2, 0.2, 0.2]), ZERO, 0.0)
    b.command(np.array([0.7, 0.6, 0.5]), ZERO, 0.0)
    np.testing.assert_allclose(a.true_angles(2.0), [0.2] * 3, atol=2 * ENCODER_LSB)
    np.testing.assert_allclose(b.true_angles(2.0), [0.7, 0.6, 0.5], atol=2 * ENCODER_LSB)
    with pytest.raises(ValueError, match="first"):
        SimMotorDriver(bank, 4)


def test_bad_commands_and_calibration_raise() -> None:
    drv = energised_driver()
    with pytest.raises(MotorDriverError):
        drv.command(np.array([0.1, 0.2]), ZERO, 0.0)
    with pytest.raises(MotorDriverError):
        drv.command(np.array([0.1, math.inf, 0.2]), ZERO, 0.0)
    with pytest.raises(CalibrationError) as info:
        Calibration(direction=(1, 0, 1))
    assert info.value.field == "direction"
    with pytest.raises(ValueError, match="inertia"):
        MotorParams(inertia=0.0)


def test_joint_raw_round_trip() -> None:
    cal = Calibration(zero_offset=(6.2, 0.1, 3.0), direction=(1, -1, -1))
    joint = np.array([0.0, 0.7, 1.2])
    np.testing.assert_allclose(joint_from_raw(raw_from_joint(joint, cal), cal), joint, atol=1e-12)
    assert np.all((raw_from_joint(joint, cal) >= 0) & (raw_from_joint(joint, cal) < 2 * math.pi))


def test_setpoint_loop_reaches_pose_within_two_counts_by_profile_end_plus_1s() -> None:
    from tilenet.geometry import TileGeometry
    from tilenet.kinematics import joint_angles_from_pose
    from tilenet.setpoints import SetpointGenerator

    tile = TileGeometry()
    start = joint_angles_from_pose(*NEUTRAL_POSE, tile).theta
    target = joint_angles_from_pose(2.0, 0.15, 70.0, tile).theta
    drv = SimMotorDriver(SimMotors(3, start_angles=start))
    drv.energise(True, 0.0)
    gen = SetpointGenerator(tile, drv.read_angles(0.0), 0.0)
    traj = gen.move_to(target, 0.0)
    worst_lag = 0.0
    for k in range(int((traj.duration + 1.0) * 250) + 1):
        now = k / 250
        sp = gen.tick(now)
        drv.command(sp.theta, sp.velocity_ff, now)
        worst_lag = max(worst_lag, float(np.abs(drv.read_angles(now) - sp.theta).max()))
    assert np.all(np.abs(drv.read_angles(traj.duration + 1.0) - target) <= 2 * ENCODER_LSB)
    # with feed-forward the legs track the profile closely all along
    assert worst_lag < 0.02
