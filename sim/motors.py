"""Simulated leg motors: a SimpleFOC-like angle loop on a stepper, with a 14-bit encoder.

Model, per motor (all motors of a bank integrate together, vectorised):

* **Controller** — SimpleFOC's angle mode: an outer proportional loop on the
  *measured* (encoder-quantised) shaft angle gives a velocity set point
  ``ω* = P_angle·(θ* − θ_meas) + ω_ff``, clipped to ``velocity_limit``; an
  inner PI loop on velocity gives the torque ``τ = Kp·(b·ω* − ω) + Ki·∫(ω* − ω)``,
  clipped (with the integrator, against wind-up) to ``torque_limit``
  (current limit × torque constant). ``b`` is the set-point weight (see
  :class:`MotorParams`).
* **Plant** — ``J·ω̇ = τ + τ_ext − b·ω`` for rotor + leg inertia ``J`` (kg·m²)
  and viscous friction ``b`` (N·m·s/rad); ``τ_ext`` from an injectable
  callback (default zero), e.g. the surface load.
* **Encoder** — an AS5048A: the shaft angle floored to 16384 counts per turn.
  The controller tracks full turns (multi-turn angle), the reading is the
  single-turn count.

Integration is semi-implicit Euler at a fixed substep (default 0.5 ms) on a
grid anchored at the bank's start time, up to the ``now`` passed in: the same
calls give the same trajectory, bit for bit, whatever the wall clock does. A
command takes effect at the next substep boundary.

Not modelled: the velocity estimate is the true shaft speed (SimpleFOC
low-pass-filters encoder differences), no stepper detent torque, no
electrical dynamics or back-EMF limit, no missed steps, no encoder noise or
latency, no gear backlash. The inner loop is assumed to run at the substep
rate.

Frames: the bank's state is the true joint angle ``q`` (rad, from the tile
base plane, as the kinematics use). Each motor's encoder is mounted with a
hidden offset and direction: ``shaft = encoder_offset + encoder_direction·q``.
:class:`SimMotorDriver` converts between joint angles and the shaft frame
through its (possibly wrong, or identity in raw mode)
:class:`tilenet.motor_driver.Calibration`, exactly as firmware would.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tilenet.motor_driver import (
    ENCODER_COUNTS_PER_REV,
    ENCODER_LSB,
    Calibration,
    MotorDriverError,
)

__all__ = [
    "ExternalTorque",
    "MotorParams",
    "SimMotorDriver",
    "SimMotors",
]

FloatArray = NDArray[np.float64]

#: ``external_torque(now, joint_angles, joint_velocities) -> torques``: arrays of
#: the bank's size, s / rad / rad/s / N·m, torque positive in +joint direction. The
#: angle and velocity arrays are the live state: read them, do not keep or modify them.
ExternalTorque = Callable[[float, FloatArray, FloatArray], FloatArray]


@dataclass(frozen=True, slots=True)
class MotorParams:
    """Gains and limits of one simulated motor (SI units, joint side).

    Defaults: SimpleFOC's default angle P (20 1/s) and velocity limit (20
    rad/s); the velocity PI is placed for a critically damped inner loop at
    ``√(Ki/J) = 100 rad/s``; 0.4 N·m is about a NEMA 17's holding torque.
    With ``vel_i = 0`` a constant external torque τ leaves a steady-state
    error of ``τ / (setpoint_weight·vel_p·angle_p)`` rad; with the integrator
    it is removed.

    ``setpoint_weight`` b scales the velocity set point in the proportional
    term. SimpleFOC's PID is b = 1 (plain PI), whose zero makes the shaft
    overshoot a velocity step by ~14 % at these gains, past the velocity
    limit. b = 0.5 puts the zero so that the critically damped inner loop
    answers a set-point step as ``1 − e^(−ωn·t)``: no overshoot, so the
    velocity limit holds for the shaft, not only for the set point.
    Disturbance rejection does not depend on b.
    """

    inertia: float = 2e-4
    damping: float = 1e-4
    torque_limit: float = 0.4
    velocity_limit: float = 20.0
    angle_p: float = 20.0
    vel_p: float = 0.04
    vel_i: float = 2.0
    setpoint_weight: float = 0.5
    substep: float = 5e-4

    def __post_init__(self) -> None:
        for name in ("inertia", "torque_limit", "velocity_limit", "angle_p", "substep"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"MotorParams.{name}: expected a finite value > 0, got {value!r}")
        for name in ("damping", "vel_p", "vel_i", "setpoint_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"MotorParams.{name}: expected a finite value ≥ 0, got {value!r}")


_ALL = slice(None)

# Banks up to this size integrate on Python floats (see SimMotors._advance_scalar).
_SCALAR_MAX_MOTORS = 12


def _zero_torque(now: float, q: FloatArray, w: FloatArray) -> FloatArray:
    return np.zeros_like(q)


class SimMotors:
    """A bank of ``n`` simulated motors integrated together in virtual time.

    One bank can serve every tile of a virtual array (each tile's
    :class:`SimMotorDriver` owns a slice), which keeps the per-substep cost
    a few numpy operations regardless of the number of tiles.
    """

    def __init__(
        self,
        n: int = 3,
        params: MotorParams | None = None,
        *,
        start_time: float = 0.0,
        start_angles: ArrayLike | None = None,
        encoder_offset: ArrayLike | None = None,
        encoder_direction: ArrayLike | None = None,
        external_torque: ExternalTorque | None = None,
    ) -> None:
        if n < 1:
            raise ValueError(f"SimMotors: expected n ≥ 1 motors, got {n}")
        self.n = n
        self.params = params or MotorParams()
        self.external_torque: ExternalTorque = external_torque or _zero_torque
        self._t0 = float(start_time)
        self._steps = 0
        self.q = self._vector("start_angles", start_angles, 0.0)
        self.w = np.zeros(n)
        self.encoder_offset = np.mod(self._vector("encoder_offset", encoder_offset, 0.0), 2 * np.pi)
        self.encoder_direction = self._vector("encoder_direction", encoder_direction, 1.0)
        if not np.all(np.isin(self.encoder_direction, (-1.0, 1.0))):
            raise ValueError(
                f"SimMotors.encoder_direction: expected ±1, got {self.encoder_direction.tolist()}"
            )
        self.target_shaft = self.shaft_measured()
        self.velocity_ff = np.zeros(n)
        self.integral = np.zeros(n)
        self.energised = np.zeros(n, dtype=bool)
        self.last_torque = np.zeros(n)

    def _vector(self, name: str, value: ArrayLike | None, default: float) -> FloatArray:
        if value is None:
            return np.full(self.n, default)
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
        if arr.shape != (self.n,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"SimMotors.{name}: expected {self.n} finite values, got {value!r}")
        return arr.copy()

    @property
    def time(self) -> float:
        """Virtual time the state is integrated to, s."""
        return self._t0 + self._steps * self.params.substep

    def shaft_true(self, index: slice = _ALL) -> FloatArray:
        """True multi-turn shaft angles, rad (encoder frame), of motors ``index``."""
        return self.encoder_offset[index] + self.encoder_direction[index] * self.q[index]

    def counts_multiturn(self, index: slice = _ALL) -> NDArray[np.int64]:
        """Encoder counts including full turns (what SimpleFOC tracks)."""
        return np.floor(self.shaft_true(index) / ENCODER_LSB).astype(np.int64)

    def shaft_measured(self, index: slice = _ALL) -> FloatArray:
        """Quantised multi-turn shaft angles the controller sees, rad."""
        return np.floor(self.shaft_true(index) / ENCODER_LSB) * ENCODER_LSB

    def counts(self, index: slice = _ALL) -> NDArray[np.int64]:
        """AS5048A readings, 0..16383 per motor."""
        return np.mod(self.counts_multiturn(index), ENCODER_COUNTS_PER_REV)

    def advance(self, now: float) -> None:
        """Integrate to the last substep boundary at or before ``now`` (s)."""
        p = self.params
        dt = p.substep
        n_target = math.floor((now - self._t0) / dt + 1e-9)
        if n_target <= self._steps:
            return
        if self.n <= _SCALAR_MAX_MOTORS:
            self._advance_scalar(n_target)
            return
        lsb = ENCODER_LSB
        ext = None if self.external_torque is _zero_torque else self.external_torque
        all_on = bool(np.all(self.energised))
        off = ~self.energised
        offset, direction = self.encoder_offset, self.encoder_direction
        q, w, integral = self.q, self.w, self.integral
        target, ff = self.target_shaft, self.velocity_ff
        gain_dt = dt / p.inertia
        tlim, vlim = p.torque_limit, p.velocity_limit
        tau = self.last_torque
        bw = p.setpoint_weight
        for step in range(self._steps, n_target):
            shaft_meas = np.floor((offset + direction * q) / lsb) * lsb
            # The controller works on the sensor's angle, so in the shaft frame.
            w_set = p.angle_p * (target - shaft_meas) + ff
            np.clip(w_set, -vlim, vlim, out=w_set)
            w_now = direction * w
            err = w_set - w_now
            integral += (p.vel_i * dt) * err
            np.clip(integral, -tlim, tlim, out=integral)
            tau = p.vel_p * (bw * w_set - w_now) + integral
            np.clip(tau, -tlim, tlim, out=tau)
            if not all_on:
                tau[off] = 0.0
                integral[off] = 0.0
            tau *= direction
            acc = tau - p.damping * w
            if ext is not None:
                t = self._t0 + step * dt
                acc += np.asarray(ext(t, q, w), dtype=np.float64)
            w += acc * gain_dt
            q += w * dt
        self.last_torque = tau
        self._steps = n_target

    def _advance_scalar(self, n_target: int) -> None:
        """:meth:`advance` for small banks: the same arithmetic on Python floats.

        numpy's per-call overhead dominates for three motors; this path is
        several times faster and gives the same results to the last bit.
        """
        p = self.params
        dt = p.substep
        lsb = ENCODER_LSB
        ext = None if self.external_torque is _zero_torque else self.external_torque
        gain_dt = dt / p.inertia
        tlim, vlim = p.torque_limit, p.velocity_limit
        ap, vp, vi_dt, damp = p.angle_p, p.vel_p, p.vel_i * dt, p.damping
        bw = p.setpoint_weight
        n = self.n
        q = self.q.tolist()
        w = self.w.tolist()
        integral = self.integral.tolist()
        target = self.target_shaft.tolist()
        ff = self.velocity_ff.tolist()
        offset = self.encoder_offset.tolist()
        direction = self.encoder_direction.tolist()
        on = self.energised.tolist()
        tau = self.last_torque.tolist()
        tau_ext = [0.0] * n
        floor = math.floor
        for step in range(self._steps, n_target):
            if ext is not None:
                self.q[:] = q
                self.w[:] = w
                tau_ext = np.asarray(ext(self._t0 + step * dt, self.q, self.w), float).tolist()
            for i in range(n):
                d = direction[i]
                shaft_meas = floor((offset[i] + d * q[i]) / lsb) * lsb
                w_set = min(max(ap * (target[i] - shaft_meas) + ff[i], -vlim), vlim)
                w_now = d * w[i]
                err = w_set - w_now
                if on[i]:
                    integral[i] = min(max(integral[i] + vi_dt * err, -tlim), tlim)
                    t_i = d * min(max(vp * (bw * w_set - w_now) + integral[i], -tlim), tlim)
                else:
                    integral[i] = 0.0
                    t_i = 0.0
                tau[i] = t_i
                w[i] += (t_i - damp * w[i] + tau_ext[i]) * gain_dt
                q[i] += w[i] * dt
        self.q[:] = q
        self.w[:] = w
        self.integral[:] = integral
        self.last_torque = np.array(tau)
        self._steps = n_target

    def set_target(
        self, index: slice, shaft_target: FloatArray, shaft_velocity_ff: FloatArray
    ) -> None:
        """Position target (rad, multi-turn shaft frame) and velocity feed-forward (rad/s)."""
        self.target_shaft[index] = shaft_target
        self.velocity_ff[index] = shaft_velocity_ff

    def set_energised(self, index: slice, on: bool) -> None:
        """Enable or disable the motors in ``index``; energising holds the measured angle."""
        if on:
            newly = ~self.energised[index]
            meas = self.shaft_measured(index)
            tgt = self.target_shaft[index]
            tgt[newly] = meas[newly]
            self.target_shaft[index] = tgt
            ff = self.velocity_ff[index]
            ff[newly] = 0.0
            self.velocity_ff[index] = ff
        self.energised[index] = on
        if not on:
            self.integral[index] = 0.0


class SimMotorDriver:
    """Three motors of a :class:`SimMotors` bank behind the ``MotorDriver`` protocol.

    ``first`` selects motors ``first .. first+2`` of ``bank`` (a new private
    3-motor bank when ``bank`` is ``None``). Angles in and out are joint
    angles under ``calibration`` (rad); ``Calibration.identity()`` is raw mode,
    where they are raw encoder angles.

    Commands are converted to the controller's multi-turn shaft frame
    *relative to the measured angle*, so a zero offset near the 0/2π seam
    never turns into a full revolution.

    For many tiles give every driver a slice of one bank: the first driver to
    call with a new ``now`` integrates all motors (one vectorised step per
    substep), the others find the bank already there. Measured on a loaded
    2-core machine: ~15–30 µs per tile-tick (setpoint tick + command + read)
    with 1024 tiles on one bank, against ~40–115 µs with a private 3-motor
    bank per tile.
    """

    def __init__(
        self,
        bank: SimMotors | None = None,
        first: int = 0,
        calibration: Calibration | None = None,
    ) -> None:
        self.bank = bank if bank is not None else SimMotors(3)
        if not 0 <= first <= self.bank.n - 3:
            raise ValueError(f"SimMotorDriver: expected first in 0..{self.bank.n - 3}, got {first}")
        self._first = first
        self._idx = slice(first, first + 3)
        self.set_calibration(calibration or Calibration.identity())

    @property
    def calibration(self) -> Calibration:
        return self._cal

    def set_calibration(self, cal: Calibration) -> None:
        self._cal = cal
        self._zero_f = [float(z) for z in cal.zero_offset]
        self._dir_f = [float(d) for d in cal.direction]

    @property
    def energised(self) -> bool:
        return bool(np.all(self.bank.energised[self._idx]))

    def energise(self, on: bool, now: float) -> None:
        self.bank.advance(now)
        self.bank.set_energised(self._idx, on)

    def _measured_shaft(self) -> list[float]:
        """Quantised multi-turn shaft angles of this driver's motors (the bank's formula)."""
        bank, i0 = self.bank, self._first
        q = bank.q
        off = bank.encoder_offset
        d = bank.encoder_direction
        lsb = ENCODER_LSB
        floor = math.floor
        # Same arithmetic as SimMotors.shaft_measured, on floats: this runs every tick.
        return [floor((off[i] + d[i] * q[i]) / lsb) * lsb for i in range(i0, i0 + 3)]

    def command(self, theta: FloatArray, velocity_ff: FloatArray, now: float) -> None:
        try:
            t0, t1, t2 = (float(x) for x in theta)
            f0, f1, f2 = (float(x) for x in velocity_ff)
        except (TypeError, ValueError):
            raise MotorDriverError(
                f"command expects theta and velocity_ff of shape (3,), "
                f"got {np.shape(theta)} and {np.shape(velocity_ff)}"
            ) from None
        if not math.isfinite(t0 + t1 + t2 + f0 + f1 + f2):
            raise MotorDriverError(
                f"command expects finite values, got theta={[t0, t1, t2]}, "
                f"velocity_ff={[f0, f1, f2]}"
            )
        bank = self.bank
        bank.advance(now)
        if not bank.energised[self._idx].all():
            return
        shaft = self._measured_shaft()
        zero, dirs = self._zero_f, self._dir_f
        two_pi = 2 * math.pi
        targets = []
        for i, th in enumerate((t0, t1, t2)):
            # joint angle of the measured shaft (joint_from_raw on the single-turn value)
            joint = (dirs[i] * (shaft[i] - zero[i]) + math.pi) % two_pi - math.pi
            targets.append(shaft[i] + dirs[i] * (th - joint))
        bank.target_shaft[self._idx] = targets
        bank.velocity_ff[self._idx] = [dirs[0] * f0, dirs[1] * f1, dirs[2] * f2]

    def read_counts(self, now: float) -> NDArray[np.int64]:
        """Encoder counts 0..16383 of the three motors."""
        self.bank.advance(now)
        return self.bank.counts(self._idx)

    def read_raw_angles(self, now: float) -> FloatArray:
        self.bank.advance(now)
        two_pi = 2 * math.pi
        return np.array([x % two_pi for x in self._measured_shaft()])

    def read_angles(self, now: float) -> FloatArray:
        self.bank.advance(now)
        zero, dirs = self._zero_f, self._dir_f
        two_pi = 2 * math.pi
        # the single-turn reading, then joint_from_raw, on floats
        out = []
        for i, x in enumerate(self._measured_shaft()):
            raw = x % two_pi
            out.append((dirs[i] * (raw - zero[i]) + math.pi) % two_pi - math.pi)
        return np.array(out)

    def true_angles(self, now: float) -> FloatArray:
        """Unquantised joint angles of the simulated legs (rad), for tests and physics."""
        self.bank.advance(now)
        return self.bank.q[self._idx].copy()
