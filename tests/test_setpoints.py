"""The fixed-rate setpoint generator (tilenet.setpoints): modes, vibration, the guard."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tilenet.setpoints as sp_mod
from tilenet.aliases import NEUTRAL_POSE
from tilenet.geometry import TileGeometry
from tilenet.kinematics import joint_angles_from_pose, pose_from_joint_angles
from tilenet.setpoints import Mode, SetpointError, SetpointFault, SetpointGenerator
from tilenet.trajectory import JointTrajectory, plan_move

TILE = TileGeometry()
LO, HI = TILE.theta_min, TILE.theta_max
PERIOD = 1 / 250


def theta_of(delta: float, phi: float, r: float) -> np.ndarray:
    sol = joint_angles_from_pose(delta, phi, r, TILE)
    assert bool(sol.ok)
    return np.asarray(sol.theta)


FLAT90 = theta_of(*NEUTRAL_POSE)


def run(gen: SetpointGenerator, t0: float, t1: float) -> tuple[np.ndarray, list[sp_mod.Setpoint]]:
    ts = np.arange(t0, t1, PERIOD)
    return ts, [gen.tick(float(t)) for t in ts]


def test_move_emits_trajectory_and_arrives() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    target = theta_of(1.0, 0.2, 70.0)
    traj = gen.move_to(target, 0.0)
    ts, sps = run(gen, 0.0, traj.duration + 0.1)
    for t, sp in zip(ts, sps, strict=True):
        q, v = traj.sample(float(t))
        np.testing.assert_allclose(sp.theta, np.clip(q, LO, HI), atol=1e-12)
        if sp.moving:
            np.testing.assert_allclose(sp.velocity_ff, v, atol=1e-12)
    assert sps[0].moving
    assert not sps[-1].moving
    np.testing.assert_allclose(sps[-1].theta, target)
    np.testing.assert_array_equal(sps[-1].velocity_ff, 0.0)
    assert all(sp.fault is SetpointFault.NONE for sp in sps)


def test_new_move_mid_move_has_no_velocity_jump() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    gen.move_to(theta_of(0.0, 0.0, 120.0), 0.0)
    _, first = run(gen, 0.0, 0.4)
    gen.move_to(theta_of(math.pi, 0.1, 40.0), 0.4)
    _, second = run(gen, 0.4, 3.0)
    vel = np.array([sp.velocity_ff for sp in first + second])
    assert np.abs(vel[len(first) - 1]).max() > 0.5  # really moving at the switch
    # consecutive ticks differ by at most acc_max · period
    assert np.abs(np.diff(vel, axis=0)).max() <= TILE.acc_max * PERIOD * (1 + 1e-9)


def test_out_of_limit_target_is_refused_and_nothing_changes() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    before = gen.trajectory
    with pytest.raises(SetpointError) as info:
        gen.move_to(np.array([0.1, HI + 0.01, 0.2]), 0.0)
    assert info.value.command == "move_to"
    with pytest.raises(SetpointError):
        gen.move_to(np.array([0.1, math.nan, 0.2]), 0.0)
    assert gen.trajectory is before
    np.testing.assert_allclose(gen.tick(1.0).theta, FLAT90)


def test_vibrate_oscillates_r_at_requested_amplitude_and_frequency() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    vib = gen.vibrate(0.0)
    assert vib.amplitude == pytest.approx(10.0)
    ts, sps = run(gen, 0.0, 0.2)
    thetas = np.array([sp.theta for sp in sps])
    _, _, r = pose_from_joint_angles(thetas, TILE)
    np.testing.assert_allclose(r, 90.0 + 10.0 * np.sin(2 * math.pi * 10.0 * ts), atol=1e-3)
    assert all(sp.moving and sp.mode is Mode.VIBRATE for sp in sps)
    # feed-forward is the derivative of the emitted angles (central differences)
    vel = np.array([sp.velocity_ff for sp in sps])
    fd = (thetas[2:] - thetas[:-2]) / (2 * PERIOD)
    assert np.abs(fd - vel[1:-1]).max() < 0.05 * np.abs(vel).max()


@pytest.mark.parametrize("r", [125.0, 4.0])
def test_vibration_amplitude_scaled_to_stay_within_limits(r: float) -> None:
    gen = SetpointGenerator(TILE, theta_of(0.0, 0.0, r), 0.0)
    vib = gen.vibrate(0.0, amplitude=10.0)
    assert 0.0 < vib.amplitude < 10.0
    assert vib.requested_amplitude == 10.0
    _, sps = run(gen, 0.0, 0.25)
    thetas = np.array([sp.theta for sp in sps])
    assert thetas.min() >= LO
    assert thetas.max() <= HI
    # the reduced amplitude is the largest the limits allow: it touches one
    assert min(thetas.min() - LO, HI - thetas.max()) < 0.01
    assert all(sp.fault is SetpointFault.NONE for sp in sps)


def test_vibrate_waits_for_move_then_hold_returns_to_centre() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    target = theta_of(0.0, 0.1, 100.0)
    traj = gen.move_to(target, 0.0)
    vib = gen.vibrate(0.1)
    assert vib.start == pytest.approx(0.1 + plan_move(*traj.sample(0.1), target).duration)
    np.testing.assert_allclose(vib.centre_theta, target)
    ts, sps = run(gen, 0.0, vib.start + 0.5)
    _, _, r = pose_from_joint_angles(np.array([sp.theta for sp in sps]), TILE)
    during = ts >= vib.start
    assert r[during].max() - r[during].min() == pytest.approx(2 * vib.amplitude, rel=0.01)
    assert np.ptp(r[~during][-10:]) < 1.0  # no oscillation while still moving
    gen.hold(vib.start + 0.5)
    _, after = run(gen, vib.start + 0.5, vib.start + 2.0)
    assert not after[-1].moving
    np.testing.assert_allclose(after[-1].theta, target, atol=1e-12)


def test_estop_brakes_at_acc_max_and_latches() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    gen.move_to(theta_of(0.0, 0.0, 125.0), 0.0)
    run(gen, 0.0, 0.5)
    gen.emergency_stop(0.5)
    _, sps = run(gen, 0.5, 2.0)
    vel = np.array([sp.velocity_ff for sp in sps])
    assert np.abs(np.diff(vel, axis=0)).max() <= TILE.acc_max * PERIOD * (1 + 1e-9)
    assert not sps[-1].moving
    assert gen.estopped
    with pytest.raises(SetpointError, match="estop"):
        gen.move_to(FLAT90, 2.0)
    with pytest.raises(SetpointError, match="estop"):
        gen.vibrate(2.0)
    held = sps[-1].theta
    gen.release(2.0)
    assert gen.mode is Mode.HOLD
    np.testing.assert_allclose(gen.tick(2.1).theta, held)
    gen.move_to(FLAT90, 2.1)
    assert gen.mode is Mode.MOVE


def test_estop_during_vibration_holds_last_angles_at_once() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    gen.vibrate(0.0)
    last = gen.tick(0.013)
    gen.emergency_stop(0.014)
    sp = gen.tick(0.014)
    np.testing.assert_array_equal(sp.theta, last.theta)
    assert not sp.moving


def test_guard_holds_last_valid_setpoint_on_out_of_limits() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    gen.move_to(theta_of(0.0, 0.0, 80.0), 0.0)
    good = gen.tick(0.1)
    # Corrupt the internal profile so that it leaves the limits (a bug elsewhere).
    gen._traj = plan_move(good.theta, np.zeros(3), np.array([HI + 0.5, 0.2, 0.2]))
    gen._t_start = 0.1
    sps = [gen.tick(0.1 + k * PERIOD) for k in range(1, 400)]
    thetas = np.array([sp.theta for sp in sps])
    assert thetas.max() <= HI
    faulted = [sp for sp in sps if sp.fault is SetpointFault.OUT_OF_LIMITS]
    assert faulted, "the guard must report the fault"
    np.testing.assert_array_equal(faulted[-1].velocity_ff, 0.0)
    assert not faulted[-1].moving
    # the held angles are the last valid ones, just inside the limit
    assert HI - faulted[-1].theta.max() < 0.05
    assert gen.fault is SetpointFault.OUT_OF_LIMITS
    gen.move_to(FLAT90, 2.0)
    assert gen.fault is SetpointFault.NONE


def test_guard_reports_nan() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    gen.move_to(theta_of(0.0, 0.0, 80.0), 0.0)
    ok = gen.tick(0.004)
    # A corrupted profile (a bug elsewhere) that yields NaN.
    good = gen.trajectory
    nan_knots = np.array(good.q_knots)
    nan_knots[1, :] = np.nan
    gen._traj = JointTrajectory(
        good.t_knots, nan_knots, good.v_knots, good.a_seg, good.q_end, good.duration
    )
    sp = gen.tick(0.008)
    assert sp.fault is SetpointFault.NOT_FINITE
    np.testing.assert_array_equal(sp.theta, ok.theta)
    np.testing.assert_array_equal(sp.velocity_ff, 0.0)
    later = gen.tick(0.012)
    assert np.all(np.isfinite(later.theta))
    assert later.fault is SetpointFault.NOT_FINITE  # latched until a new command


def test_vibration_table_matches_direct_ik() -> None:
    for pose in [NEUTRAL_POSE, (1.0, 0.15, 70.0), (4.0, 0.1, 30.0)]:
        gen = SetpointGenerator(TILE, theta_of(*pose), 0.0)
        vib = gen.vibrate(0.0, amplitude=25.0, frequency=3.0)
        ts = np.arange(0.0, 1 / 3.0, PERIOD / 7)
        thetas = np.array([gen.tick(float(t)).theta for t in ts])
        r = vib.r + vib.amplitude * np.sin(2 * math.pi * 3.0 * ts)
        direct = joint_angles_from_pose(vib.delta, vib.phi, r, TILE).theta
        assert np.abs(thetas - direct).max() < 1e-5


def test_bad_vibrate_arguments_raise() -> None:
    gen = SetpointGenerator(TILE, FLAT90, 0.0)
    with pytest.raises(SetpointError):
        gen.vibrate(0.0, amplitude=-1.0)
    with pytest.raises(SetpointError):
        gen.vibrate(0.0, frequency=200.0)  # above Nyquist at 250 Hz
    assert gen.mode is Mode.HOLD


theta_in_limits = st.tuples(*(st.floats(LO, HI) for _ in range(3))).map(np.array)
command = st.one_of(
    st.tuples(st.just("move"), theta_in_limits),
    st.tuples(st.just("vibrate"), st.floats(0.0, 25.0), st.sampled_from([1.0, 10.0, 50.0])),
    st.tuples(st.just("hold")),
    st.tuples(st.just("estop")),
    st.tuples(st.just("release")),
)
stream = st.lists(st.tuples(st.floats(0.0, 1.5), command), min_size=1, max_size=12)


@given(start=theta_in_limits, commands=stream)
@settings(max_examples=60)
def test_random_command_streams_never_leave_limits(
    start: np.ndarray, commands: list[tuple[float, tuple[object, ...]]]
) -> None:
    gen = SetpointGenerator(TILE, start, 0.0)
    now = 0.0
    for gap, cmd in commands:
        n_ticks = max(1, int(gap / PERIOD))
        for _ in range(n_ticks):
            now += PERIOD
            sp = gen.tick(now)
            assert np.all(np.isfinite(sp.theta))
            assert np.all(np.isfinite(sp.velocity_ff))
            assert sp.theta.min() >= LO
            assert sp.theta.max() <= HI
            # valid commands never need the guard
            assert sp.fault is SetpointFault.NONE
        kind = cmd[0]
        try:
            if kind == "move":
                gen.move_to(cmd[1], now)  # type: ignore[arg-type]
            elif kind == "vibrate":
                gen.vibrate(now, amplitude=cmd[1], frequency=cmd[2])  # type: ignore[arg-type]
            elif kind == "hold":
                gen.hold(now)
            elif kind == "estop":
                gen.emergency_stop(now)
            else:
                gen.release(now)
        except SetpointError:
            assert gen.estopped  # the only refusal valid commands can meet
