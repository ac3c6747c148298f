"""A bank of simulated leg motors: a SimpleFOC-like angle loop on a stepper, 14-bit encoder.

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
:class:`sim.motors.SimMotorDriver` converts between joint angles and the shaft
frame through its (possibly wrong, or identity in raw mode)
:class:`tilenet.motor_driver.Calibration`, exactly as firmware would; the bank
does that conversion for every driver at once (:meth:`SimMotors.store_command`,
:meth:`SimMotors.measured_joints`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tilenet.motor_driver import ENCODER_COUNTS_PER_REV, ENCODER_LSB

__all__ = ["ExternalTorque", "MotorParams", "SimMotors"]

FloatArray = NDArray[np.float64]
#: Three plain floats (one tile's legs).
Vec3 = tuple[float, float, float]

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

_TWO_PI = 2 * math.pi
_TRUE3 = (True, True, True)


def _zero_torque(now: float, q: FloatArray, w: FloatArray) -> FloatArray:
    return np.zeros_like(q)


class SimMotors:
    """A bank of ``n`` simulated motors integrated together in virtual time.

    One bank serves every tile of a virtual array (each tile's
    :class:`sim.motors.SimMotorDriver` owns a slice), so the cost per substep is a fixed
    number of numpy operations on the whole bank, whatever the number of
    tiles — never a Python call per tile.

    The per-tile work of a setpoint tick is deferred to the bank, too: a
    driver's command only stores the joint-frame target
    (:meth:`store_command`, a few list writes); the bank converts every stored command to the
    controller's shaft frame in one vectorised step just before it next
    integrates (or before anything reads or changes the state it depends on).
    The bank's state does not change between a command and that conversion,
    so the result is the same, bit for bit, as converting at once. Likewise
    the encoder readings through each driver's calibration are computed for
    the whole bank once per integrated interval and handed out as slices.

    State arrays (``q``, ``w``, ``target_shaft``, ``velocity_ff``,
    ``integral``, ``energised``, ``encoder_offset``, ``encoder_direction``)
    are live: read them, or write into them in place between calls (each
    access first applies the stored commands, so the order of operations is
    kept).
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
        self._q = self._vector("start_angles", start_angles, 0.0)
        self._w = np.zeros(n)
        self._offset = np.mod(self._vector("encoder_offset", encoder_offset, 0.0), 2 * np.pi)
        self._direction = self._vector("encoder_direction", encoder_direction, 1.0)
        if not np.all(np.isin(self._direction, (-1.0, 1.0))):
            raise ValueError(
                f"SimMotors.encoder_direction: expected ±1, got {self._direction.tolist()}"
            )
        self._target = self.shaft_measured()
        self._ff = np.zeros(n)
        self._integral = np.zeros(n)
        self._energised = np.zeros(n, dtype=bool)
        self.last_torque = np.zeros(n)
        # Joint-frame calibration of each motor (its driver's), for the batched
        # command conversion and readings: joint = dir·(raw − zero), wrapped.
        self._cal_zero = np.zeros(n)
        self._cal_dir = np.ones(n)
        # Stored commands (joint frame) not yet converted to the shaft frame.
        self._cmd_theta: list[float] = [0.0] * n
        self._cmd_ff: list[float] = [0.0] * n
        self._cmd_on: list[bool] = [False] * n
        self._n_cmd = 0
        # Measured joint angles of every motor at the current step (None: stale).
        self._joints: FloatArray | None = None
        # The last ``now`` advance() saw: the drivers of a bank all call with the
        # same now in a tick, and only the first needs to work it out.
        self._last_now = math.nan

    def _vector(self, name: str, value: ArrayLike | None, default: float) -> FloatArray:
        if value is None:
            return np.full(self.n, default)
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
        if arr.shape != (self.n,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"SimMotors.{name}: expected {self.n} finite values, got {value!r}")
        return arr.copy()

    # --- live state (each access applies stored commands first) -----------------

    def _touch(self) -> None:
        """Before the state is read or written from outside: apply commands, drop caches."""
        if self._n_cmd:
            self._apply_commands()
        self._joints = None

    @property
    def q(self) -> FloatArray:
        """True joint angles, rad (live)."""
        self._touch()
        return self._q

    @property
    def w(self) -> FloatArray:
        """True joint velocities, rad/s (live)."""
        self._touch()
        return self._w

    @property
    def encoder_offset(self) -> FloatArray:
        """Hidden encoder mounting offset, rad (``shaft = offset + direction·q``)."""
        self._touch()
        return self._offset

    @property
    def encoder_direction(self) -> FloatArray:
        """Hidden encoder mounting direction, ±1."""
        self._touch()
        return self._direction

    @property
    def target_shaft(self) -> FloatArray:
        """Position targets, rad (multi-turn shaft frame)."""
        self._touch()
        return self._target

    @property
    def velocity_ff(self) -> FloatArray:
        """Velocity feed-forward, rad/s (shaft frame)."""
        self._touch()
        return self._ff

    @property
    def integral(self) -> FloatArray:
        """Velocity-loop integrator state, N·m."""
        self._touch()
        return self._integral

    @property
    def energised(self) -> NDArray[np.bool_]:
        """Which motors are energised."""
        self._touch()
        return self._energised

    @property
    def time(self) -> float:
        """Virtual time the state is integrated to, s."""
        return self._t0 + self._steps * self.params.substep

    def shaft_true(self, index: slice = _ALL) -> FloatArray:
        """True multi-turn shaft angles, rad (encoder frame), of motors ``index``."""
        return self._offset[index] + self._direction[index] * self._q[index]

    def counts_multiturn(self, index: slice = _ALL) -> NDArray[np.int64]:
        """Encoder counts including full turns (what SimpleFOC tracks)."""
        return np.floor(self.shaft_true(index) / ENCODER_LSB).astype(np.int64)

    def shaft_measured(self, index: slice = _ALL) -> FloatArray:
        """Quantised multi-turn shaft angles the controller sees, rad."""
        return np.floor(self.shaft_true(index) / ENCODER_LSB) * ENCODER_LSB

    def counts(self, index: slice = _ALL) -> NDArray[np.int64]:
        """AS5048A readings, 0..16383 per motor."""
        return np.mod(self.counts_multiturn(index), ENCODER_COUNTS_PER_REV)

    # --- batched command conversion and readings ---------------------------------

    def _apply_commands(self) -> None:
        """Convert every stored command to the shaft frame, relative to the measured angle.

        Elementwise the same arithmetic, in the same order, as converting each
        command on floats when it arrives (so bit-identical results).
        """
        if self.n <= _SCALAR_MAX_MOTORS:
            self._apply_commands_scalar()
            return
        on = np.array(self._cmd_on, dtype=bool)
        theta = np.array(self._cmd_theta, dtype=np.float64)
        ff = np.array(self._cmd_ff, dtype=np.float64)
        self._cmd_on = [False] * self.n
        self._n_cmd = 0
        shaft = np.floor((self._offset + self._direction * self._q) / ENCODER_LSB) * ENCODER_LSB
        cal_dir = self._cal_dir
        # joint angle of the measured shaft (joint_from_raw, wrapped to [−π, π))
        joint = (cal_dir * (shaft - self._cal_zero) + math.pi) % _TWO_PI - math.pi
        target = shaft + cal_dir * (theta - joint)
        shaft_ff = cal_dir * ff
        if on.all():
            self._target[:] = target
            self._ff[:] = shaft_ff
        else:
            np.copyto(self._target, target, where=on)
            np.copyto(self._ff, shaft_ff, where=on)

    def _apply_commands_scalar(self) -> None:
        """:meth:`_apply_commands` on Python floats, for small banks (numpy's overhead)."""
        on, theta, ff = self._cmd_on, self._cmd_theta, self._cmd_ff
        self._cmd_on = [False] * self.n
        self._n_cmd = 0
        q, off, d = self._q.tolist(), self._offset.tolist(), self._direction.tolist()
        zero, cal_dir = self._cal_zero.tolist(), self._cal_dir.tolist()
        target, shaft_ff = self._target.tolist(), self._ff.tolist()
        lsb, pi, floor = ENCODER_LSB, math.pi, math.floor
        for i in range(self.n):
            if on[i]:
                shaft = floor((off[i] + d[i] * q[i]) / lsb) * lsb
                joint = (cal_dir[i] * (shaft - zero[i]) + pi) % _TWO_PI - pi
                target[i] = shaft + cal_dir[i] * (theta[i] - joint)
                shaft_ff[i] = cal_dir[i] * ff[i]
        self._target[:] = target
        self._ff[:] = shaft_ff

    def _measure_joints(self) -> FloatArray:
        """Every motor's encoder reading through its calibration, rad (cached per step).

        Stored commands do not change a reading, so they stay stored.
        """
        if self.n <= _SCALAR_MAX_MOTORS:
            q, off, d = self._q.tolist(), self._offset.tolist(), self._direction.tolist()
            zero, cal_dir = self._cal_zero.tolist(), self._cal_dir.tolist()
            lsb, pi, floor = ENCODER_LSB, math.pi, math.floor
            out = []
            for i in range(self.n):
                raw = (floor((off[i] + d[i] * q[i]) / lsb) * lsb) % _TWO_PI
                out.append((cal_dir[i] * (raw - zero[i]) + pi) % _TWO_PI - pi)
            joints = np.array(out)
        else:
            shaft = np.floor((self._offset + self._direction * self._q) / ENCODER_LSB)
            raw = (shaft * ENCODER_LSB) % _TWO_PI
            joints = (self._cal_dir * (raw - self._cal_zero) + math.pi) % _TWO_PI - math.pi
        joints.setflags(write=False)
        self._joints = joints
        return joints

    def set_calibration(self, index: slice, zero: FloatArray, direction: FloatArray) -> None:
        """Install a driver's calibration for motors ``index`` (after its earlier commands):
        zero offsets rad, directions ±1 (``joint = direction·(raw − zero)``, wrapped)."""
        self._touch()
        self._cal_zero[index] = zero
        self._cal_dir[index] = direction

    def measured_joints(self, now: float) -> FloatArray:
        """Every motor's encoder reading through its calibration at ``now``, rad,
        read-only (integrated to ``now`` first; computed once per step)."""
        if now != self._last_now:
            self.advance(now)
        joints = self._joints
        if joints is None:
            joints = self._measure_joints()
        return joints

    def all_energised(self, index: slice) -> bool:
        """Whether every motor in ``index`` is energised."""
        return bool(np.all(self._energised[index]))

    # --- integration ---------------------------------------------------------------

    def advance(self, now: float) -> None:
        """Integrate to the last substep boundary at or before ``now`` (s)."""
        if now == self._last_now:
            return
        self._last_now = now
        p = self.params
        dt = p.substep
        n_target = math.floor((now - self._t0) / dt + 1e-9)
        if n_target <= self._steps:
            return
        if self._n_cmd:
            self._apply_commands()  # targets only: the cached readings stand
        if self.n <= _SCALAR_MAX_MOTORS:
            self._joints = None
            self._advance_scalar(n_target)
            return
        if self.external_torque is _zero_torque and n_target > self._steps + 1:
            # At rest a bank sits on an exact fixed point of its (deterministic,
            # unforced) substep: one substep that changes nothing means none will.
            q0, w0, i0 = self._q.copy(), self._w.copy(), self._integral.copy()
            self._advance_vector(self._steps + 1)
            if (
                np.array_equal(q0, self._q)
                and np.array_equal(w0, self._w)
                and np.array_equal(i0, self._integral)
            ):
                self._steps = n_target
                return  # nothing moved: the cached readings (self._joints) stand
        self._joints = None
        self._advance_vector(n_target)

    def _advance_vector(self, n_target: int) -> None:
        """:meth:`advance` for a bank: a fixed set of in-place numpy operations per substep."""
        p = self.params
        dt = p.substep
        lsb = ENCODER_LSB
        n = self.n
        ext = None if self.external_torque is _zero_torque else self.external_torque
        all_on = bool(self._energised.all())
        off = ~self._energised
        offset, direction = self._offset, self._direction
        q, w, integral = self._q, self._w, self._integral
        target, ff = self._target, self._ff
        gain_dt = dt / p.inertia
        tlim, vlim = p.torque_limit, p.velocity_limit
        ap, vp, vi_dt, damp, bw = p.angle_p, p.vel_p, p.vel_i * dt, p.damping, p.setpoint_weight
        # Scratch buffers, per call (not per substep); tau is handed out as last_torque.
        shaft = np.empty(n)
        w_set = np.empty(n)
        w_now = np.empty(n)
        tmp = np.empty(n)
        tau = np.empty(n)
        mul, add, sub = np.multiply, np.add, np.subtract
        floor, vmax, vmin = np.floor, np.maximum, np.minimum
        for step in range(self._steps, n_target):
            # The controller works on the sensor's angle, so in the shaft frame:
            # shaft_meas = floor((offset + direction·q) / lsb)·lsb
            mul(direction, q, out=shaft)
            add(offset, shaft, out=shaft)
            shaft /= lsb
            floor(shaft, out=shaft)
            shaft *= lsb
            # w_set = clip(angle_p·(target − shaft_meas) + ff, ±vlim)
            sub(target, shaft, out=w_set)
            w_set *= ap
            w_set += ff
            vmin(vmax(w_set, -vlim, out=w_set), vlim, out=w_set)
            mul(direction, w, out=w_now)
            # integral = clip(integral + vel_i·dt·(w_set − w_now), ±tlim)
            sub(w_set, w_now, out=tmp)
            tmp *= vi_dt
            integral += tmp
            vmin(vmax(integral, -tlim, out=integral), tlim, out=integral)
            # tau = clip(vel_p·(b·w_set − w_now) + integral, ±tlim)
            mul(w_set, bw, out=tau)
            tau -= w_now
            tau *= vp
            tau += integral
            vmin(vmax(tau, -tlim, out=tau), tlim, out=tau)
            if not all_on:
                tau[off] = 0.0
                integral[off] = 0.0
            tau *= direction
            # w += (tau − damping·w + tau_ext)·dt/J ; q += w·dt
            mul(damp, w, out=tmp)
            sub(tau, tmp, out=tmp)
            if ext is not None:
                t = self._t0 + step * dt
                tmp += np.asarray(ext(t, q, w), dtype=np.float64)
            tmp *= gain_dt
            w += tmp
            mul(w, dt, out=tmp)
            q += tmp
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
        q = self._q.tolist()
        w = self._w.tolist()
        integral = self._integral.tolist()
        target = self._target.tolist()
        ff = self._ff.tolist()
        offset = self._offset.tolist()
        direction = self._direction.tolist()
        on = self._energised.tolist()
        tau = self.last_torque.tolist()
        tau_ext = [0.0] * n
        floor = math.floor
        for step in range(self._steps, n_target):
            if ext is not None:
                self._q[:] = q
                self._w[:] = w
                tau_ext = np.asarray(ext(self._t0 + step * dt, self._q, self._w), float).tolist()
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
        self._q[:] = q
        self._w[:] = w
        self._integral[:] = integral
        self.last_torque = np.array(tau)
        self._steps = n_target

    # --- commands ------------------------------------------------------------------

    def store_command(self, first: int, theta: Vec3, velocity_ff: Vec3, now: float) -> None:
        """A driver's joint-frame command for motors ``first .. first+2`` at ``now``:
        θ rad and feed-forward rad/s under its calibration, already validated.

        The bank integrates to ``now`` first (the first driver with a new ``now``
        does it for all), ignores the command if any of the three is de-energised,
        and converts every stored command to the shaft frame in one step before it
        next integrates (relative to the measured angle, see :meth:`_apply_commands`).
        """
        if now != self._last_now:
            self.advance(now)
        on = self._energised
        if not (on[first] and on[first + 1] and on[first + 2]):
            return
        end = first + 3
        self._cmd_theta[first:end] = theta
        self._cmd_ff[first:end] = velocity_ff
        self._cmd_on[first:end] = _TRUE3
        self._n_cmd += 1

    def set_target(
        self, index: slice, shaft_target: FloatArray, shaft_velocity_ff: FloatArray
    ) -> None:
        """Position target (rad, multi-turn shaft frame) and velocity feed-forward (rad/s)."""
        self._touch()
        self._target[index] = shaft_target
        self._ff[index] = shaft_velocity_ff

    def set_energised(self, index: slice, on: bool) -> None:
        """Enable or disable the motors in ``index``; energising holds the measured angle."""
        self._touch()
        if on:
            newly = ~self._energised[index]
            meas = self.shaft_measured(index)
            tgt = self._target[index]
            tgt[newly] = meas[newly]
            self._target[index] = tgt
            ff = self._ff[index]
            ff[newly] = 0.0
            self._ff[index] = ff
        self._energised[index] = on
        if not on:
            self._integral[index] = 0.0
