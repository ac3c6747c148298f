"""Simulated motors behind the tile's ``MotorDriver`` protocol.

:class:`SimMotorDriver` is three motors of a :class:`sim.motor_bank.SimMotors`
bank (the motor model, integrated for every leg of an array at once) seen as
the :class:`tilenet.motor_driver.MotorDriver` a tile agent drives: joint
angles in and out under the driver's calibration, exactly as firmware would.
:class:`RecordingDriver` wraps one to log every commanded setpoint.
Both can have motor faults injected (a failed encoder, a jammed leg: see
:mod:`sim.motors_faults`) with :meth:`SimMotorDriver.inject_encoder_fault`,
:meth:`~SimMotorDriver.inject_stall` and :meth:`~SimMotorDriver.clear_motor_faults`.

The bank's classes are re-exported here (``from sim.motors import SimMotors``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sim.motor_bank import ExternalTorque, MotorParams, SimMotors
from sim.motors_faults import InjectedFaults, MotorFaultKind
from tilenet.motor_driver import Calibration, MotorDriverError, joint_from_raw

__all__ = [
    "ExternalTorque",
    "MotorParams",
    "RecordingDriver",
    "SetpointRecord",
    "SimMotorDriver",
    "SimMotors",
]

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]
_TWO_PI = 2 * math.pi


class SimMotorDriver:
    """Three motors of a :class:`SimMotors` bank behind the ``MotorDriver`` protocol.

    ``first`` selects motors ``first .. first+2`` of ``bank`` (a new private
    3-motor bank when ``bank`` is ``None``); the drivers of one bank must own
    disjoint slices. Angles in and out are joint angles under ``calibration``
    (rad); ``Calibration.identity()`` is raw mode, where they are raw encoder
    angles.

    Commands are converted to the controller's multi-turn shaft frame
    *relative to the measured angle*, so a zero offset near the 0/2π seam
    never turns into a full revolution. The conversion is batched by the bank
    (see :class:`SimMotors`): :meth:`command` validates, checks the motors
    are energised and stores the target; the first driver to call with a new
    ``now`` makes the bank convert every stored command and integrate all
    motors. :meth:`read_angles` returns a read-only (3,) slice of the bank's
    readings for the current step.
    """

    def __init__(
        self,
        bank: SimMotors | None = None,
        first: int = 0,
        calibration: Calibration | None = None,
    ) -> None:
        self._bank = bank if bank is not None else SimMotors(3)
        if not 0 <= first <= self._bank.n - 3:
            raise ValueError(
                f"SimMotorDriver: expected first in 0..{self._bank.n - 3}, got {first}"
            )
        self._first = first
        self._idx = slice(first, first + 3)
        #: Motor faults injected into this tile's legs (none at first).
        self.injected = InjectedFaults()
        self.set_calibration(calibration or Calibration.identity())

    # ------------------------------------------------------------------ fault injection

    def inject_encoder_fault(
        self, joint: int, kind: MotorFaultKind = MotorFaultKind.ENCODER_INVALID
    ) -> None:
        """Leg ``joint``'s encoder fails: ENCODER_INVALID (NaN readings) or
        ENCODER_JUMP (readings offset by π/2 from now on)."""
        if kind not in (MotorFaultKind.ENCODER_INVALID, MotorFaultKind.ENCODER_JUMP):
            raise ValueError(
                f"encoder fault: expected ENCODER_INVALID or ENCODER_JUMP, got {kind!r}"
            )
        self.injected.inject(joint, kind)

    def inject_stall(self, joint: int) -> None:
        """Leg ``joint`` jams where it is at the next command and follows no command."""
        self.injected.inject(joint, MotorFaultKind.STALL)

    def inject_motor_fault(self, joint: int, kind: MotorFaultKind) -> None:
        """Any :class:`MotorFaultKind` into leg ``joint`` (NONE clears that leg)."""
        self.injected.inject(joint, kind)

    def clear_motor_faults(self, joint: int | None = None) -> None:
        """Clear the injected faults of leg ``joint`` (every leg when None)."""
        self.injected.clear(joint)

    def _jam(self, theta: Vec3, velocity_ff: Vec3, now: float) -> tuple[Vec3, Vec3]:
        """The command with every jammed leg held at its jam angle, zero feed-forward."""
        inj = self.injected
        self._bank.advance(now)
        th, vf = list(theta), list(velocity_ff)
        for j in inj.stalled:
            raw = inj.jam_raw.get(j)
            if raw is None:
                raw = float(np.mod(self._bank.shaft_measured(self._idx)[j], _TWO_PI))
                inj.jam_raw[j] = raw
            raw3 = np.mod(self._bank.shaft_measured(self._idx), _TWO_PI)
            raw3[j] = raw
            th[j] = float(joint_from_raw(raw3, self._cal)[j])
            vf[j] = 0.0
        return (th[0], th[1], th[2]), (vf[0], vf[1], vf[2])

    @property
    def bank(self) -> SimMotors:
        return self._bank

    @bank.setter
    def bank(self, bank: SimMotors) -> None:
        """Move this driver's slice to another bank (its calibration goes with it)."""
        if not 0 <= self._first <= bank.n - 3:
            raise ValueError(f"SimMotorDriver: bank of {bank.n} motors has no slice {self._idx}")
        self._bank = bank
        self._install_calibration()

    @property
    def calibration(self) -> Calibration:
        return self._cal

    def set_calibration(self, cal: Calibration) -> None:
        self._cal = cal
        self._zero_f = [float(z) for z in cal.zero_offset]
        self._dir_f = [float(d) for d in cal.direction]
        self._install_calibration()

    def _install_calibration(self) -> None:
        self._bank.set_calibration(
            self._idx, np.array(self._zero_f, dtype=np.float64), np.array(self._dir_f)
        )

    @property
    def energised(self) -> bool:
        return self._bank.all_energised(self._idx)

    def energise(self, on: bool, now: float) -> None:
        self._bank.advance(now)
        self._bank.set_energised(self._idx, on)

    def command(self, theta: FloatArray, velocity_ff: FloatArray, now: float) -> None:
        # Plain floats (tolist) for the checks: this runs every tick of every tile.
        th: Any = theta.tolist() if type(theta) is np.ndarray else theta
        vf: Any = velocity_ff.tolist() if type(velocity_ff) is np.ndarray else velocity_ff
        try:
            t0, t1, t2 = th
            f0, f1, f2 = vf
            finite = math.isfinite(t0 + t1 + t2 + f0 + f1 + f2)
        except (TypeError, ValueError):
            raise MotorDriverError(
                f"command expects theta and velocity_ff of shape (3,), "
                f"got {np.shape(theta)} and {np.shape(velocity_ff)}"
            ) from None
        if not finite:
            raise MotorDriverError(
                f"command expects finite values, got theta={[t0, t1, t2]}, "
                f"velocity_ff={[f0, f1, f2]}"
            )
        cmd: Vec3 = (float(t0), float(t1), float(t2))
        cmd_ff: Vec3 = (float(f0), float(f1), float(f2))
        if self.injected.stalled:
            cmd, cmd_ff = self._jam(cmd, cmd_ff, now)
        self._bank.store_command(self._first, cmd, cmd_ff, now)

    def read_counts(self, now: float) -> NDArray[np.int64]:
        """Encoder counts 0..16383 of the three motors (the sensor's register: an
        injected encoder fault shows in the angles, not here)."""
        self._bank.advance(now)
        return self._bank.counts(self._idx)

    def read_raw_angles(self, now: float) -> FloatArray:
        self._bank.advance(now)
        raw: FloatArray = np.mod(self._bank.shaft_measured(self._idx), _TWO_PI)
        if self.injected.encoder:
            return self.injected.falsify(raw, raw=True)
        return raw

    def read_angles(self, now: float) -> FloatArray:
        """Measured joint angles (3,) rad, read-only: the encoders through the calibration
        (falsified by an injected encoder fault)."""
        joints = self._bank.measured_joints(now)[self._idx]
        if self.injected.encoder:
            return self.injected.falsify(joints, raw=False)
        return joints

    def true_angles(self, now: float) -> FloatArray:
        """Unquantised joint angles of the simulated legs (rad), for tests and physics."""
        self._bank.advance(now)
        return self._bank.q[self._idx].copy()


#: One recorded setpoint: (loop time s, θ1, θ2, θ3 rad).
SetpointRecord = tuple[float, float, float, float]


class RecordingDriver:
    """A :class:`SimMotorDriver` that also appends every commanded θ to ``log``.

    It records what the agent *emits*, before the motor model, so a test can
    check the firmware rule "no setpoint outside the θ limits" over every tick.
    Everything else is the inner driver's.
    """

    def __init__(self, inner: SimMotorDriver, log: list[SetpointRecord]) -> None:
        self.inner = inner
        self.log = log

    def command(self, theta: FloatArray, velocity_ff: FloatArray, now: float) -> None:
        self.log.append((now, float(theta[0]), float(theta[1]), float(theta[2])))
        self.inner.command(theta, velocity_ff, now)

    def read_angles(self, now: float) -> FloatArray:
        return self.inner.read_angles(now)

    def inject_motor_fault(self, joint: int, kind: MotorFaultKind) -> None:
        self.inner.inject_motor_fault(joint, kind)

    def read_raw_angles(self, now: float) -> FloatArray:
        return self.inner.read_raw_angles(now)

    def energise(self, on: bool, now: float) -> None:
        self.inner.energise(on, now)

    @property
    def energised(self) -> bool:
        return self.inner.energised

    @property
    def calibration(self) -> Calibration:
        return self.inner.calibration

    def set_calibration(self, cal: Calibration) -> None:
        self.inner.set_calibration(cal)
