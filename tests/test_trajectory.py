"""Properties of the synchronised motor-angle profiles (tilenet.trajectory)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tilenet.trajectory import (
    DEFAULT_ACC_MAX,
    DEFAULT_VEL_MAX,
    JointTrajectory,
    TrajectoryError,
    min_duration_from_rest,
    plan_hold,
    plan_move,
    plan_stop,
)

VMAX = DEFAULT_VEL_MAX
AMAX = DEFAULT_ACC_MAX
TOL = 1e-9

angles = st.floats(-3.0, 3.0, allow_nan=False)
speeds = st.floats(-VMAX, VMAX, allow_nan=False)
vec_q = st.tuples(angles, angles, angles).map(np.array)
vec_v = st.tuples(speeds, speeds, speeds).map(np.array)
limits = st.tuples(st.floats(0.5, 10.0), st.floats(0.5, 10.0))


def dense(tr: JointTrajectory, n: int = 4001) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ts = np.linspace(0.0, tr.duration * 1.05 + 1e-3, n)
    q, v = tr.sample_many(ts)
    return ts, q, v


def check_limits(tr: JointTrajectory, vmax: float, amax: float, v0: np.ndarray) -> None:
    ts, q, v = dense(tr)
    vlim = max(vmax, float(np.max(np.abs(v0))))
    assert np.all(np.abs(v) <= vlim * (1 + TOL) + TOL)
    dt = np.diff(ts)[:, None]
    acc = np.diff(v, axis=0) / dt
    assert np.all(np.abs(acc) <= amax * (1 + 1e-6) + 1e-6)
    # position continuous: its finite difference is bounded by the speed limit
    dq = np.diff(q, axis=0) / dt
    assert np.all(np.abs(dq) <= vlim * (1 + 1e-6) + 1e-6)


def test_min_duration_closed_form_both_regimes() -> None:
    # triangular: peak sqrt(a d) below vmax
    assert min_duration_from_rest(1.0, 10.0, 1.0) == pytest.approx(2.0)
    # trapezoid: 10 rad at vmax 1, amax 1: 1 s up, 9 s coast, 1 s down
    assert min_duration_from_rest(10.0, 1.0, 1.0) == pytest.approx(11.0)


@given(q0=vec_q, q1=vec_q, lim=limits)
def test_single_leg_from_rest_is_time_optimal(
    q0: np.ndarray, q1: np.ndarray, lim: tuple[float, float]
) -> None:
    vmax, amax = lim
    tr = plan_move(q0, np.zeros(3), q1, vmax, amax)
    # displacements below 1e-12 rad count as none (far below one encoder count)
    expected = max(
        (min_duration_from_rest(float(d), vmax, amax) for d in q1 - q0 if abs(d) > 1e-12),
        default=0.0,
    )
    assert tr.duration == pytest.approx(expected, rel=1e-9, abs=1e-9)


@given(q0=vec_q, v0=vec_v, q1=vec_q, lim=limits)
@settings(max_examples=150)
def test_limits_continuity_arrival_and_sync(
    q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, lim: tuple[float, float]
) -> None:
    vmax, amax = lim
    v0 = np.clip(v0, -vmax, vmax)
    tr = plan_move(q0, v0, q1, vmax, amax)
    check_limits(tr, vmax, amax, v0)
    q_start, v_start = tr.sample(0.0)
    np.testing.assert_allclose(q_start, q0, atol=1e-12)
    np.testing.assert_allclose(v_start, v0, atol=1e-12)
    q_end, v_end = tr.sample(tr.duration)
    np.testing.assert_array_equal(q_end, q1)
    np.testing.assert_array_equal(v_end, 0.0)
    # just before the end every leg is still within reach of the target at the
    # limits (no jump at the end), and after the end nothing moves
    q_b, _ = tr.sample(tr.duration - 1e-7)
    np.testing.assert_allclose(q_b, q1, atol=1e-6)
    # all moving legs finish together: each leg's last motion segment ends at
    # the common duration (a leg already at rest on its target has none)
    for i in range(3):
        moved = abs(q1[i] - q0[i]) > 1e-9 or abs(v0[i]) > 1e-9
        braking_only_hits = abs(q1[i] - q0[i] - v0[i] * abs(v0[i]) / (2 * amax)) < 1e-9
        if moved and not braking_only_hits:
            assert tr.t_knots[i, 3] == pytest.approx(tr.duration, rel=1e-9, abs=1e-9)


@given(q0=vec_q, q1=vec_q, q2=vec_q, frac=st.floats(0.0, 1.0), lim=limits)
@settings(max_examples=150)
def test_blend_mid_move_has_no_velocity_jump(
    q0: np.ndarray,
    q1: np.ndarray,
    q2: np.ndarray,
    frac: float,
    lim: tuple[float, float],
) -> None:
    vmax, amax = lim
    first = plan_move(q0, np.zeros(3), q1, vmax, amax)
    t_switch = frac * first.duration
    q, v = first.sample(t_switch)
    second = plan_move(q, v, q2, vmax, amax)
    q_new, v_new = second.sample(0.0)
    np.testing.assert_allclose(q_new, q, atol=1e-12)
    np.testing.assert_allclose(v_new, v, atol=1e-12)
    # Across the switch the stitched velocity changes by at most amax·dt.
    h = 1e-4
    _, v_before = first.sample(max(t_switch - h, 0.0))
    _, v_after = second.sample(h)
    assert np.all(np.abs(v_after - v_before) <= 2 * amax * h * (1 + 1e-6) + 1e-9)
    check_limits(second, vmax, amax, v)
    np.testing.assert_array_equal(second.sample(second.duration)[0], q2)


def test_moving_away_reverses_and_too_fast_overshoots() -> None:
    # moving away from the target: must brake, reverse, arrive
    tr = plan_move([0.0, 0.0, 0.0], [-2.0, 2.0, 0.0], [1.0, 0.1, 0.0])
    _, q, v = dense(tr)
    assert q[:, 0].min() == pytest.approx(-(2.0**2) / (2 * AMAX), rel=1e-3)
    # leg 1 moves at 2 rad/s toward a target 0.1 rad away: it cannot stop, so
    # it overshoots to its braking point and comes back
    assert q[:, 1].max() == pytest.approx(2.0**2 / (2 * AMAX), rel=1e-3)
    assert v[:, 1].min() < 0
    np.testing.assert_array_equal(tr.sample(tr.duration)[0], [1.0, 0.1, 0.0])


def test_stretched_leg_is_slower_than_its_own_optimum() -> None:
    tr = plan_move([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.2, 0.2, -0.6])
    _, _, v = dense(tr)
    peak = np.abs(v).max(axis=0)
    assert peak[0] == pytest.approx(math.sqrt(AMAX * 1.2), rel=1e-3)
    assert peak[1] < math.sqrt(AMAX * 0.2)
    assert peak[1] < peak[2] < peak[0]


@given(q0=vec_q, v0=vec_v)
def test_stop_brakes_at_acc_max_then_holds(q0: np.ndarray, v0: np.ndarray) -> None:
    tr = plan_stop(q0, v0, AMAX)
    assert tr.duration == pytest.approx(float(np.max(np.abs(v0))) / AMAX)
    check_limits(tr, VMAX, AMAX, v0)
    rest = q0 + v0 * np.abs(v0) / (2 * AMAX)
    np.testing.assert_allclose(tr.q_end, rest)
    for t in (tr.duration, tr.duration + 1.0):
        q, v = tr.sample(t)
        np.testing.assert_allclose(q, rest)
        np.testing.assert_array_equal(v, 0.0)


def test_hold_and_after_end_sampling() -> None:
    tr = plan_hold([0.1, 0.2, 0.3])
    assert tr.duration == 0.0
    q, v = tr.sample(5.0)
    np.testing.assert_array_equal(q, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(v, 0.0)
    with pytest.raises(ValueError, match="read-only"):
        tr.q_end[0] = 1.0


def test_sample_into_matches_sample_many() -> None:
    tr = plan_move([0.0, 0.3, 1.0], [0.5, -0.5, 0.0], [1.0, 0.0, 0.2])
    ts = np.linspace(-0.1, tr.duration + 0.1, 97)
    qm, vm = tr.sample_many(ts)
    q = np.empty(3)
    v = np.empty(3)
    for j, t in enumerate(ts):
        tr.sample_into(float(t), q, v)
        np.testing.assert_allclose(q, qm[j], atol=1e-12)
        np.testing.assert_allclose(v, vm[j], atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"q0": [0.0, 0.0]}, "q0"),
        ({"v0": [0.0, math.nan, 0.0]}, "v0"),
        ({"q1": [[0.0, 0.0, 0.0]]}, "q1"),
        ({"vel_max": 0.0}, "vel_max"),
        ({"acc_max": -1.0}, "acc_max"),
    ],
)
def test_bad_inputs_raise_typed_error(kwargs: dict[str, object], field: str) -> None:
    args: dict[str, object] = {"q0": [0.0] * 3, "v0": [0.0] * 3, "q1": [1.0] * 3}
    args.update(kwargs)
    with pytest.raises(TrajectoryError) as info:
        plan_move(**args)  # type: ignore[arg-type]
    assert info.value.field == field
