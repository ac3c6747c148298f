"""The interface between a tile's setpoint loop and its three leg motors.

The setpoint loop (see :mod:`tilenet.setpoints`) calls a :class:`MotorDriver`
once per tick. Every method is synchronous and must return promptly (no
blocking I/O: a hardware driver queues its frame and returns); time is passed
in as ``now`` (s, the caller's loop clock) so a simulated driver can integrate
in virtual time.

Frames and units
----------------
* **joint angle** θᵢ (rad): leg i's angle from the tile base XY plane, the
  quantity the kinematics and the θ limits speak of. Leg order as in
  :class:`tilenet.geometry.TileGeometry`.
* **raw angle** (rad, in [0, 2π)): what the leg's absolute encoder (AS5048A,
  14 bit) reports for its shaft, before calibration.
* :class:`Calibration` maps one to the other per leg:
  ``joint = wrap(direction · (raw − zero_offset))`` and
  ``raw = (zero_offset + direction · joint) mod 2π``, where ``wrap`` maps into
  [−π, π) — the legs travel far less than a turn, so the single-turn reading
  is unambiguous.

In *raw mode* (``Calibration.identity()``) joint angles are raw encoder
angles; bring-up uses it to find the zero offsets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ENCODER_COUNTS_PER_REV",
    "ENCODER_LSB",
    "Calibration",
    "CalibrationError",
    "MotorDriver",
    "MotorDriverError",
    "joint_from_raw",
    "raw_from_joint",
    "wrap_to_pi",
]

#: AS5048A resolution: 14 bit per mechanical revolution.
ENCODER_COUNTS_PER_REV: Final[int] = 16384
#: One encoder count, rad.
ENCODER_LSB: Final[float] = 2 * math.pi / ENCODER_COUNTS_PER_REV

FloatArray = NDArray[np.float64]
_TWO_PI: Final[float] = 2 * math.pi


class MotorDriverError(RuntimeError):
    """A motor driver could not do what was asked (``reason`` says why)."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class CalibrationError(ValueError):
    """Calibration values that cannot be used: ``field``, ``expected``, ``got``."""

    def __init__(self, field: str, expected: str, got: object) -> None:
        self.field = field
        self.expected = expected
        self.got = got
        super().__init__(f"calibration {field}: expected {expected}, got {got!r}")


@dataclass(frozen=True, slots=True)
class Calibration:
    """Per-leg encoder zero offset (rad, raw angle at θ = 0) and direction (±1)."""

    zero_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    direction: tuple[int, int, int] = (1, 1, 1)

    def __post_init__(self) -> None:
        if len(self.zero_offset) != 3 or not all(math.isfinite(z) for z in self.zero_offset):
            raise CalibrationError("zero_offset", "three finite angles in rad", self.zero_offset)
        if len(self.direction) != 3 or any(d not in (1, -1) for d in self.direction):
            raise CalibrationError("direction", "three values each +1 or -1", self.direction)

    @classmethod
    def identity(cls) -> Calibration:
        """Raw mode: joint angle = raw encoder angle (wrapped to [−π, π))."""
        return cls()

    @classmethod
    def from_reference(
        cls,
        raw_at_reference: ArrayLike,
        joint_reference: ArrayLike,
        direction: tuple[int, int, int] = (1, 1, 1),
    ) -> Calibration:
        """The calibration under which ``raw_at_reference`` reads as ``joint_reference``.

        E.g. with the legs held at a known pose (flat at θ = 0, or against a
        stop), pass the raw encoder angles read there (rad) and those joint
        angles (rad).
        """
        raw = np.asarray(raw_at_reference, dtype=np.float64).reshape(3)
        joint = np.asarray(joint_reference, dtype=np.float64).reshape(3)
        dirs = np.asarray(direction, dtype=np.float64)
        zero = np.mod(raw - dirs * joint, _TWO_PI)
        return cls(
            zero_offset=(float(zero[0]), float(zero[1]), float(zero[2])),
            direction=direction,
        )


def wrap_to_pi(angle: FloatArray) -> FloatArray:
    """Angles (rad) mapped into [−π, π)."""
    return np.mod(angle + math.pi, _TWO_PI) - math.pi


def joint_from_raw(raw: ArrayLike, cal: Calibration) -> FloatArray:
    """Joint angles (rad) from raw single-turn encoder angles (rad), shape (3,)."""
    r = np.asarray(raw, dtype=np.float64)
    return wrap_to_pi(np.asarray(cal.direction) * (r - np.asarray(cal.zero_offset)))


def raw_from_joint(joint: ArrayLike, cal: Calibration) -> FloatArray:
    """Raw encoder angles in [0, 2π) (rad) for joint angles (rad), shape (3,)."""
    j = np.asarray(joint, dtype=np.float64)
    return np.mod(np.asarray(cal.zero_offset) + np.asarray(cal.direction) * j, _TWO_PI)


@runtime_checkable
class MotorDriver(Protocol):
    """What the setpoint loop needs from the three leg motors of one tile.

    All angles are joint angles (rad) under the driver's current calibration,
    velocities rad/s, ``now`` in s on the caller's clock (monotonic,
    non-decreasing between calls). No method blocks.
    """

    def command(self, theta: FloatArray, velocity_ff: FloatArray, now: float) -> None:
        """Set the position target θ (3,) rad with velocity feed-forward (3,) rad/s.

        The caller guarantees θ lies within the tile's θ limits. Ignored while
        de-energised.
        """
        ...

    def read_angles(self, now: float) -> FloatArray:
        """Measured joint angles (3,) rad, calibrated, quantised by the encoder."""
        ...

    def read_raw_angles(self, now: float) -> FloatArray:
        """Uncalibrated encoder angles (3,) rad in [0, 2π)."""
        ...

    def energise(self, on: bool, now: float) -> None:
        """Enable (``True``) or disable the motor drive; disabled motors produce no torque.

        Energising holds the measured angles until the next :meth:`command`.
        """
        ...

    @property
    def energised(self) -> bool:
        """Whether the drive is enabled."""
        ...

    @property
    def calibration(self) -> Calibration:
        """The calibration in use between raw and joint angles."""
        ...

    def set_calibration(self, cal: Calibration) -> None:
        """Replace the calibration (``Calibration.identity()`` selects raw mode)."""
        ...
