"""Time-optimal, synchronised motion profiles in motor-angle space.

Units: angles in rad, velocities in rad/s, accelerations in rad/s², times in s
relative to the start of the profile. Everything is per leg, shape ``(3,)``
(leg order as in :class:`tilenet.geometry.TileGeometry`). Pure numpy, no clock:
the caller keeps the start time and asks for ``sample(now - start)``.

Theory of operation
-------------------
Each leg gets a bang-coast-bang profile from its current state ``(q0, v0)`` to
rest at ``q1``: phase 1 at constant acceleration ±a from ``v0`` to a coast
speed ``vc`` (toward the target), phase 2 coasting at ``vc``, phase 3
decelerating at ``a`` to rest exactly at ``q1``. The direction of travel is
that of ``q1`` seen from the point where the leg would stop if braked at
``a`` now, so a leg moving away from its target, or too fast to stop before
it, first brakes (and, if needed, reverses) within phase 1 — that is the
time-optimal choice. The smallest duration uses the largest coast speed,
``min(vel_max, peak)``; the legs are then *synchronised* by giving every leg
the duration of the slowest one and solving each leg's coast speed for that
duration (the duration is strictly decreasing in the coast speed, so the
solution is unique and never exceeds the limits: stretching only lowers
``vc``).

A new command mid-move is planned from ``(q, v) = old.sample(t)``: the new
profile starts at exactly that state, so position and velocity are continuous
across the switch. :func:`plan_stop` brakes every leg at ``acc_max`` from its
current velocity and then holds.

The only case a leg cannot be stretched is when braking at ``a`` ends exactly
on the target (no coasting distance left); that leg then arrives early and
holds, which is the only way to arrive without exceeding ``acc_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_ACC_MAX",
    "DEFAULT_VEL_MAX",
    "JointTrajectory",
    "TrajectoryError",
    "min_duration_from_rest",
    "plan_hold",
    "plan_move",
    "plan_stop",
]

#: Default motor speed limit, rad/s (20π/9).
DEFAULT_VEL_MAX: Final[float] = 20 * math.pi / 9
#: Default motor acceleration limit, rad/s² (5π/6).
DEFAULT_ACC_MAX: Final[float] = 5 * math.pi / 6

_N_LEGS: Final[int] = 3
# Segments per leg: accelerate, coast, decelerate, hold (the hold has no end).
_N_SEG: Final[int] = 4
# Below this a distance (rad) or speed (rad/s) counts as zero; far below one
# encoder count (2π/16384 ≈ 3.8e-4 rad).
_EPS: Final[float] = 1e-12

FloatArray = NDArray[np.float64]


class TrajectoryError(ValueError):
    """A profile was requested with inputs that cannot describe a motion.

    ``field`` names the argument, ``expected`` says what was required and
    ``got`` what arrived.
    """

    def __init__(self, field: str, expected: str, got: object) -> None:
        self.field = field
        self.expected = expected
        self.got = got
        super().__init__(f"{field}: expected {expected}, got {got!r}")


@dataclass(frozen=True, slots=True, eq=False)
class JointTrajectory:
    """A piecewise-constant-acceleration profile for the three legs.

    ``t_knots[i, k]`` is the start time (s) of segment ``k`` of leg ``i``;
    ``q_knots``/``v_knots`` the position (rad) and velocity (rad/s) there;
    ``a_seg`` the constant acceleration (rad/s²) during it. The last segment
    holds ``q_end`` at rest forever. ``duration`` is when the last leg comes to
    rest (s). Arrays are read-only.
    """

    t_knots: FloatArray
    q_knots: FloatArray
    v_knots: FloatArray
    a_seg: FloatArray
    q_end: FloatArray
    duration: float
    _rows: tuple[tuple[tuple[float, ...], ...], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Per leg (t, q, v, a) knots as Python floats: sampling three legs from
        # tuples is several times cheaper than numpy element access, every tick.
        rows = tuple(
            (
                tuple(self.t_knots[i].tolist()),
                tuple(self.q_knots[i].tolist()),
                tuple(self.v_knots[i].tolist()),
                tuple(self.a_seg[i].tolist()),
            )
            for i in range(_N_LEGS)
        )
        object.__setattr__(self, "_rows", rows)

    def sample(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Position (rad) and velocity (rad/s) of each leg at ``t`` s after the start.

        ``t`` below 0 is treated as 0; after ``duration`` the result is
        ``(q_end, 0)``. Returns two new ``(3,)`` arrays.
        """
        q = np.empty(_N_LEGS)
        v = np.empty(_N_LEGS)
        self.sample_into(t, q, v)
        return q, v

    def sample_into(self, t: float, q_out: FloatArray, v_out: FloatArray) -> None:
        """As :meth:`sample`, writing into caller-owned ``(3,)`` arrays (no allocation)."""
        if t >= self.duration:
            q_out[:] = self.q_end
            v_out[:] = 0.0
            return
        q_out[:], v_out[:] = self.sample_floats(t)

    def sample_floats(self, t: float) -> tuple[list[float], list[float]]:
        """As :meth:`sample`, as two lists of three Python floats (the cheapest form)."""
        if t >= self.duration:
            return self.q_end.tolist(), [0.0, 0.0, 0.0]
        t = max(t, 0.0)
        qs = []
        vs = []
        for tk, qk, vk, ak in self._rows:
            k = 3 if t >= tk[3] else 2 if t >= tk[2] else 1 if t >= tk[1] else 0
            dt = t - tk[k]
            a = ak[k]
            v0 = vk[k]
            qs.append(qk[k] + v0 * dt + 0.5 * a * dt * dt)
            vs.append(v0 + a * dt)
        return qs, vs

    def sample_many(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Vectorised :meth:`sample` over times of shape ``(n,)``: returns ``(n, 3)`` arrays."""
        ts = np.maximum(np.asarray(t, dtype=np.float64).reshape(-1), 0.0)
        # index of the segment each (time, leg) falls into
        k = (ts[:, None, None] >= self.t_knots[None, :, :]).sum(axis=2) - 1
        legs = np.arange(_N_LEGS)[None, :]
        dt = ts[:, None] - self.t_knots[legs, k]
        a = self.a_seg[legs, k]
        v0 = self.v_knots[legs, k]
        q = self.q_knots[legs, k] + v0 * dt + 0.5 * a * dt * dt
        v = v0 + a * dt
        after = ts >= self.duration
        q[after] = self.q_end
        v[after] = 0.0
        return q, v

    @property
    def q_start(self) -> FloatArray:
        """Positions at t = 0, rad."""
        return self.q_knots[:, 0]

    @property
    def v_start(self) -> FloatArray:
        """Velocities at t = 0, rad/s."""
        return self.v_knots[:, 0]


def _check_vector(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (_N_LEGS,):
        raise TrajectoryError(name, f"shape ({_N_LEGS},)", arr.shape)
    if not np.all(np.isfinite(arr)):
        raise TrajectoryError(name, "finite values", arr.tolist())
    return arr


def _check_limit(name: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0):
        raise TrajectoryError(name, "a finite value > 0", value)
    return float(value)


def _direction(d: float, v0: float, a: float) -> float:
    """+1/−1: which way to travel after accounting for braking distance; 0: no motion."""
    overshoot = d - v0 * abs(v0) / (2 * a)
    if abs(overshoot) > _EPS:
        return 1.0 if overshoot > 0 else -1.0
    if abs(v0) > _EPS:
        return 1.0 if v0 > 0 else -1.0
    return 0.0


def _min_time(dist: float, u0: float, a: float, vmax: float) -> tuple[float, float]:
    """Minimum duration and its coast speed, in the frame where travel is positive.

    ``dist`` ≥ 0 is the displacement to go, ``u0`` the initial speed along it
    (may be negative: moving away).
    """
    e = dist + u0 * u0 / (2 * a)  # displacement if braked from the peak, counted from v=0
    peak = math.sqrt(max(a * e, 0.0))
    vc = min(peak, vmax)
    return _duration(dist, u0, vc, a), vc


def _duration(dist: float, u0: float, vc: float, a: float) -> float:
    """Duration of the accelerate-coast-brake profile with coast speed ``vc``."""
    if vc <= _EPS:
        return abs(u0) / a
    if vc >= u0:
        d1 = (vc * vc - u0 * u0) / (2 * a)
        t1 = (vc - u0) / a
    else:
        d1 = (u0 * u0 - vc * vc) / (2 * a)
        t1 = (u0 - vc) / a
    coast = max(dist - d1 - vc * vc / (2 * a), 0.0)
    return t1 + coast / vc + vc / a


def _coast_speed_for(dist: float, u0: float, a: float, vmax: float, duration: float) -> float:
    """The coast speed that makes the profile last ``duration`` (≥ the minimum)."""
    t_min, vc_fast = _min_time(dist, u0, a, vmax)
    if duration <= t_min + 1e-15:
        return vc_fast
    if u0 > _EPS:
        # Braking from u0 to a lower coast speed: T = u0/a + c/vc.
        c = dist - u0 * u0 / (2 * a)
        if c <= _EPS:
            return 0.0
        t_at_u0 = u0 / a + c / u0
        if duration >= t_at_u0:
            return min(c / (duration - u0 / a), vc_fast)
    # Accelerating from u0 up to vc: T = (vc − u0)/a + e/vc, smaller root.
    e = dist + u0 * u0 / (2 * a)
    b = a * duration + u0
    disc = max(b * b - 4 * a * e, 0.0)
    # (b − √disc)/2 written via the product of the roots (= a·e): no cancellation
    # when a tiny move is stretched over a long duration.
    denom = b + math.sqrt(disc)
    return min(2 * a * e / denom, vc_fast) if denom > 0 else vc_fast


def _fill_leg(
    i: int,
    q0: float,
    v0: float,
    q1: float,
    s: float,
    vc: float,
    a: float,
    out: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
) -> float:
    """Write leg ``i``'s segments for coast speed ``vc``; return its end time."""
    t_k, q_k, v_k, a_k = out
    u0 = s * v0
    dist = s * (q1 - q0)
    if s == 0.0 or (vc <= _EPS and abs(u0) <= _EPS):
        # Already at rest on the target (to within _EPS): hold the target.
        t_k[i] = 0.0
        q_k[i] = q1
        v_k[i] = 0.0
        a_k[i] = 0.0
        return 0.0
    acc1 = a if vc >= u0 else -a
    t1 = abs(vc - u0) / a
    d1 = (vc * vc - u0 * u0) / (2 * acc1)
    d3 = vc * vc / (2 * a)
    coast = max(dist - d1 - d3, 0.0)
    t2 = coast / vc if vc > _EPS else 0.0
    t3 = vc / a
    t_k[i] = (0.0, t1, t1 + t2, t1 + t2 + t3)
    v_k[i] = (v0, s * vc, s * vc, 0.0)
    a_k[i] = (s * acc1, 0.0, -s * a, 0.0)
    q_k[i] = (q0, q0 + s * d1, q0 + s * (d1 + coast), q1)
    return t1 + t2 + t3


def _freeze(
    arrays: tuple[FloatArray, FloatArray, FloatArray, FloatArray], q_end: FloatArray, dur: float
) -> JointTrajectory:
    for arr in (*arrays, q_end):
        arr.setflags(write=False)
    return JointTrajectory(*arrays, q_end=q_end, duration=dur)


def _empty() -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    return tuple(np.zeros((_N_LEGS, _N_SEG)) for _ in range(4))  # type: ignore[return-value]


def plan_move(
    q0: ArrayLike,
    v0: ArrayLike,
    q1: ArrayLike,
    vel_max: float = DEFAULT_VEL_MAX,
    acc_max: float = DEFAULT_ACC_MAX,
) -> JointTrajectory:
    """Plan a synchronised time-optimal move of the three legs.

    ``q0`` (rad) and ``v0`` (rad/s) are the current state, typically
    ``old.sample(now - start)`` when blending into a new command; ``q1`` (rad)
    the target, reached at rest by every leg at ``duration``. No leg exceeds
    ``vel_max`` (unless it already does at the start, in which case it brakes
    toward ``vel_max`` at ``acc_max``) or ``acc_max``. Limits are *not* the θ
    limits: the caller checks that ``q1`` is reachable.

    Raises :class:`TrajectoryError` for wrong shapes, non-finite values or
    non-positive limits.
    """
    q0a = _check_vector("q0", q0)
    v0a = _check_vector("v0", v0)
    q1a = _check_vector("q1", q1)
    vmax = _check_limit("vel_max", vel_max)
    a = _check_limit("acc_max", acc_max)

    dirs = [_direction(float(q1a[i] - q0a[i]), float(v0a[i]), a) for i in range(_N_LEGS)]
    t_mins = []
    for i, s in enumerate(dirs):
        if s == 0.0:
            t_mins.append(0.0)
            continue
        t_mins.append(_min_time(s * float(q1a[i] - q0a[i]), s * float(v0a[i]), a, vmax)[0])
    duration = max(t_mins)

    out = _empty()
    end = 0.0
    for i, s in enumerate(dirs):
        qi0, vi0, qi1 = float(q0a[i]), float(v0a[i]), float(q1a[i])
        vc = 0.0
        if s != 0.0:
            vc = _coast_speed_for(s * (qi1 - qi0), s * vi0, a, vmax, duration)
        end = max(end, _fill_leg(i, qi0, vi0, qi1, s, vc, a, out))
    return _freeze(out, q1a.copy(), end)


def plan_stop(q0: ArrayLike, v0: ArrayLike, acc_max: float = DEFAULT_ACC_MAX) -> JointTrajectory:
    """Brake each leg at ``acc_max`` from ``(q0, v0)`` to rest, then hold there.

    Legs are not synchronised: each stops as fast as it can (emergency stop).
    ``q_end`` is where each leg comes to rest, rad.
    """
    q0a = _check_vector("q0", q0)
    v0a = _check_vector("v0", v0)
    a = _check_limit("acc_max", acc_max)
    out = _empty()
    t_k, q_k, v_k, a_k = out
    q_end = np.empty(_N_LEGS)
    end = 0.0
    for i in range(_N_LEGS):
        q, v = float(q0a[i]), float(v0a[i])
        t_stop = abs(v) / a
        q_rest = q + v * abs(v) / (2 * a)
        q_end[i] = q_rest
        t_k[i] = (0.0, t_stop, t_stop, t_stop)
        q_k[i] = (q, q_rest, q_rest, q_rest)
        v_k[i] = (v, 0.0, 0.0, 0.0)
        a_k[i] = (-math.copysign(a, v) if t_stop > 0 else 0.0, 0.0, 0.0, 0.0)
        end = max(end, t_stop)
    return _freeze(out, q_end, end)


def plan_hold(q: ArrayLike) -> JointTrajectory:
    """A profile that holds ``q`` (rad) at rest from t = 0."""
    qa = _check_vector("q", q)
    return plan_stop(qa, np.zeros(_N_LEGS), 1.0)


def min_duration_from_rest(distance: float, vel_max: float, acc_max: float) -> float:
    """Closed-form minimum time (s) to move ``|distance|`` rad from rest to rest."""
    d = abs(distance)
    if d * acc_max <= vel_max * vel_max:
        return 2 * math.sqrt(d / acc_max)
    return d / vel_max + vel_max / acc_max
